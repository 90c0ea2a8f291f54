"""The compiled half-car kernel against independent facts (statics, rest, RK4 order, batching)."""

import numpy as np
import pytest

from halfcar_gym.physics import kernels
from halfcar_gym.physics.params import MRDamperParams, VehicleParams

VEH = VehicleParams()
P = kernels.pack_params(VEH, MRDamperParams(), MRDamperParams())


def run(kind, x, act, road, n_sub, dt=5e-4, lag=None, i0=10, stiff_step=kernels.STIFF_STEP):
    """Advance states ``x`` (N, 12) in place; returns (mean_sq, last, diverged).

    ``stiff_step`` = 0 is the fixed RK4 step, the default the adaptive subdivision.
    """
    n = x.shape[0]
    lag = np.full(n, 5.0) if lag is None else np.asarray(lag, dtype=float)
    mean_sq = np.zeros((n, 8))
    last = np.zeros((n, 8))
    div = np.zeros(n, dtype=bool)
    big = np.full(2, np.inf)
    assert kernels.advance(x, np.zeros((n, 2)), np.asarray(act, dtype=float), -big, big, np.zeros((n, 2)),
                           np.zeros(n, dtype=bool), np.tile(P, (n, 1)), kind, road, i0, lag, n_sub, dt, np.ones(2),
                           mean_sq, last, div, 1e3, stiff_step, kernels.NO_LIFT_OFF)
    return mean_sq, last, div


@pytest.mark.parametrize("kind, act", [(kernels.SEMI_ACTIVE, [[1.5, 0.7]]), (kernels.ACTIVE, [[0.0, 0.0]])])
def test_zero_road_keeps_car_at_rest(kind, act):
    x = np.zeros((1, 12))
    mean_sq, last, div = run(kind, x, act, np.zeros((1, 3000)), 2000)
    assert not div[0]
    assert np.all(x == 0.0) and np.all(mean_sq == 0.0) and np.all(last == 0.0)


def test_constant_offsets_semi_active_static_position():
    """Without gravity every spring relaxes: the body rests on the two road heights.

    Body equilibrium F_f + F_r = 0 and a F_f - b F_r = 0 force both corner forces to zero, so
    strokes and tyre deflections vanish; y_c = (b h_f + a h_r) / (a + b), theta = (h_f - h_r) / (a + b).
    """
    hf, hr = 0.02, -0.01
    # the rear wheel reads grid points 10 .. 10 + n_sub (all hr), the front i0 onward (all hf)
    split, lag, n_sub = 125_000, 130_000, 120_000
    road = np.full((1, lag + 10 + n_sub + 10), hf)
    road[0, :split] = hr
    x = np.zeros((1, 12))
    _, last, div = run(kernels.SEMI_ACTIVE, x, [[0.5, 1.0]], road, n_sub, lag=[lag], i0=lag + 10)
    assert not div[0]
    wb = VEH.wheelbase
    np.testing.assert_allclose(x[0, [0, 2, 4, 6]], [(VEH.b * hf + VEH.a * hr) / wb, (hf - hr) / wb, hf, hr],
                               atol=1e-7)
    np.testing.assert_allclose(last[0, 2:], 0.0, atol=1e-6 * 1e3)   # strokes, tyres [m]; forces [N]


def test_constant_actuator_force_static_deflection():
    """Active model, constant forces U: each corner's spring carries U, stroke = U / K, tyres relaxed."""
    uf, ur, h = 600.0, -300.0, 0.01
    x = np.zeros((1, 12))
    _, last, div = run(kernels.ACTIVE, x, [[uf, ur]], np.full((1, 250_000), h), 240_000)
    assert not div[0]
    np.testing.assert_allclose(last[0, 2:4], [uf / VEH.spring_front, ur / VEH.spring_rear], rtol=1e-7)
    np.testing.assert_allclose(x[0, [4, 6]], h, atol=1e-10)
    np.testing.assert_allclose(last[0, :2], 0.0, atol=1e-8)


def free_vibration(kind, dt, act, t_end=2.0):
    x = np.zeros((1, 12))
    x[0, 0], x[0, 3], x[0, 5] = 0.01, 0.05, 0.2
    n = int(round(t_end / dt))
    run(kind, x, act, np.zeros((1, n + 20)), n, dt=dt)
    return x[0]


def test_rk4_fourth_order_on_the_smooth_active_model():
    ref = free_vibration(kernels.ACTIVE, 1e-3 / 64, [[50.0, -20.0]])
    err = [np.abs(free_vibration(kernels.ACTIVE, 1e-3 / 2**k, [[50.0, -20.0]]) - ref).max() for k in range(4)]
    order = np.log2(np.array(err[:-1]) / np.array(err[1:]))
    assert np.all((order > 3.7) & (order < 4.3)), order


