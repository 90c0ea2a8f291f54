"""HalfCarBatch: road bookkeeping, input validation and the Monte-Carlo front-end."""

import numpy as np
import pytest

from halfcar_gym.analysis.montecarlo import ratio_with_ci, rms_with_ci, simulate_rms
from halfcar_gym.physics.params import VehicleParams
from halfcar_gym.physics.simulator import HalfCarBatch, SimulationDiverged

WB = VehicleParams().wheelbase


def rngs(n, seed=0):
    return [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(n)]


def test_rear_wheel_sees_front_road_delayed_by_wheelbase():
    """At V = (a + b) / (m T) the rear input at step k is the front input at step k - m."""
    m = 100
    speed = WB / (m * 5e-3)
    car = HalfCarBatch(1, min_speed=speed)
    car.reset(speed, rngs(1))
    front, rear = [], []
    for _ in range(3 * m):
        hf, hr = car.wheel_road(0)
        front.append(hf)
        rear.append(hr)
        car.step([0.0, 0.0])
    np.testing.assert_allclose(rear[m:], front[:-m], rtol=0, atol=1e-12)


def test_preview_reads_the_road_the_front_wheel_meets_later():
    speed, d = 12.0, 3.0
    car = HalfCarBatch(2, min_speed=speed, max_lookahead=5.0)
    car.reset(speed, rngs(2))
    ahead = car.road_ahead(np.array([d]))[:, 0]
    n_steps = int(round(d / speed / 5e-3))              # d / V = 0.25 s = 50 steps
    for _ in range(n_steps):
        car.step([0.0, 0.0])
    np.testing.assert_allclose([car.wheel_road(i)[0] for i in range(2)], ahead, rtol=0, atol=1e-12)


def test_reset_reproduces_and_starts_in_static_equilibrium():
    car = HalfCarBatch(3, min_speed=8.0)
    out = []
    for _ in range(2):
        car.reset(8.0, rngs(3, seed=11))
        res = car.step([[0.2, 0.4]] * 3)
        out.append(res.mean_square.copy())
    np.testing.assert_array_equal(out[0], out[1])
    car.reset(8.0, rngs(3, seed=11))
    hf, hr = car.wheel_road(1)
    x = car.state[1]
    np.testing.assert_allclose([x[4], x[6]], [hf, hr], rtol=1e-12)      # tyres relaxed
    np.testing.assert_allclose(x[0] + VehicleParams().a * x[2], hf, rtol=1e-12)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_actions_and_states_raise(bad):
    car = HalfCarBatch(1)
    car.reset(10.0, rngs(1))
    with pytest.raises(ValueError, match="finite"):
        car.step([bad, 0.0])
    with pytest.raises(ValueError, match="finite"):
        car.set_state(0, [bad] + [0.0] * 11)


def test_out_of_range_currents_are_clipped_and_reported():
    car = HalfCarBatch(2)
    car.reset(10.0, rngs(2))
    res = car.step([[2.0, 0.5], [0.5, 1.0]])
    assert res.clipped.tolist() == [True, False]
    np.testing.assert_array_equal(car.applied, [[1.5, 0.5], [0.5, 1.0]])


@pytest.mark.parametrize("kw, name", [({"dt": 0.0}, "dt"), ({"n": 0}, "n"), ({"model": "x"}, "model"),
                                      ({"substeps": 0}, "substeps"), ({"road_source": "x"}, "road_source"),
                                      ({"threads": 0}, "threads"), ({"threads": 10**6}, "threads"),
                                      ({"threads": 1.5}, "threads"), ({"threads": "2"}, "threads")])
def test_invalid_construction_names_the_argument(kw, name):
    with pytest.raises(ValueError, match=name):
        HalfCarBatch(**kw)


def test_speed_out_of_range_is_rejected():
    car = HalfCarBatch(1, min_speed=5.0)
    with pytest.raises(ValueError, match="speed"):
        car.reset(2.0, rngs(1))


def test_diverging_simulation_stops_with_a_clear_message():
    with pytest.raises(SimulationDiverged, match="smaller integration step"):
        simulate_rms(20.0, 1.5, 1.5, duration=2.0, transient=0.0, realizations=2, dt=0.01, integrator="fixed")


