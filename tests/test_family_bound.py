"""The clairvoyant bound of the vehicle family: the corners' adjoint against central differences
(with anti-roll bars), the recorded roads against the policies', the bound below its starts.  The
half car's problem, the same code, is checked against its own kernel in test_bound.py."""

import json

import numpy as np
import pytest

from halfcar_gym import FULL_MR_ENV, QUARTER_MR_ENV
from halfcar_gym.analysis.sensitivity import RoadProblem
from halfcar_gym.evaluation import bound
from halfcar_gym.evaluation.evaluate import road_seeds
from halfcar_gym.evaluation.family import family_grid, family_table
from halfcar_gym.physics import vehicles

SPEED = 12.0
SMALL = dict(realizations=2, duration=0.5, transient=0.1, seed=5)


@pytest.mark.parametrize("env_id", [QUARTER_MR_ENV, FULL_MR_ENV])
def test_the_adjoint_gradient_is_the_central_difference(env_id):
    prob = bound.road_problem(SPEED, 7, 60, 10, env_id)
    if env_id == FULL_MR_ENV:               # with anti-roll bars, which couple the corners
        veh = vehicles.full_car(anti_roll_front=2e4, anti_roll_rear=1e4)
        prob = RoadProblem(vehicle=veh, road=prob.road, i0=prob.i0, lag=prob.lag, x0=prob.x0, n_steps=60,
                                  n_transient=10)
    rng = np.random.default_rng(0)
    u = rng.uniform(0.1, 1.4, (60, prob.n_corners))
    _, g = prob.J_and_gradient(u)
    h = 1e-6
    for t in (0, 9, 10, 33, 59):
        k = (t, t % prob.n_corners)
        up, um = u.copy(), u.copy()
        up[k] += h
        um[k] -= h
        fd = (prob.J(up) - prob.J(um)) / (2 * h)
        assert g[k] == pytest.approx(fd, rel=1e-5, abs=1e-8)
    d = rng.standard_normal(u.shape)
    fd = (prob.J(u + h * d) - prob.J(u - h * d)) / (2 * h)
    assert np.sum(g * d) == pytest.approx(fd, rel=1e-5)


@pytest.mark.parametrize("env_id", [QUARTER_MR_ENV, FULL_MR_ENV])
def test_the_recorded_road_is_the_one_the_policies_meet(env_id):
    n_trans, n_rec = 20, 100
    cur, j_env = bound.policy_currents("skyhook-continuous", SPEED, speed_index=0, realizations=2,
                                       duration=n_rec * 0.005, transient=n_trans * 0.005, seed=5, env_id=env_id)
    for k, s in enumerate(road_seeds(5, 0, 2)):
        prob = bound.road_problem(SPEED, s, n_trans + n_rec, n_trans, env_id)
        assert prob.J(cur[k], smooth=False) == pytest.approx(j_env[k], rel=1e-12)


def test_the_full_cars_bound_lies_below_its_starts_and_the_environment_agrees(tmp_path):
    recs = bound.run_bound([SPEED], tmp_path, workers=1, progress=False, max_iter=60, probe_iter=15,
                           env_id=FULL_MR_ENV, **SMALL)
    (cell,) = recs
    roads = [json.loads(p.read_text()) for p in sorted((tmp_path / "bound").glob("*/road_*.json"))]
    assert len(roads) == 2 and cell["cell"]["policy"] == bound.POLICY and cell["cell"]["env_id"] == FULL_MR_ENV
    for k, r in enumerate(roads):
        assert r["J"] < min(r["start_J"].values())
        assert abs(r["J_optimiser"] / r["J"] - 1) < 0.005
        assert cell["J_per_road"][k] == pytest.approx(r["J"], rel=1e-12)
    refs = family_grid(list(bound.DEFAULT_STARTS), [SPEED], FULL_MR_ENV, tmp_path, **SMALL)
    for ref in refs:
        assert all(a < b for a, b in zip(cell["J_per_road"], ref["J_per_road"])), ref["cell"]["policy"]
        assert cell["start_J_per_road"][ref["cell"]["policy"]] == ref["J_per_road"]
    assert "| `clairvoyant` |" in family_table([cell, *refs]).splitlines()[4]       # the lowest row

    def fail(task):
        raise AssertionError("a finished road was optimised again")

    bound._road_task, saved = fail, bound._road_task
    try:
        again = bound.run_bound([SPEED], tmp_path, workers=1, progress=False, max_iter=60, probe_iter=15,
                                env_id=FULL_MR_ENV, **SMALL)
    finally:
        bound._road_task = saved
    assert again[0]["J_per_road"] == cell["J_per_road"]