def test_rk4_converges_on_the_mr_model():
    """The Bouc-Wen |v| kinks where the damper reverses, so the observed order is below 4."""
    dts = 5e-4 / 2.0 ** np.arange(5)
    ref = free_vibration(kernels.SEMI_ACTIVE, 5e-4 / 256, [[0.7, 0.3]])
    err = np.array([np.abs(free_vibration(kernels.SEMI_ACTIVE, dt, [[0.7, 0.3]]) - ref).max() for dt in dts])
    slope = np.polyfit(np.log(dts), np.log(err), 1)[0]
    assert slope > 2.0, (slope, err)
    assert err[0] < 1e-6            # 0.5 ms: micrometres on a 1 cm initial displacement


def test_batch_equals_single_exactly():
    rng = np.random.default_rng(3)
    n, n_sub = 5, 400
    road = rng.normal(scale=0.01, size=(n, 1000))
    act = rng.uniform(0, 1.5, size=(n, 2))
    lag = rng.uniform(50, 300, size=n)
    x0 = rng.normal(scale=1e-3, size=(n, 12))
    xb = x0.copy()
    sb, lb, _ = run(kernels.SEMI_ACTIVE, xb, act, road, n_sub, lag=lag, i0=400)
    for i in range(n):
        xi = x0[i:i + 1].copy()
        si, li, _ = run(kernels.SEMI_ACTIVE, xi, act[i:i + 1], road[i:i + 1], n_sub, lag=lag[i:i + 1], i0=400)
        assert np.array_equal(xi[0], xb[i]) and np.array_equal(si[0], sb[i]) and np.array_equal(li[0], lb[i])


def test_blow_up_is_flagged_not_returned_as_nan():
    """A 10 ms fixed RK4 step is beyond the stability limit of the damper's internal mode."""
    x = np.zeros((1, 12))
    x[0, 5] = 1.0
    _, last, div = run(kernels.SEMI_ACTIVE, x, [[1.5, 1.5]], np.zeros((1, 200)), 100, dt=0.01, stiff_step=0.0)
    assert div[0] and np.all(np.isnan(last))


@pytest.mark.parametrize("freq_hz", [1.0, 4.0, 10.0])
def test_tiny_excitation_matches_linear_frequency_response(freq_hz):
    """At micrometre road amplitude the Bouc-Wen element stays pre-yield, dz/dt = A_bw v
    (C_h = -A_bw, K_h = 0), so the nonlinear car must follow the linear model's frequency
    response, derived independently in ``halfcar_gym.analysis.linear``, with the rear input delayed by t_w.
    """
    from halfcar_gym.analysis.linear import semi_active_model

    speed, cur, amp, dt, n_sub = 10.0, (0.5, 1.0), 1e-6, 5e-4, 10
    lin = semi_active_model(speed, *cur)
    w = 2 * np.pi * freq_hz
    tw = VEH.wheelbase / speed
    lag = tw / dt
    t_end, t_fit = 8.0, 2.0                       # slowest linear mode decays as exp(-3.4 t)
    n_steps = int(round(t_end / (n_sub * dt)))
    i0 = int(np.ceil(lag)) + 2
    grid_t = (np.arange(i0 + n_steps * n_sub + 2) - i0) * dt
    road = (amp * np.sin(w * grid_t))[None, :]
    x = np.zeros((1, 12))
    out = []
    for k in range(n_steps):
        _, last, div = run(kernels.SEMI_ACTIVE, x, [cur], road, n_sub, lag=[lag], i0=i0 + k * n_sub)
        out.append(last[0].copy())
    assert not div[0]
    t = (np.arange(n_steps) + 1) * n_sub * dt
    keep = t > t_end - t_fit
    basis = np.column_stack([np.sin(w * t[keep]), np.cos(w * t[keep])])
    coef, *_ = np.linalg.lstsq(basis, np.array(out)[keep], rcond=None)
    measured = coef[0] + 1j * coef[1]             # y(t) = Im(Y e^{jwt}) for h_f = amp sin(wt)
    nv = 12
    h = amp * np.array([1.0, np.exp(-1j * w * tw)])
    xv = np.linalg.solve(1j * w * np.eye(nv) - lin.F[:nv, :nv], lin.F[:nv, nv:] @ h)
    expected = lin.C[:, :nv] @ xv + lin.C[:, nv:] @ h
    for q in range(8):
        np.testing.assert_allclose(measured[q], expected[q], rtol=2e-3)
