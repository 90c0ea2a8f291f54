"""ISO 2631-1 comfort: weightings against the standard's tables, a_w / VDV / MTVV against closed
forms, the exact stationary weighted rms against the integrated spectrum and against Monte-Carlo."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from halfcar_gym.analysis import comfort
from halfcar_gym.analysis.covariance import response_psd
from halfcar_gym.analysis.linearization import equivalent_linearization
from halfcar_gym.analysis.montecarlo import simulate_rms
from halfcar_gym.analysis.verification import ACCEPTANCE
from halfcar_gym.cli import main
from halfcar_gym.physics.metrics import COMFORT_METRIC_NAMES, METRIC_NAMES, performance_index

# One-third-octave band centres (nominal) 0.5 .. 80 Hz and the weighting factors x 1000 of
# ISO 2631-1:1997, Table 3 (Wk) and Table 4 (We), as published.
BANDS = (0.5, 0.63, 0.8, 1.0, 1.25, 1.6, 2.0, 2.5, 3.15, 4.0, 5.0, 6.3, 8.0, 10.0, 12.5, 16.0, 20.0, 25.0,
         31.5, 40.0, 50.0, 63.0, 80.0)
TABLE = {
    "Wk": (418, 459, 477, 482, 484, 494, 531, 631, 804, 967, 1039, 1054, 1036, 988, 902, 768, 636, 513,
           405, 314, 246, 186, 132),
    "We": (862, 939, 941, 880, 772, 632, 512, 409, 323, 253, 202, 160, 125, 100, 80.1, 62.5, 50.0, 39.9,
           31.6, 24.7, 19.4, 14.8, 10.5),
}
DT = 5e-4          # the simulator's sub-step [s]


@pytest.mark.parametrize("name", sorted(TABLE))
def test_weighting_matches_the_standards_table_within_one_percent(name):
    w = np.abs(comfort.weighting(name, np.array(BANDS)))
    assert np.allclose(w, np.array(TABLE[name]) / 1000.0, rtol=0.01, atol=0)


def test_weighting_limits_and_state_space_realisation():
    """0 at 0 Hz (band-limiting high-pass); far above f2 falling like f^-3 (the low-pass's f^-2 times
    the a-v transition's f^-1); the state space (a cascade of
    scaled sections) and its transfer function reproduce the product form."""
    for name in ("Wk", "We", "Wd"):
        assert comfort.weighting(name, 0.0) == 0
        w1, w2 = np.abs(comfort.weighting(name, [1e4, 2e4]))
        assert w1 / w2 == pytest.approx(8.0, rel=1e-3)
        wf = comfort.weighting_filter(name)
        f = np.array([0.1, 0.7, 3.0, 12.0, 60.0, 300.0])
        s = 2j * np.pi * f
        ss = np.array([wf.C @ np.linalg.solve(si * np.eye(wf.order) - wf.A, wf.B) + wf.D for si in s])
        num, den = wf.transfer_function()
        tf = np.polyval(num, s) / np.polyval(den, s)
        ref = comfort.weighting(name, f)
        assert np.allclose(ss, ref, rtol=1e-10, atol=0) and np.allclose(tf, ref, rtol=1e-8, atol=0)
        assert np.all(np.linalg.eigvals(wf.A).real < 0)


def test_bad_input_is_a_clear_error():
    with pytest.raises(ValueError, match="weighting must be one of"):
        comfort.weighting("Wz", 1.0)
    with pytest.raises(ValueError, match="non-negative"):
        comfort.weighting("Wk", [1.0, -2.0])
    with pytest.raises(ValueError, match="dt must be"):
        comfort.discretize("Wk", 0.0)
    with pytest.raises(ValueError, match="method must be"):
        comfort.discretize("Wk", DT, method="euler")
    with pytest.raises(ValueError, match="too short"):
        comfort.weighted_rms(np.ones(10), 0.01, transient=0.1)
    with pytest.raises(ValueError, match="too short"):
        comfort.mtvv(np.ones(50), 0.01)                   # 0.5 s < the 1 s window
    with pytest.raises(ValueError, match="too short"):
        comfort.vdv(np.ones(1), 0.01)
    with pytest.raises(ValueError, match="finite"):
        comfort.weighted_rms(np.array([0.0, np.nan, 1.0]), 0.01, "Wk")


def _sine(f, amplitude, periods, dt=DT, settle=10.0):
    """A sine of ``periods`` whole periods after ``settle`` [s] (the weighting's start-up)."""
    n_settle = int(round(settle / dt))
    n = n_settle + int(round(periods / (f * dt)))
    return amplitude * np.sin(2 * np.pi * f * dt * np.arange(n)), settle


@pytest.mark.parametrize("name,f", [("Wk", 1.0), ("Wk", 5.0), ("Wk", 16.0), ("We", 0.8), ("We", 8.0),
                                    ("Wk", 64.0)])
def test_weighted_rms_of_a_sine_is_amplitude_over_root_two_times_the_gain(name, f):
    """Through the discretised filter at 0.5 ms; tolerance: the documented discretisation error
    (0.1 % to 20 Hz, 1 % to 80 Hz) at the sine's frequency."""
    x, settle = _sine(f, 0.7, 40)
    expect = 0.7 / math.sqrt(2) * abs(comfort.weighting(name, f))
    tol = 1e-3 if f <= 20 else 1e-2
    assert comfort.weighted_rms(x, DT, name, transient=settle) == pytest.approx(expect, rel=tol)
    assert comfort.discretization_error(name, DT, f_max=20.0) < 1e-3
    assert comfort.discretization_error(name, DT, f_max=80.0) < 1e-2


def test_vdv_of_a_sine_has_its_closed_form():
    """int_0^T (A sin)^4 dt = 3 A^4 T / 8 over whole periods, so VDV = A (3 T / 8)^(1/4)."""
    f, a, periods = 2.5, 1.3, 50
    x, _ = _sine(f, a, periods, settle=0.0)
    t = periods / f
    assert comfort.vdv(x, DT) == pytest.approx(a * (3 * t / 8) ** 0.25, rel=1e-9)
    x, settle = _sine(f, a, periods)
    gain = abs(comfort.weighting("Wk", f))
    assert comfort.vdv(x, DT, "Wk", transient=settle) == pytest.approx(a * gain * (3 * t / 8) ** 0.25, rel=1e-3)


def test_mtvv_of_a_stationary_sine():
    """Over a window tau the running mean square of A sin(w t) is A^2/2 (1 - cos(..) sin(w tau) /
    (w tau)), so MTVV = a_w sqrt(1 + |sin(w tau)| / (w tau)); = a_w for whole periods per window."""
    a = 0.9
    x, _ = _sine(3.0, a, 60, settle=0.0)                  # 3 periods per 1 s window
    assert comfort.mtvv(x, DT) == pytest.approx(a / math.sqrt(2), rel=1e-9)
    f = 0.75                                              # w tau = 1.5 pi: the largest excess
    x, _ = _sine(f, a, 30, settle=0.0)
    wt = 2 * np.pi * f
    expect = a / math.sqrt(2) * math.sqrt(1 + abs(math.sin(wt)) / wt)
    assert comfort.mtvv(x, DT) == pytest.approx(expect, rel=1e-4)
    assert comfort.mtvv(x, DT) > 1.05 * comfort.weighted_rms(x, DT)


def test_filtering_in_chunks_gives_the_same_bits_for_any_number_of_rows():
    rng = np.random.default_rng(3)
    u = rng.standard_normal((5, 3000))
    disc = comfort.discretize("Wk", DT)
    whole = comfort.RowFilter(disc, 5).push(u)
    parts = comfort.RowFilter(disc, 5)
    chunked = np.hstack([parts.push(u[:, :1000]), parts.push(u[:, 1000:])])
    alone = comfort.RowFilter(disc, 1).push(u[3:4])
    assert whole.tobytes() == chunked.tobytes() and alone[0].tobytes() == whole[3].tobytes()
    assert parts.sum_squares == pytest.approx((whole ** 2).sum(axis=1), rel=1e-12)


def test_seat_acceleration_is_the_second_derivative_of_the_body_point():
    """In the linear model a point x ahead of the c.g. moves as y_c + x theta; its acceleration
    row is that position row times F^2 (the road does not act on the body directly)."""
    lin = equivalent_linearization(10.0, 0.5, 0.5)
    m = lin.model
    for x in (1.011, 0.0, -1.803, 0.4):
        pos = np.zeros(m.n_states)
        pos[m.state_index("y_c")] = 1.0
        pos[m.state_index("theta")] = x
        assert np.allclose(comfort.seat_row(m, x), pos @ m.F @ m.F, rtol=1e-12, atol=1e-9)
    assert comfort.seat_acceleration(2.0, 3.0, -0.5) == pytest.approx(0.5)
    assert comfort.stationary_weighted_rms(m, comfort.seat_row(m, 0.0), "Wk") == pytest.approx(
        lin.rms["heave_acc_wk"], rel=1e-12)


@pytest.mark.parametrize("current", [0.0, 1.5])
def test_stationary_weighted_rms_equals_the_integrated_weighted_spectrum(current):
    lin = equivalent_linearization(10.0, current, current)
    f = np.geomspace(1e-3, 1e3, 30_001)                       # [Hz]; outside, the weighted PSD is negligible
    for out, name, key in (("heave_acc", "Wk", "heave_acc_wk"), ("pitch_acc", "We", "pitch_acc_we")):
        psd = response_psd(lin.model, out, 2 * np.pi * f) * 2 * np.pi       # one-sided, per Hz
        ms = np.trapezoid(psd * np.abs(comfort.weighting(name, f)) ** 2, f)
        assert lin.rms[key] == pytest.approx(math.sqrt(ms), rel=1e-5)
    assert lin.J == pytest.approx(performance_index({k: lin.rms[k] for k in METRIC_NAMES}), rel=1e-12)


def test_analyze_json_reports_the_weighted_accelerations_outside_J():
    cmd = [sys.executable, "-m", "halfcar_gym.cli", "analyze", "--speed", "10", "--current-front", "0",
           "--current-rear", "0", "--json"]
    out = json.loads(subprocess.run(cmd, capture_output=True, text=True, check=True).stdout)[0]
    assert set(out["rms"]) == set(METRIC_NAMES + COMFORT_METRIC_NAMES)
    assert out["J"] == pytest.approx(performance_index({k: out["rms"][k] for k in METRIC_NAMES}), rel=1e-12)
    # the weighting attenuates: Wk < 1.06 and We < 0.95 at every frequency
    assert 0 < out["rms"]["heave_acc_wk"] < 1.06 * out["rms"]["heave_acc"]
    assert 0 < out["rms"]["pitch_acc_we"] < 0.95 * out["rms"]["pitch_acc"]


def test_monte_carlo_weighted_accelerations_agree_with_the_linearization(capsys):
    """simulate --json at 10 m/s, 0 A (16 roads x 100 s after 40 s): the weighted accelerations
    within the linearization's acceptance band for accelerations (as tests/test_verification.py)
    plus the Monte-Carlo 95 % half-width."""
    assert main(["simulate", "--speed", "10", "--realizations", "16", "--duration", "100",
                 "--transient", "40", "--seed", "11", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    lin = equivalent_linearization(10.0, 0.0, 0.0).rms
    for k, band in (("heave_acc_wk", ACCEPTANCE["heave_acc"]), ("pitch_acc_we", ACCEPTANCE["pitch_acc"])):
        rel_ci = out["ci95"][k] / out["rms"][k]
        assert rel_ci < 0.75 * band                      # the check is not vacuous
        assert abs(lin[k] / out["rms"][k] - 1) < band + rel_ci, k
    assert out["J"] == pytest.approx(performance_index(out["rms"]), rel=1e-12)


def test_monte_carlo_weighted_accelerations_do_not_depend_on_the_batch():
    runs = [simulate_rms(12.0, 0.5, 1.0, duration=1.0, transient=0.5, realizations=n, seed=2, comfort=True)
            for n in (1, 3)]
    assert runs[0].comfort_per_realization[0].tobytes() == runs[1].comfort_per_realization[0].tobytes()
    assert runs[0].per_realization[0].tobytes() == runs[1].per_realization[0].tobytes()
    off = simulate_rms(12.0, 0.5, 1.0, duration=1.0, transient=0.5, realizations=1, seed=2)
    assert set(off.rms) == set(METRIC_NAMES) and off.comfort_per_realization is None
    assert off.per_realization[0] == pytest.approx(runs[0].per_realization[0], rel=1e-12)


def test_the_weighted_simulation_counts_the_same_roads_as_diverged():
    """With a state bound some roads exceed, the one-sub-step-at-a-time run flags the same roads as
    the chunked run and gives the survivors the same unweighted statistics."""
    kw = dict(duration=3.0, transient=0.5, realizations=8, seed=1, state_bound=1.5)
    on, off = simulate_rms(10.0, 0.0, 0.0, comfort=True, **kw), simulate_rms(10.0, 0.0, 0.0, **kw)
    assert 0 < on.diverged == off.diverged < 8
    assert np.allclose(on.per_realization, off.per_realization, rtol=1e-12, atol=0)
    assert all(math.isfinite(on.rms[k]) for k in COMFORT_METRIC_NAMES)
