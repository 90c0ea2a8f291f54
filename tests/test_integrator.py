"""The adaptive RK4 integrator against fine fixed-step references, plain RK4 and batching.

The adaptive path splits a sub-step into micro-steps where the MR dampers' Bouc-Wen element is
stiff (large stroke rates); the fixed path is one RK4 step per sub-step.  References read the
same piecewise-linear road, refined by linear interpolation, so that only the integration
differs.
"""

import math

import numpy as np
import pytest

from halfcar_gym.analysis.montecarlo import simulate_rms
from halfcar_gym.envs.config import EnvArgumentError, build_config
from halfcar_gym.envs.env import HalfCarEnv
from halfcar_gym.physics import kernels
from halfcar_gym.physics.metrics import METRIC_NAMES
from halfcar_gym.physics.params import (
    ISO8608_CLASSES,
    ISO8608_REFUSED,
    MRDamperParams,
    ParameterError,
    RoadParams,
    VehicleParams,
)
from halfcar_gym.physics.road import ou_profile
from halfcar_gym.physics.simulator import HalfCarBatch, static_equilibrium

VEH = VehicleParams()
DMP = MRDamperParams()
P = kernels.pack_params(VEH, DMP, DMP)
DT = 5e-4


def roads(road: RoadParams, speed: float, n_cars: int, n_points: int, seed: int) -> np.ndarray:
    """(n_cars, n_points) OU profiles spaced speed * DT apart [m]."""
    rngs = [np.random.default_rng([seed, i]) for i in range(n_cars)]
    return np.array([ou_profile(r, n_points, speed * DT, road) for r in rngs])


def integrate(grid, speed, current, n_steps, stiff_step, refine=1):
    """Cars on ``grid`` from static rest at a constant current [A], ``n_steps`` sub-steps of DT.

    ``refine`` > 1: sub-steps DT / refine on the same profile refined linearly.  Returns the
    states (N, 12) at the end and the metrics (N, n_steps, 8) sampled every DT.
    """
    n, m = grid.shape
    lag = VEH.wheelbase / (speed * DT)
    i0 = int(math.ceil(lag)) + 2
    assert i0 + n_steps + 2 <= m
    if refine > 1:
        fine = np.linspace(0.0, m - 1.0, (m - 1) * refine + 1)
        grid = np.array([np.interp(fine, np.arange(m), g) for g in grid])
    x = np.zeros((n, 12))
    for c in range(n):
        hr = np.interp(i0 - lag, np.arange(m), grid[c, ::refine])
        q = static_equilibrium(VEH, DMP.k2, DMP.k2, grid[c, i0 * refine], hr)
        x[c, [0, 2, 4, 6]] = q
        x[c, 8], x[c, 10] = q[2], q[3]
    cur, act = np.zeros((n, 2)), np.full((n, 2), float(current))
    ms, last = np.zeros((n, 8)), np.zeros((n, 8))
    div = np.zeros(n, dtype=bool)
    out = np.zeros((n, n_steps, 8))
    for k in range(n_steps):
        assert kernels.advance(x, cur, act, np.zeros(2), np.full(2, 1.5), np.zeros((n, 2)), np.zeros(n, dtype=bool),
                               np.tile(P, (n, 1)), kernels.SEMI_ACTIVE, grid, (i0 + k) * refine,
                               np.full(n, lag * refine), refine, DT / refine, np.ones(2), ms, last, div, 100.0,
                               stiff_step, kernels.NO_LIFT_OFF)
        out[:, k] = last
    assert not div.any()
    return x, out


def test_adaptive_path_agrees_with_a_fine_fixed_step_reference_on_a_stiff_road():
    """Class E at 30 m/s, 0 A: the fixed 0.5 ms step is at its stability limit there.

    The adaptive path takes RK4 steps no longer than DT, so its error should stay below that
    of a stable fixed RK4 step DT: with RK4's order at most 4, 2^4 times the error at DT / 2.
    Errors are rms differences of each metric's history from the reference (DT / 16), which
    carries its own error, estimated against DT / 8.  The mean squares then agree to 1e-3.
    """
    v, n_steps = 30.0, 2000
    grid = roads(RoadParams.iso8608("E"), v, 3, n_steps + int(8 / (v * DT)), seed=21)
    ref = integrate(grid, v, 0.0, n_steps, 0.0, refine=16)[1]

    def error(m):
        return np.sqrt(((m - ref) ** 2).mean(axis=(0, 1)))

    e_ref = error(integrate(grid, v, 0.0, n_steps, 0.0, refine=8)[1])
    e_half = error(integrate(grid, v, 0.0, n_steps, 0.0, refine=2)[1])
    got = integrate(grid, v, 0.0, n_steps, kernels.STIFF_STEP)[1]
    err = error(got)
    assert np.all(err <= 2**4 * e_half + e_ref), dict(zip(METRIC_NAMES, err / (2**4 * e_half + e_ref)))
    np.testing.assert_allclose((got**2).mean(axis=(0, 1)), (ref**2).mean(axis=(0, 1)), rtol=1e-3)


