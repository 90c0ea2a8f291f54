"""The MPC on the vehicle family (halfcar_gym.control.mpc.family_prediction_model, mpc-preview / mpc
on QuarterCarMR-v0 and FullCarMR-v0) against independent results.

* the family's prediction model of the half car built from its corners equals the half car's
  own (assembled from Eqs. 4-7 by halfcar_gym.analysis.linear), semi-active and active;
* the full car's one-step prediction and period cost against a numerical integration of its
  continuous model (halfcar_gym.analysis.family) with the roads linear in time;
* the filter's estimate against the simulated states; currents in [0, I_max] and every QP solved
  on a rough road; a car's actions do not depend on its batch.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import halfcar_gym  # noqa: F401  (registers the environments)
from halfcar_gym import FULL_MR_ENV, QUARTER_MR_ENV, registry
from halfcar_gym.analysis.family import family_model
from halfcar_gym.control import mpc
from halfcar_gym.evaluation.evaluate import road_seeds
from halfcar_gym.physics import vehicles
from halfcar_gym.physics.vehicle_simulator import metric_weights


@pytest.mark.parametrize("damper_input", [True, False])
def test_the_family_model_of_the_half_car_is_the_half_cars_own(damper_input):
    speed, dt = 14.0, 0.005
    half = mpc.prediction_model(speed, dt, damper_input=damper_input)
    fam = mpc.family_prediction_model(vehicles.half_car(), speed, dt, tracks="identical", damper_input=damper_input)
    for name in ("A", "B", "E", "W", "strokes"):
        a, b = getattr(half, name), getattr(fam, name)
        np.testing.assert_allclose(b, a, rtol=1e-9, atol=1e-9 * np.abs(a).max(), err_msg=name)
    np.testing.assert_allclose(fam.lags, half.lags, rtol=1e-12)
    assert fam.pole == pytest.approx(half.pole, rel=1e-12)
    d_half = mpc.mpc_design(half, 5, mode="preview", preview_points=(1.0, 2.0, 3.0), preview_distance=3.0)
    d_fam = mpc.mpc_design(fam, 5, mode="preview", preview_points=(1.0, 2.0, 3.0), preview_distance=3.0)
    np.testing.assert_allclose(d_fam.lq_map, d_half.lq_map, rtol=1e-7, atol=1e-7 * np.abs(d_half.lq_map).max())


def test_the_full_cars_one_step_prediction_and_cost_match_its_integrated_continuous_model():
    speed, dt = 12.0, 0.005
    veh = vehicles.full_car(anti_roll_front=2e4, anti_roll_rear=2e4)
    pm = mpc.family_prediction_model(veh, speed, dt, damper_input=True)
    cm = family_model(vehicles.Vehicle(**{**veh.__dict__, "corners": tuple(
        vehicles.Corner(**{**c.__dict__, "damping": 0.0}) for c in veh.corners)}), speed, model="active")
    w = np.asarray(metric_weights(veh))
    nx = pm.A.shape[0]
    rng = np.random.default_rng(5)
    for _ in range(3):
        x0 = rng.normal(0.0, 0.01, nx) * np.tile([1.0, 10.0], nx // 2)
        u = rng.normal(0.0, 500.0, 4)
        r0, r1 = rng.normal(0.0, 0.02, 4), rng.normal(0.0, 0.02, 4)

        def rhs(t, s, u=u, r0=r0, r1=r1):
            x = np.r_[s[:nx], r0 + (r1 - r0) * t / dt]
            z = cm.C @ x + cm.D @ u
            return np.r_[(cm.F0 @ x + cm.G @ u)[:nx], w @ z ** 2]

        sol = solve_ivp(rhs, (0.0, dt), np.r_[x0, 0.0], method="DOP853", rtol=1e-12, atol=1e-15)
        zeta = np.r_[x0, u, r0, r1]
        np.testing.assert_allclose(pm.A @ x0 + pm.B @ u + pm.E @ np.r_[r0, r1], sol.y[:nx, -1], rtol=1e-8, atol=1e-12)
        np.testing.assert_allclose(zeta @ pm.W @ zeta, sol.y[nx, -1] / dt, rtol=1e-8)
    # the strokes: body point above each corner minus its wheel
    x = rng.standard_normal(nx)
    q, dq = x[0::2], x[1::2]
    for j, c in enumerate(veh.corners):
        assert pm.strokes[j] @ x == pytest.approx(q[0] + c.x * q[1] + c.y * q[2] - q[3 + j], rel=1e-12)
        assert pm.strokes[4 + j] @ x == pytest.approx(dq[0] + c.x * dq[1] + c.y * dq[2] - dq[3 + j], rel=1e-12)


@pytest.mark.parametrize("env_id", [QUARTER_MR_ENV, FULL_MR_ENV])
def test_the_filter_tracks_the_simulated_states(env_id):
    """With preview the road under the wheels is measured; the estimates of every velocity, every
    stroke and the body's heave and pitch follow the nonlinear simulation's.  (The family's
    observation has no accelerations, so the body's absolute roll angle, and with it the left
    and right wheels' heights, is seen only through the slow effect of the tyres' deflection
    difference; its estimate is off by about 10 % rms and not checked here.)"""
    env = gym.make(env_id, speed=10.0)
    pol = registry.make("mpc-preview", env)
    obs, _ = env.reset(seed=3)
    veh = env.unwrapped.config.vehicle
    nb, nc = veh.body_dofs, len(veh.corners)
    nx = 2 * (nb + nc)
    true, est = [], []
    for k in range(800):
        a = pol.act(obs)
        if k >= 200:
            true.append(env.unwrapped.batch.state[0, :nx].copy())
            est.append(next(iter(pol.controllers.controllers.values()))._xhat[0, :nx].copy())
        obs, *_ = env.step(a)
    strokes = next(iter(pol.controllers.controllers.values())).design.model.strokes[:nc].T
    pick = np.r_[1:nx:2, 0:min(nb, 2) * 2:2]              # every velocity, the heave and pitch
    true, est = np.hstack([np.array(true)[:, pick], np.array(true) @ strokes]), \
        np.hstack([np.array(est)[:, pick], np.array(est) @ strokes])
    err = np.sqrt(np.mean((est - true) ** 2, axis=0))
    assert np.all(err < 0.05 * np.sqrt(np.mean(true ** 2, axis=0))), err / np.sqrt(np.mean(true ** 2, axis=0))


@pytest.mark.parametrize("name", ["mpc-preview", "mpc"])
def test_currents_stay_in_the_damper_range_and_every_qp_is_solved_on_a_rough_road(name):
    env = gym.make(FULL_MR_ENV, speed=15.0, road_class="E")
    pol = registry.make(name, env)
    obs, _ = env.reset(seed=7)
    imax = env.unwrapped.config.vehicle.corners[0].damper.current_max
    physical = pol._physical
    seen = []
    pol._physical = lambda o: seen.append(physical(o)) or seen[-1]
    for _ in range(300):
        a = pol.act(obs)
        assert seen[-1].shape == (1, 4) and np.all((seen[-1] >= 0.0) & (seen[-1] <= imax))
        obs, _, term, _, info = env.step(a)
        assert not info["diverged"] and not term
        assert np.all(list(pol.controllers.controllers.values())[0].status == 1)          # OSQP: solved


@pytest.mark.parametrize("name", ["mpc-preview", "mpc"])
def test_a_full_car_gets_the_same_actions_alone_and_in_a_batch(name):
    speed, n, steps = 12.0, 3, 40
    seeds = road_seeds(9, 0, n)
    venv = gym.make_vec(FULL_MR_ENV, num_envs=n, vectorization_mode="vector_entry_point", speed=speed)
    pol = registry.make(name, venv)
    obs, _ = venv.reset(seed=seeds)
    batch = []
    for _ in range(steps):
        a, _ = pol.predict(obs)
        batch.append(a)
        obs, *_ = venv.step(a)
    batch = np.array(batch)
    env = gym.make(FULL_MR_ENV, speed=speed)
    alone = registry.make(name, env)
    o, _ = env.reset(seed=seeds[2])
    for t in range(steps):
        a = alone.act(o)
        assert a.tobytes() == batch[t, 2].tobytes()
        o, *_ = env.step(a)


def test_with_the_lq_tail_the_unconstrained_optimum_does_not_depend_on_the_horizon():
    """The LQ regulator with preview, the target force of the family's clipped-optimal law: with
    the exact LQ cost-to-go after the horizon, the first force of the unconstrained optimum is the
    same for 1 and 12 constrained steps (Bellman's principle)."""
    pm = mpc.family_prediction_model(vehicles.full_car(anti_roll_front=2e4), 12.0, 0.005)
    pts = tuple(0.5 * (k + 1) for k in range(10))
    one, many = (mpc.mpc_design(pm, n, mode="preview", preview_points=pts, preview_distance=5.0) for n in (1, 12))
    np.testing.assert_allclose(one.lq_map, many.lq_map, rtol=1e-7, atol=1e-7 * np.abs(many.lq_map).max())


@pytest.mark.parametrize("env_id", [QUARTER_MR_ENV, FULL_MR_ENV])
def test_the_family_clipped_optimal_law_switches_between_0_and_i_max(env_id):
    env = gym.make(env_id, speed=10.0)
    pol = registry.make("clipped-optimal", env)
    obs, _ = env.reset(seed=2)
    imax = env.unwrapped.config.vehicle.corners[0].damper.current_max
    seen = set()
    for _ in range(200):
        obs, _, term, _, info = env.step(pol.act(obs))
        seen |= set(np.round(info["currents"], 12).tolist())
        assert not term
    assert seen == {0.0, imax}