def test_confidence_interval_of_rms_covers_known_variance():
    """rms_with_ci on Gaussian data of known variance: the 95 % interval covers ~95 % of trials."""
    rng = np.random.default_rng(5)
    r, trials, sigma = 20, 2000, 2.0
    x = rng.normal(scale=sigma, size=(trials, r, 50))
    ms = (x**2).mean(axis=2)
    hits = 0
    for t in range(trials):
        rms, half = rms_with_ci(ms[t][:, None])
        hits += abs(rms[0] - sigma) <= half[0]
    p = hits / trials
    assert abs(p - 0.95) < 4 * np.sqrt(0.95 * 0.05 / trials)


def test_ratio_interval_covers_the_ratio_of_expectations():
    """Paired mean squares of short windows (a of 0.8 x + 0.3 e, b of x; x, e unit white noise):
    the interval of ratio_with_ci covers E[a] / E[b] = 0.73 in ~95 % of trials, while the mean
    of the per-window ratios a / b lies off it; exact proportionality gives the ratio, width 0."""
    rng = np.random.default_rng(6)
    trials, roads, window = 2000, 100, 10
    x, e = rng.normal(size=(2, trials, roads, window))
    a, b = ((0.8 * x + 0.3 * e) ** 2).mean(axis=2), (x**2).mean(axis=2)
    hits = 0
    for t in range(trials):
        ratio, half = ratio_with_ci(a[t], b[t])
        hits += abs(ratio - 0.73) <= half
    p = hits / trials
    assert abs(p - 0.95) < 4 * np.sqrt(0.95 * 0.05 / trials)
    per_window = (a / b).mean(axis=1)
    assert abs(per_window.mean() - 0.73) > 10 * per_window.std(ddof=1) / np.sqrt(trials)
    assert ratio_with_ci(2.5 * b[0], b[0]) == (pytest.approx(2.5), pytest.approx(0.0, abs=1e-12))
    with pytest.raises(ValueError, match="paired"):
        ratio_with_ci(a[0], b[0][:-1])
    with pytest.raises(ValueError, match="finite"):
        ratio_with_ci(np.r_[a[0][:-1], np.nan], b[0])


def test_monte_carlo_same_seed_same_numbers():
    a = simulate_rms(10.0, 0.5, 0.5, duration=5.0, transient=1.0, realizations=3, seed=4)
    b = simulate_rms(10.0, 0.5, 0.5, duration=5.0, transient=1.0, realizations=3, seed=4)
    assert a.rms == b.rms
    with pytest.raises(ValueError, match="current_front"):
        simulate_rms(10.0, 2.0, 0.5, duration=1.0)


def test_partial_reset_later_gives_the_same_episode_as_a_fresh_start():
    """A car reset mid-run (vector-env autoreset) replays exactly what a fresh batch gives."""
    seeds = rngs(2, seed=9)
    late = HalfCarBatch(2, min_speed=6.0)
    late.reset(6.0, rngs(2, seed=1))
    for _ in range(1500):                                # crosses road-buffer refills
        late.step([0.3, 0.3])
    late.reset([6.0, 6.0], [None, seeds[1]], mask=np.array([False, True]))
    fresh = HalfCarBatch(1, min_speed=6.0)
    fresh.reset(6.0, rngs(2, seed=9)[1:])
    for _ in range(1200):
        a = late.step([0.3, 0.8]).last[1].copy()
        b = fresh.step([[0.3, 0.8]]).last[0].copy()
        np.testing.assert_array_equal(a, b)


def test_current_lag_is_first_order_with_the_given_time_constant():
    """MRDamperParams.current_time_constant tau: a step command gives I(t) = I_c (1 - exp(-t / tau))."""
    from halfcar_gym.physics.params import MRDamperParams

    tau = 0.02
    lagged = MRDamperParams(current_time_constant=tau)
    car = HalfCarBatch(1, damper_front=lagged, damper_rear=MRDamperParams())
    car.reset(10.0, rngs(1))
    got = []
    for _ in range(10):
        car.step([1.2, 1.2])
        got.append(car.applied[0].copy())
    t = 5e-3 * np.arange(1, 11)
    np.testing.assert_allclose([g[0] for g in got], 1.2 * (1 - np.exp(-t / tau)), rtol=1e-12)
    np.testing.assert_array_equal([g[1] for g in got], 1.2)          # no lag at the rear