def test_fixed_path_is_one_plain_rk4_step_per_sub_step():
    """An independent RK4 in Python on the kernel's right-hand side gives the fixed path's states.

    As before the adaptive option, a step takes the road heights at its ends and their mean at
    its middle.
    """
    v, n_steps, cur = 10.0, 200, (0.3, 1.2)
    grid = roads(RoadParams.iso8608("C"), v, 1, n_steps + int(8 / (v * DT)), seed=4)[0]
    lag = VEH.wheelbase / (v * DT)
    i0 = int(math.ceil(lag)) + 2
    x0 = np.zeros(12)
    x0[5], x0[9] = 0.3, 0.01               # wheel moving, hysteretic state off zero
    x = x0[None, :].copy()
    n = 1
    ms, last, div = np.zeros((n, 8)), np.zeros((n, 8)), np.zeros(n, dtype=bool)
    assert kernels.advance(x, np.zeros((n, 2)), np.array([cur]), np.zeros(2), np.full(2, 1.5), np.zeros((n, 2)),
                           np.zeros(n, dtype=bool), P[None, :], kernels.SEMI_ACTIVE, grid[None, :], i0, np.array([lag]),
                           n_steps, DT, np.ones(2), ms, last, div, 100.0, 0.0, kernels.NO_LIFT_OFF)

    def road(t):                           # front and rear heights at time t after the start [m]
        s = i0 + t / DT
        return np.array([np.interp(s, np.arange(grid.size), grid), np.interp(s - lag, np.arange(grid.size), grid)])

    def f(y, h):
        dx = np.zeros(12)
        kernels.rhs(y, h[0], h[1], P, kernels.SEMI_ACTIVE, cur[0], cur[1], dx)
        return dx

    y = x0.copy()
    for j in range(n_steps):
        h0, h1 = road(j * DT), road((j + 1) * DT)
        hm = 0.5 * (h0 + h1)               # the chord: the rear may straddle a grid point
        k1 = f(y, h0)
        k2 = f(y + 0.5 * DT * k1, hm)
        k3 = f(y + 0.5 * DT * k2, hm)
        k4 = f(y + DT * k3, h1)
        y = y + DT / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    np.testing.assert_allclose(x[0], y, rtol=1e-9, atol=1e-12)


def test_fixed_path_at_half_a_millisecond_is_accurate_on_a_mild_road():
    """Paper's road at 10 m/s: the fixed step agrees with the DT / 10 reference (as documented)."""
    v, n_steps = 10.0, 2000
    grid = roads(RoadParams(), v, 2, n_steps + int(8 / (v * DT)), seed=8)
    ref = (integrate(grid, v, 1.0, n_steps, 0.0, refine=10)[1] ** 2).mean(axis=(0, 1))
    got = (integrate(grid, v, 1.0, n_steps, 0.0)[1] ** 2).mean(axis=(0, 1))
    np.testing.assert_allclose(got, ref, rtol=1e-3)


def _speed_ok_batch(integrator, n, seed, road_class="E", speed=30.0):
    b = HalfCarBatch(n, road=RoadParams.iso8608(road_class), min_speed=speed, integrator=integrator)
    b.reset(speed, [np.random.default_rng([seed, i]) for i in range(n)])
    return b


def test_no_divergence_on_class_e_at_30_m_s_with_random_currents():
    b = _speed_ok_batch("adaptive", 16, 0)
    rng = np.random.default_rng(1)
    for _ in range(400):                   # 2 s of control steps of 5 ms
        b.step(rng.uniform(0.0, 1.5, size=(16, 2)))
    assert not b.diverged.any()


def test_where_the_fixed_step_blows_up_the_adaptive_one_holds():
    """Class E, 30 m/s, 0 A for 2 s: the fixed 0.5 ms step blows up on some of 16 roads."""
    fixed, adaptive = _speed_ok_batch("fixed", 16, 0), _speed_ok_batch("adaptive", 16, 0)
    fixed.run(0.0, 4000)
    adaptive.run(0.0, 4000)
    assert fixed.diverged.any() and not adaptive.diverged.any()
    assert np.all(np.isfinite(adaptive.state))


def test_adaptive_path_holds_at_a_10_ms_sub_step():
    """The fixed 10 ms step is beyond the damper's stability limit (see test_kernels); split, it is not."""
    out = []
    for stiff in (0.0, kernels.STIFF_STEP):
        x = np.zeros((1, 12))
        x[0, 5] = 1.0
        div = np.zeros(1, dtype=bool)
        kernels.advance(x, np.zeros((1, 2)), np.full((1, 2), 1.5), np.zeros(2), np.full(2, 1.5), np.zeros((1, 2)),
                        np.zeros(1, dtype=bool), P[None, :], kernels.SEMI_ACTIVE, np.zeros((1, 200)), 10,
                        np.full(1, 5.0), 100, 0.01, np.ones(2), np.zeros((1, 8)), np.zeros((1, 8)), div, 1e3, stiff,
                        kernels.NO_LIFT_OFF)
        out.append((bool(div[0]), np.abs(x[0]).max()))
    assert out[0][0] and not out[1][0]
    assert out[1][1] < 1.0                 # the 1 m/s wheel kick has died out after 1 s


