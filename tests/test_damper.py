"""The MR damper driver against facts derived from Eqs. (8)-(13) (n = 1).

Notation: elongation x(t) (one end fixed), internal node y1, Bouc-Wen variable z,
``Cs = C1 + C2``, ``ce = C1 C2 / Cs``, ``r = C2 / Cs``.  With the wheel end fixed, Eqs. (10)
and (8) give ``Cs dy1/dt = -K1 y1 + C2 dx/dt - alpha z`` and the force resisting elongation
``F = K2 x - C2 (dy1/dt - dx/dt)``; substituting the first into the second,

    F = K2 x + ce dx/dt + r (alpha z + K1 y1)                                  (*)

exactly.  The internal rate is ``v = dy1/dt = (C2 dx/dt - K1 y1 - alpha z) / Cs``.
"""

import json
import math

import numpy as np
import pytest

from halfcar_gym.analysis.damper_rig import damper_force, hysteresis_loops, plot_loops, write_csv
from halfcar_gym.cli import main
from halfcar_gym.physics.params import MRDamperParams

D = MRDamperParams()
Z_MAX = D.a_bw / (D.beta + D.gamma)          # saturated Bouc-Wen variable, n = 1 [m]


def coeffs(current):
    c1, c2 = D.c1(current), D.c2(current)
    return c1, c2, c1 + c2, c1 * c2 / (c1 + c2), c2 / (c1 + c2), D.alpha(current)


def test_energy_per_cycle_positive_and_increasing_with_current():
    currents = np.linspace(0.0, 1.5, 7)
    res = hysteresis_loops(currents=currents, cycles=2, settle_cycles=30)
    w_last = res.energy_per_cycle(-1)
    w_prev = res.energy_per_cycle(-2)
    np.testing.assert_allclose(w_last, w_prev, rtol=1e-3)      # the cycle is steady
    assert np.all(w_last > 0.0)
    assert np.all(np.diff(w_last) > 0.0)
    # the same closed integral as a sum of F dx over the loop (trapezoid in x)
    m = res.steps_per_cycle
    x = res.displacement[m: 2 * m + 1]
    f = res.force[:, m: 2 * m + 1]
    loop = np.sum(0.5 * (f[:, 1:] + f[:, :-1]) * np.diff(x), axis=1)
    np.testing.assert_allclose(loop, w_last, rtol=1e-4)


