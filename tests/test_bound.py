"""Clairvoyant bound: adjoint gradient, brute force on a small problem, the bound below its starts."""

import itertools
import json
import math

import numpy as np
import pytest
from scipy.optimize import minimize

from halfcar_gym.analysis.sensitivity import RoadProblem
from halfcar_gym.control import hinf
from halfcar_gym.evaluation import bound
from halfcar_gym.evaluation.benchmark import run_grid
from halfcar_gym.evaluation.evaluate import road_seeds
from halfcar_gym.physics.metrics import weight_vector
from halfcar_gym.physics.simulator import HalfCarBatch
from halfcar_gym.support.reproducible import weighted_sum

SPEED = 12.0
SMALL = dict(realizations=2, duration=0.5, transient=0.1, seed=5)


def batch_problem(n_steps, n_transient, seed=11, n_cars=1):
    """A RoadProblem read straight from a HalfCarBatch's road buffer, and batches of cars on that road."""
    cars = HalfCarBatch(n_cars, min_speed=SPEED)
    cars.reset(SPEED, [np.random.default_rng(seed) for _ in range(n_cars)])
    road, i0, lag = cars.road_buffer()
    prob = RoadProblem.half_car(road=road[0].copy(), i0=i0, lag=float(lag[0]), x0=cars.state[0].copy(), n_steps=n_steps,
                       n_transient=n_transient)
    return prob, cars


def brute_force_J(cars, currents, n_transient):
    """J of Eq. (26) of every car (N,) for currents (N, T, 2) [A], from the batch kernel's mean squares."""
    n_steps = currents.shape[1]
    acc = np.zeros((cars.n, 8))
    for t in range(n_steps):
        res = cars.step(np.ascontiguousarray(currents[:, t]))
        if t >= n_transient:
            acc += res.mean_square
    return weighted_sum(acc / (n_steps - n_transient), weight_vector())


def test_adjoint_gradient_is_the_central_difference():
    prob, _ = batch_problem(60, 10)
    rng = np.random.default_rng(0)
    u = rng.uniform(0.1, 1.4, (60, 2))
    _, g = prob.J_and_gradient(u)
    h = 1e-6
    for k in [(0, 0), (9, 1), (10, 0), (33, 1), (59, 0), (59, 1)]:
        up, um = u.copy(), u.copy()
        up[k] += h
        um[k] -= h
        fd = (prob.J(up) - prob.J(um)) / (2 * h)
        # truncation O(h^2 J''') and rounding O(eps J / h) are both below 1e-9 here
        assert g[k] == pytest.approx(fd, rel=1e-5, abs=1e-8)
    d = rng.standard_normal((60, 2))
    fd = (prob.J(u + h * d) - prob.J(u - h * d)) / (2 * h)
    assert np.sum(g * d) == pytest.approx(fd, rel=1e-5)


def test_unsmoothed_forward_pass_is_the_batch_kernel():
    prob, cars = batch_problem(40, 8, n_cars=3)
    u = np.random.default_rng(1).uniform(0.0, 1.5, (3, 40, 2))
    direct = brute_force_J(cars, u, 8)
    for k in range(3):
        assert prob.J(u[k], smooth=False) == pytest.approx(direct[k], rel=1e-12)
        assert prob.J(u[k]) == pytest.approx(direct[k], rel=1e-3)      # the smoothing changes J little


def test_recorded_road_is_the_one_the_benchmark_policies_meet():
    n_trans, n_rec = 20, 100
    cur, j_env = bound.policy_currents("skyhook-continuous", SPEED, speed_index=0, realizations=2,
                                       duration=n_rec * 0.005, transient=n_trans * 0.005, seed=5)
    for k, s in enumerate(road_seeds(5, 0, 2)):
        prob = bound.road_problem(SPEED, s, n_trans + n_rec, n_trans)
        assert prob.J(cur[k], smooth=False) == pytest.approx(j_env[k], rel=1e-12)