def test_a_car_gets_the_same_bits_alone_and_in_a_batch():
    """On class E at 30 m/s many sub-steps are split, differently for each car."""
    v, n, n_sub = 30.0, 5, 2000
    grid = roads(RoadParams.iso8608("E"), v, n, n_sub + int(8 / (v * DT)), seed=3)
    lag = np.full(n, VEH.wheelbase / (v * DT))
    i0 = int(math.ceil(lag[0])) + 2
    act = np.random.default_rng(2).uniform(0.0, 1.5, size=(n, 2))

    def go(rows):
        k = len(rows)
        x = np.zeros((k, 12))
        ms, last = np.zeros((k, 8)), np.zeros((k, 8))
        kernels.advance(x, np.zeros((k, 2)), act[rows], np.zeros(2), np.full(2, 1.5), np.zeros((k, 2)),
                        np.zeros(k, dtype=bool), np.tile(P, (k, 1)), kernels.SEMI_ACTIVE,
                        np.ascontiguousarray(grid[rows]), i0, lag[rows], n_sub, DT, np.ones(2), ms, last,
                        np.zeros(k, dtype=bool), 100.0,
                        kernels.STIFF_STEP, kernels.NO_LIFT_OFF)
        return x, ms, last

    xb, sb, lb = go(list(range(n)))
    assert np.all(np.isfinite(xb))
    for i in range(n):
        xi, si, li = go([i])
        assert xi[0].tobytes() == xb[i].tobytes()
        assert si[0].tobytes() == sb[i].tobytes() and li[0].tobytes() == lb[i].tobytes()


def test_batch_of_cars_matches_single_cars_through_halfcarbatch():
    seeds = np.random.SeedSequence(9).spawn(3)
    many = HalfCarBatch(3, road=RoadParams.iso8608("E"), min_speed=30.0)
    many.reset(30.0, [np.random.default_rng(s) for s in seeds])
    ms_many = many.run(np.array([[0.0, 0.2], [1.5, 1.5], [0.7, 0.0]]), 3000)
    for i, cur in enumerate(([0.0, 0.2], [1.5, 1.5], [0.7, 0.0])):
        one = HalfCarBatch(1, road=RoadParams.iso8608("E"), min_speed=30.0)
        one.reset(30.0, [np.random.default_rng(seeds[i])])
        ms = one.run(np.array(cur), 3000)
        assert one.state[0].tobytes() == many.state[i].tobytes()
        assert ms[0].tobytes() == ms_many[i].tobytes()


@pytest.mark.parametrize("cls", ["G", "H", "g", "h"])
def test_refused_classes_raise_with_the_reason(cls):
    with pytest.raises(ParameterError, match="road_class 'G|H' is refused: .*leave the ground"):
        RoadParams.iso8608(cls)
    with pytest.raises(EnvArgumentError, match="refused"):
        build_config("semi-active", road_class=cls)


def test_offered_classes_are_a_to_f():
    assert tuple(ISO8608_CLASSES) == tuple("ABCDEF")
    assert set(ISO8608_REFUSED) == {"G", "H"}
    with pytest.raises(ParameterError, match="A, B, C, D, E, F"):
        RoadParams.iso8608("Z")


def test_integrator_option_reaches_the_batch_and_bad_names_raise():
    assert HalfCarBatch(1).integrator == "adaptive"
    config = build_config("semi-active", integrator="fixed")
    assert config.integrator == "fixed" and build_config("semi-active").integrator == "adaptive"
    assert HalfCarEnv(config).batch.integrator == "fixed"
    with pytest.raises(ParameterError, match="integrator"):
        HalfCarBatch(1, integrator="euler")
    with pytest.raises(EnvArgumentError, match="integrator must be one of"):
        build_config("semi-active", integrator="rk45")
    with pytest.raises(ValueError, match="integrator"):
        simulate_rms(10.0, 0.0, 0.0, duration=0.01, transient=0.0, realizations=1, integrator="implicit")


def test_simulate_rms_fixed_and_adaptive_agree_on_the_paper_road():
    """At 10 m/s on the paper's road few sub-steps need splitting: both paths give the same rms."""
    kw = dict(duration=2.0, transient=0.5, realizations=2, seed=1)
    a = simulate_rms(10.0, 0.5, 0.5, **kw)
    f = simulate_rms(10.0, 0.5, 0.5, integrator="fixed", **kw)
    for k in METRIC_NAMES:
        assert a.rms[k] == pytest.approx(f.rms[k], rel=1e-4)