@pytest.mark.parametrize("amplitude, frequency", [(0.05, 5.0), (0.1, 10.0)])
@pytest.mark.parametrize("current", [0.0, 1.5])
def test_post_yield_asymptote(amplitude, frequency, current):
    """Post-yield, the force-velocity curve is the line ``ce dx/dt + r alpha z_max``.

    For dz/dt = -gamma |v| z - beta v |z| + A v with v > 0 and z > 0, dz/dt = v (A - (beta +
    gamma) z): z tends to ``z_max = A / (beta + gamma)`` within an internal travel of a few
    ``1 / (beta + gamma)`` (0.84 mm), independently of the rate.  Once the node moves fast,
    ``C2 dx/dt >> alpha z_max + K1 |y1|``, v has the sign of dx/dt and (*) becomes

        F = ce dx/dt + r alpha z_max sign(dx/dt) + K2 x + r K1 y1,

    slope ``C1 C2 / (C1 + C2)`` and offset ``C2 / (C1 + C2) * alpha z_max`` (the saturated
    hysteretic force seen through the dashpot divider C2 / Cs).  The node obeys
    ``Cs dy1/dt + K1 y1 = C2 dx/dt - alpha z``; for ``omega Cs >> K1`` its periodic, zero-mean
    solution on the branch dx/dt > 0 centred on the upward crossing t_c is
    ``y1 ~ (C2 x - alpha z_max (t - t_c)) / Cs`` (a triangle wave from the square wave z), with
    relative corrections of order ``K1 / (omega Cs)`` (< 1 %) and from the finite flip of z at
    reversal.  So the K1 term is known to a few per cent; we allow 5 % of its size.
    The odd half-wave part ``(F(t) - F(t + T/2)) / 2`` removes the slowly decaying start-up
    offset of y1 (time constant Cs / K1, seconds).
    """
    c1, c2, cs, ce, r, alpha = coeffs(current)
    res = hysteresis_loops(amplitude, frequency, [current], cycles=2, steps_per_cycle=4000,
                           settle_cycles=10)
    m = res.steps_per_cycle
    omega = 2.0 * math.pi * frequency
    i_c = m                                             # an upward zero crossing
    idx = np.arange(i_c - m // 4 + 1, i_c + m // 4)     # the branch dx/dt > 0
    phase = 2.0 * math.pi * (idx - i_c) / m
    x, v = res.displacement[idx], res.velocity[idx]
    f = res.force[0]
    f_odd = 0.5 * (f[idx] - f[idx + m // 2])
    y1 = (c2 * x - alpha * Z_MAX * phase / omega) / cs
    k1_term = r * D.k1 * y1
    asym = ce * v + r * alpha * Z_MAX + D.k2 * x + k1_term
    v_yield = alpha * Z_MAX / c2
    travel = r * amplitude * (1.0 + np.sin(phase))     # node travel since reversal [m]
    sel = (v >= 20.0 * v_yield) & (travel >= 15.0 / (D.beta + D.gamma))
    assert sel.sum() > m // 8                           # a third or more of the branch qualifies
    assert np.all(np.abs(f_odd - asym)[sel] <= 0.05 * np.abs(k1_term).max())
    # the line itself: least-squares slope and offset of F - K2 x - K1 term against dx/dt
    slope, offset = np.polyfit(v[sel], (f_odd - D.k2 * x - k1_term)[sel], 1)
    assert slope == pytest.approx(ce, rel=5e-3)
    assert offset == pytest.approx(r * alpha * Z_MAX, rel=1e-2)


@pytest.mark.parametrize("frequency", [0.5, 1.67, 10.0, 50.0])
@pytest.mark.parametrize("current", [0.0, 1.5])
def test_pre_yield_linear_limit(frequency, current):
    """At tiny strokes (|z| << z_max), dz/dt = A v, so z = A y1 and alpha z = alpha A y1.

    The Bouc-Wen element is then a spring ``Kp = alpha A`` (3.2e5 N/m at 0 A) parallel to K1,
    and the damper is linear: ``Cs dy1/dt = -(K1 + Kp) y1 + C2 dx/dt`` with (*), so its complex
    stiffness is ``K(j w) = K2 + C2 j w (K1 + Kp + C1 j w) / (K1 + Kp + Cs j w)``: K2 as w -> 0,
    storage ``K2 + (K1 + Kp) (C2 / Cs)^2`` and loss ``ce w`` as w -> infinity.  The neglected
    terms are of relative size (beta + gamma) |y1| <= 1.2e-4 at a 0.1 um stroke.
    """
    c1, c2, cs, ce, r, alpha = coeffs(current)
    amp = 1e-7
    res = hysteresis_loops(amp, frequency, [current], cycles=2, steps_per_cycle=2000, settle_cycles=20)
    ph = 2.0 * math.pi * np.arange(res.time.size) / res.steps_per_cycle
    basis = np.c_[np.sin(ph), np.cos(ph)]
    (a, b), *_ = np.linalg.lstsq(basis, res.force[0], rcond=None)
    w = 2.0 * math.pi * frequency
    kk = D.k1 + alpha * D.a_bw
    k = D.k2 + c2 * 1j * w * (kk + c1 * 1j * w) / (kk + cs * 1j * w)
    # x = amp sin(w t) = Im(amp e^{jwt})  ->  F = amp (Re K sin + Im K cos)
    assert a / amp == pytest.approx(k.real, rel=1e-3)
    assert b / amp == pytest.approx(k.imag, rel=1e-3)
    assert 2.5e5 < alpha * D.a_bw < 5.5e5                # "about 3e5 N/m" pre-yield spring


def test_driver_converges_when_halving_dt():
    """Paper test at 0 and 1.5 A: errors against a 16x finer run shrink at every halving.

    The stroke is linear between samples, so the driver is second order (not fourth): observed
    order over four halvings at least 1.8.
    """
    grids = [250, 500, 1000, 2000, 4000]
    ref = hysteresis_loops(steps_per_cycle=16000, currents=[0.0, 1.5])
    step = ref.steps_per_cycle // grids[0]
    errs = []
    for g in grids:
        res = hysteresis_loops(steps_per_cycle=g, currents=[0.0, 1.5])
        k = g // grids[0]
        errs.append(np.abs(res.force[:, ::k] - ref.force[:, ::step]).max())
    errs = np.array(errs)
    assert np.all(np.diff(errs) < 0.0)
    assert math.log2(errs[0] / errs[-1]) / (len(grids) - 1) >= 1.8
    assert errs[grids.index(2000)] < 0.05                   # default grid: < 0.05 N


def test_peak_forces_follow_the_post_yield_line():
    """Paper's test: the peak lies between the asymptote at mid-stroke, ce X w + r alpha z_max,
    and that plus the largest K2 x and K1 terms, K2 X + r K1 (C2 X + alpha z_max T / 4) / Cs."""
    res = hysteresis_loops()
    w = 2.0 * math.pi * res.frequency
    for cur, peak in zip(res.currents, res.peak_force):
        c1, c2, cs, ce, r, alpha = coeffs(cur)
        line = ce * res.amplitude * w + r * alpha * Z_MAX
        quarter = 0.25 / res.frequency
        extra = D.k2 * res.amplitude + r * D.k1 * (c2 * res.amplitude + alpha * Z_MAX * quarter) / cs
        assert line < peak < line + extra
    assert np.all(np.diff(res.peak_force) > 0.0)
    assert 100.0 < res.peak_force[-1] < 2000.0


def test_damper_force_given_velocity_equals_differenced_velocity_for_linear_strokes():
    """For a stroke linear in time the differenced rate is the true rate: same forces."""
    dt = 1e-4
    x = 0.02 * np.arange(2000) * dt
    raw = damper_force(x, dt, 0.7)
    corrected = damper_force(x, dt, 0.7, velocity=np.full(x.size, 0.02))
    np.testing.assert_allclose(corrected, raw, rtol=0, atol=1e-9)


def test_csv_and_png_round_trip(tmp_path):
    res = hysteresis_loops(cycles=2, steps_per_cycle=200)
    csv_path = tmp_path / "loops.csv"
    write_csv(res, csv_path)
    header = csv_path.read_text().splitlines()[0].split(",")
    assert header[:3] == ["time_s", "displacement_m", "velocity_m_per_s"] and len(header) == 3 + 4
    data = np.loadtxt(csv_path, delimiter=",", skiprows=1)
    np.testing.assert_allclose(data[:, 0], res.time, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(data[:, 3:].T, res.force, rtol=1e-9, atol=1e-9)
    png = tmp_path / "loops.png"
    plot_loops(res, png)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000


def test_cli_writes_files_and_json(tmp_path, capsys):
    assert main(["damper", "--out", str(tmp_path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert (tmp_path / "fig3_damper.png").is_file() and (tmp_path / "fig3_damper.csv").is_file()
    assert out["currents"] == [0.0, 0.5, 1.0, 1.5]
    data = np.loadtxt(tmp_path / "fig3_damper.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(out["peak_force"], np.abs(data[:, 3:]).max(axis=0), rtol=1e-8)
    assert main(["damper", "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert "fig3_damper.png" in text and "1.5" in text


def test_bad_inputs_raise_naming_argument(capsys):
    for kwargs, name in [({"currents": [2.0]}, "currents"), ({"currents": [-0.1]}, "currents"),
                         ({"amplitude": 0.0}, "amplitude"), ({"frequency": -1.0}, "frequency"),
                         ({"cycles": 0}, "cycles"), ({"steps_per_cycle": 4}, "steps_per_cycle")]:
        with pytest.raises(ValueError, match=name):
            hysteresis_loops(**kwargs)
    with pytest.raises(ValueError, match="dt"):
        damper_force(np.zeros(5), 0.0, 0.0)
    with pytest.raises(ValueError, match="elongation"):
        damper_force(np.array([0.0, np.nan]), 1e-3, 0.0)
    assert main(["damper", "--currents", "3"]) == 2
    assert "currents" in capsys.readouterr().err