def test_optimiser_beats_every_combination_of_a_brute_force_grid():
    """0.2 s, currents constant over four intervals: all 3^8 combinations of 0, 0.75, 1.5 A."""
    n_steps, n_int = 40, 4
    levels = (0.0, 0.75, 1.5)
    combos = np.array(list(itertools.product(levels, repeat=2 * n_int)))          # (6561, 8)
    prob, _ = batch_problem(n_steps, 0)
    # parameter q = (interval, damper) -> currents (T, 2)
    expand = np.repeat(np.arange(n_int), n_steps // n_int)

    def currents(theta):
        return np.asarray(theta).reshape(-1, n_int, 2)[:, expand, :]

    chunk = 3 ** 6            # batches of 729 cars on the same road keep the road buffers small
    grid_J = np.concatenate([brute_force_J(batch_problem(n_steps, 0, n_cars=chunk)[1],
                                           currents(combos[i:i + chunk]), 0) for i in range(0, len(combos), chunk)])
    best = int(np.argmin(grid_J))

    def fun(theta):
        j, g = prob.J_and_gradient(currents(theta)[0])
        return j, np.add.reduceat(g, np.arange(0, n_steps, n_steps // n_int), axis=0).ravel()

    res = minimize(fun, np.full(8, 0.75), jac=True, method="L-BFGS-B", bounds=[(0.0, 1.5)] * 8,
                   options={"ftol": 1e-14, "gtol": 1e-12, "maxiter": 500})
    j_opt = prob.J(currents(res.x)[0], smooth=False)
    assert j_opt <= grid_J[best]
    assert j_opt >= 0.95 * grid_J[best], "the grid's best lies close to the optimum of the same parametrisation"
    # free currents per control period can only do better still
    free = bound.optimise_currents(prob, {"grid-best": currents(combos[best])[0]}, max_iter=200, probe_iter=20)
    assert free["J_exact"] <= j_opt * (1 + 1e-9)


def test_bound_lies_below_its_starts_and_the_environment_agrees(tmp_path):
    recs = bound.run_bound([SPEED], tmp_path, workers=1, progress=False, max_iter=60, probe_iter=15, **SMALL)
    cell, limit = recs
    roads = [json.loads(p.read_text()) for p in sorted((tmp_path / "bound").glob("*/road_*.json"))]
    assert len(roads) == 2 and cell["cell"]["policy"] == bound.POLICY
    for k, r in enumerate(roads):
        assert r["J"] < min(r["start_J"].values())
        assert abs(r["J_optimiser"] / r["J"] - 1) < 0.005
        # the cell plays all roads together: a car's J does not depend on its batch
        assert cell["J_per_road"][k] == pytest.approx(r["J"], rel=1e-12)
    for name in bound.DEFAULT_STARTS:
        ref = run_grid([name], [SPEED], tmp_path, workers=1, progress=False, **SMALL)[0]
        assert all(a < b for a, b in zip(cell["J_per_road"], ref["J_per_road"])), name
        assert cell["start_J_per_road"][name] == ref["J_per_road"]

    def fail(task):
        raise AssertionError("a finished road was optimised again")

    bound._road_task, saved = fail, bound._road_task
    try:
        again = bound.run_bound([SPEED], tmp_path, workers=1, progress=False, max_iter=60, probe_iter=15, **SMALL)
    finally:
        bound._road_task = saved
    assert again[0]["J_per_road"] == cell["J_per_road"]
    # the benchmark reads the cell as one of its own (same roads, same settings)
    both = run_grid(["skyhook-continuous", bound.POLICY], [SPEED], tmp_path, workers=1, progress=False, **SMALL)
    assert both[1]["J_per_road"] == cell["J_per_road"]
    assert limit["cell"]["policy"] == bound.ACTIVE_POLICY and limit["J"] > 0


def test_lq_preview_limit_has_stopped_falling():
    lim = bound.lq_preview_limit(SPEED)
    d, j = np.array(lim["J_by_preview"]).T
    assert np.all(np.diff(j) < 0) and np.all(d[1:] == 2 * d[:-1])
    assert j[-2] - j[-1] < 1e-3 * j[-2]
    assert lim["J"] == j[-1] and lim["preview_distance"] == d[-1]
    no_preview = hinf.closed_loop_rms(hinf.design(SPEED, gamma=math.inf, with_filter=False), 0.0,
                                      feedback="state", measurement_noise=False, method="frequency")
    assert lim["J"] < no_preview.J


def test_bad_arguments_are_named(capsys):
    from halfcar_gym.cli import main

    assert main(["bound", "--realizations", "1"]) == 2
    assert "realizations" in capsys.readouterr().err
    with pytest.raises(ValueError, match="n_transient"):
        batch_problem(10, 10)


def test_processes_and_dask_give_the_same_bound(tmp_path):
    distributed = pytest.importorskip("distributed")
    tiny = dict(realizations=2, duration=0.3, transient=0.05, seed=2, progress=False, max_iter=20, probe_iter=5)
    local = bound.run_bound([SPEED], tmp_path / "local", workers=2, **tiny)[0]
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        remote = bound.run_bound([SPEED], tmp_path / "dask", scheduler=client, **tiny)[0]
    assert remote["J_per_road"] == pytest.approx(local["J_per_road"], rel=1e-9)


@pytest.mark.slow
def test_benchmark_record_bound_below_the_baselines(tmp_path):
    """A full benchmark record (2 s + 10 s at 10 m/s): below skyhook-continuous and the H-infinity
    equivalent on every road, the optimiser's J within 0.5 % of the environment's."""
    settings = dict(realizations=2, duration=10.0, transient=2.0, seed=0)
    cell = bound.run_bound([10.0], tmp_path, workers=2, progress=False,
                           start_from=["hinf-equivalent-preview"], **settings)[0]
    for name in ("skyhook-continuous", "hinf-equivalent-preview"):
        assert all(a < b for a, b in zip(cell["J_per_road"], cell["start_J_per_road"][name]))
    for j_opt, j in zip(cell["J_optimiser_per_road"], cell["J_per_road"]):
        assert abs(j_opt / j - 1) < 0.005
