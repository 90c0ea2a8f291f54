"""Model predictive control (halfcar_gym.control.mpc, baselines mpc-preview / mpc) against independent results.

* the prediction model against a numerical integration of the continuous active model
  (halfcar_gym.analysis.linear) with the road linear in time, state and the index of Eq. (26);
* the MR damper's force, band and inverse against the simulator's damper kernel, and the
  damper observer against the forces measured from the body accelerations of the simulation;
* without constraints the MPC tends to the continuous LQ regulator with preview (Riccati
  design of halfcar_gym.control.hinf with Gamma = inf) as the control period shrinks, and its closed-loop
  J on HalfCarActive-v0 matches the LQ preview J from the covariance analysis;
* currents always in [0, I_max]; a car's actions do not depend on its batch.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import halfcar_gym  # noqa: F401  (registers the environments)
from halfcar_gym import baselines, registry
from halfcar_gym.analysis.linear import active_model
from halfcar_gym.control import hinf, mpc
from halfcar_gym.evaluation.evaluate import evaluate, road_seeds
from halfcar_gym.physics import kernels
from halfcar_gym.physics.metrics import METRIC_NAMES, PAPER_WEIGHTS
from halfcar_gym.physics.params import MRDamperParams, VehicleParams

MR = "halfcar_gym/HalfCarMR-v0"
ACTIVE = "halfcar_gym/HalfCarActive-v0"
PREVIEW = tuple(0.5 * (k + 1) for k in range(10))


@pytest.mark.parametrize("damper_input", [True, False])
def test_one_step_prediction_and_cost_match_the_integrated_continuous_model(damper_input):
    speed, dt = 12.0, 0.005
    pm = mpc.prediction_model(speed, dt, damper_input=damper_input)
    v = VehicleParams()
    if damper_input:
        v = v.replace(damping_front=0.0, damping_rear=0.0)
    cm = active_model(speed, vehicle=v)
    rows = [cm.output_index(k) for k in METRIC_NAMES]
    w = np.array([PAPER_WEIGHTS[k] for k in METRIC_NAMES])
    rng = np.random.default_rng(3)
    for _ in range(3):
        x0 = rng.normal(0.0, 0.01, 8) * np.array([1, 10, 1, 10, 1, 30, 1, 30])
        u = rng.normal(0.0, 500.0, 2)
        r0, r1 = rng.normal(0.0, 0.02, 2), rng.normal(0.0, 0.02, 2)

        def rhs(t, s, u=u, r0=r0, r1=r1):
            h = r0 + (r1 - r0) * t / dt
            x = np.r_[s[:8], h]
            z = cm.C[rows] @ x + cm.D[rows] @ u
            return np.r_[(cm.F @ x + cm.G @ u)[:8], w @ z ** 2]

        sol = solve_ivp(rhs, (0.0, dt), np.r_[x0, 0.0], method="DOP853", rtol=1e-12, atol=1e-15)
        zeta = np.r_[x0, u, r0, r1]
        x1 = pm.A @ x0 + pm.B @ u + pm.E @ np.r_[r0, r1]
        np.testing.assert_allclose(x1, sol.y[:8, -1], rtol=1e-8, atol=1e-12)
        np.testing.assert_allclose(zeta @ pm.W @ zeta, sol.y[8, -1] / dt, rtol=1e-8)
    # strokes and stroke rates
    x = rng.standard_normal(8)
    a, b = v.a, v.b
    np.testing.assert_allclose(pm.strokes @ x, [x[0] + a * x[2] - x[4], x[0] - b * x[2] - x[6],
                                                x[1] + a * x[3] - x[5], x[1] - b * x[3] - x[7]], rtol=1e-12)


def test_damper_force_band_and_inverse_agree_with_the_simulator_kernel():
    d = MRDamperParams()
    dv = mpc.damper_vector(d)
    p = kernels.pack_params(VehicleParams(), d, d)
    rng = np.random.default_rng(0)
    currents = np.linspace(0.0, d.current_max, 301)
    for _ in range(50):
        e, de = rng.normal(0, 0.02), rng.normal(0, 0.3)
        y1, z = rng.normal(0, 0.01), rng.uniform(-0.06, 0.06)
        forces = []
        for cur in currents:
            dx = np.zeros(12)
            x = np.zeros(12)
            # body corner at stroke e above a wheel at rest: y_c = e, dy_c = de, pitch 0
            x[0], x[1], x[8], x[9] = e, de, y1, z
            uf, _ = kernels.rhs(x, 0.0, 0.0, p, kernels.SEMI_ACTIVE, cur, 0.0, dx)
            assert mpc.damper_force(e, de, y1, z, cur, dv) == pytest.approx(uf, rel=1e-12, abs=1e-9)
            forces.append(uf)
        forces = np.array(forces)
        lo, hi = mpc.force_band(e, de, y1, z, dv)
        assert lo == pytest.approx(forces.min(), abs=1e-6 * (1 + abs(lo)))
        assert hi == pytest.approx(forces.max(), abs=1e-6 * (1 + abs(hi)))
        for target in rng.uniform(lo, hi, 3):
            cur = mpc.current_for_force(target, e, de, y1, z, dv)
            assert 0.0 <= cur <= d.current_max
            assert mpc.damper_force(e, de, y1, z, cur, dv) == pytest.approx(target, abs=1e-6 * (1 + abs(target)))
        below = mpc.current_for_force(lo - 100.0, e, de, y1, z, dv)
        assert mpc.damper_force(e, de, y1, z, below, dv) == pytest.approx(lo, abs=1e-6 * (1 + abs(lo)))


def test_damper_observer_follows_the_simulated_damper_forces():
    """Integrating the damper model along the observed strokes reproduces the forces the body
    accelerations of the nonlinear simulation show (the observer behind the force band)."""
    env = gym.make(MR, speed=10.0)
    obs, _ = env.reset(seed=4)
    dv = np.stack([mpc.damper_vector(MRDamperParams())] * 2)
    state = np.zeros((1, 2, 2))
    lay = baselines.base.ObservationLayout(env.unwrapped.config)
    clipped = registry.make("clipped-optimal", env)
    rng = np.random.default_rng(1)
    errs, forces = [], []
    old = lay.strokes(obs[None, :])
    for k in range(600):
        a = rng.uniform(-1, 1, 2).astype(np.float32)
        obs, *_ = env.step(a)
        new = lay.strokes(obs[None, :])
        cur = np.column_stack([lay.get(obs[None, :], "applied_front"), lay.get(obs[None, :], "applied_rear")])
        mpc.damper_advance(state, old[:, :2], old[:, 2:], new[:, :2], new[:, 2:], cur, dv, 0.005, 10)
        old = new
        est = [mpc.damper_force(new[0, c], new[0, 2 + c], state[0, c, 0], state[0, c, 1], cur[0, c], dv[c])
               for c in range(2)]
        if k >= 100:
            errs.append(np.array(est) - clipped.damper_forces(obs[None, :])[0])
            forces.append(clipped.damper_forces(obs[None, :])[0])
    errs, forces = np.array(errs), np.array(forces)
    assert np.all(np.sqrt(np.mean(errs ** 2, axis=0)) < 0.03 * np.sqrt(np.mean(forces ** 2, axis=0)))


@pytest.mark.parametrize("name", ["mpc-preview", "mpc"])
def test_kalman_filter_tracks_the_simulated_states_from_the_measured_observation(name):
    """The filter's estimate against the nonlinear simulator's true states (MR car, measured
    observation); without the road preview the absolute heights are not observed, so there
    the check is on the velocities and on the strokes derived from the estimate."""
    env = gym.make(MR, speed=10.0)
    pol = registry.make(name, env)
    obs, _ = env.reset(seed=3)
    true, est = [], []
    for k in range(800):
        a = pol.act(obs)                          # the estimate at the observation's time
        if k >= 200:
            true.append(env.unwrapped._core.batch.state[0, :8].copy())
            est.append(next(iter(pol.controllers.controllers.values()))._xhat[0, :8].copy())
        obs, *_ = env.step(a)
    true, est = np.array(true), np.array(est)
    rows = next(iter(pol.controllers.controllers.values())).design.model.strokes[:2].T
    if name == "mpc":
        true, est = np.hstack([true[:, 1::2], true @ rows]), np.hstack([est[:, 1::2], est @ rows])
    err = np.sqrt(np.mean((est - true) ** 2, axis=0))
    assert np.all(err < 0.05 * np.sqrt(np.mean(true ** 2, axis=0))), err / np.sqrt(np.mean(true ** 2, axis=0))


def test_unconstrained_mpc_tends_to_the_continuous_lq_regulator_with_preview():
    """First force of the unconstrained MPC = -K x + preview feedforward of the LQ design
    (hinf.design at Gamma = inf), to first order in the control period."""
    speed = 10.0
    ctrl = hinf.design(speed, gamma=math.inf, with_filter=False)
    errors = []
    for dt in (0.001, 0.0005):
        pm = mpc.prediction_model(speed, dt, damper_input=False)
        d = mpc.mpc_design(pm, 5, mode="preview", preview_points=PREVIEW, preview_distance=5.0)
        x = d.road_distances
        ff = ctrl.feedforward(5.0, rear_preview=True, distances=x)
        road_map = ff.gain - ctrl.K[:, 8:10] @ d.wheel_road           # preview + road under the wheels
        rel = []
        for prof in (np.sin(0.7 * x) + 0.3 * np.cos(2.1 * x), np.exp(-((x - 1.0) / 0.5) ** 2)):
            a, b = d.lq_map[:, 8:] @ prof, road_map @ prof
            rel.append(np.abs(a - b).max() / np.abs(b).max())
        gain = np.abs(d.lq_map[:, :8] + ctrl.K[:, :8]).max() / np.abs(ctrl.K[:, :8]).max()
        errors.append(max(max(rel), gain))
    assert errors[1] < 0.03
    assert errors[1] < 0.6 * errors[0]           # first-order convergence in dt


def test_passive_tail_cost_to_go_is_the_simulated_cost_of_the_passive_law():
    """x' P x of the passive tail = the sum of the period costs of u = -c (stroke rate), simulated."""
    pm = mpc.prediction_model(10.0, 0.005)
    d = mpc.mpc_design(pm, 3, mode="mean", tail_damping=1000.0)
    k = 1000.0 * pm.strokes[2:]
    x0 = np.array([0.01, 0.1, -0.005, 0.05, 0.002, -0.3, 0.0, 0.2])
    x, total = x0.copy(), 0.0
    for _ in range(40000):
        u = -k @ x
        zeta = np.r_[x, u, np.zeros(4)]
        total += zeta @ pm.W @ zeta
        x = pm.A @ x + pm.B @ u
    assert x0 @ d.P @ x0 == pytest.approx(total, rel=1e-8)


def _lq_preview_check(realizations: int, duration: float):
    speed = 10.0
    kw = dict(force_max=1e5, observation="full")
    env = gym.make(ACTIVE, **kw)
    pol = registry.make("mpc-preview", env, horizon=5)
    assert pol.tail_damping is None                                  # the LQ tail on the active car
    res = evaluate(pol, speed, env_id=ACTIVE, env_kwargs=kw, realizations=realizations, duration=duration)
    lq = hinf.closed_loop_rms(hinf.design(speed, gamma=math.inf, with_filter=False), 5.0, rear_preview=True,
                              feedback="state").J
    se = res.J_ci95 / 1.96
    # sampling error (3 standard errors of the road mean) + 5 % for the 5 ms sample-and-hold
    assert abs(res.J - lq) < 3.0 * se + 0.05 * lq, (res.J, res.J_ci95, lq)


def test_unconstrained_mpc_on_the_active_car_reaches_the_lq_preview_index():
    _lq_preview_check(realizations=4, duration=5.0)


@pytest.mark.slow
def test_unconstrained_mpc_on_the_active_car_reaches_the_lq_preview_index_precisely():
    _lq_preview_check(realizations=24, duration=30.0)


@pytest.mark.parametrize("name", ["mpc-preview", "mpc"])
def test_currents_stay_in_the_damper_range_on_a_rough_road(name):
    env = gym.make(MR, speed=15.0, road_class="E")
    pol = registry.make(name, env)
    obs, _ = env.reset(seed=7)
    imax = MRDamperParams().current_max
    physical = pol._physical
    seen = []
    pol._physical = lambda o: seen.append(physical(o)) or seen[-1]       # the currents before the mapping
    for _ in range(300):
        a = pol.act(obs)
        assert np.all((seen[-1] >= 0.0) & (seen[-1] <= imax))
        obs, _, term, _, info = env.step(a)
        assert not info["action_clipped"] and not info["diverged"] and not term
    assert np.all(list(pol.controllers.controllers.values())[0].status == 1)          # OSQP: solved


@pytest.mark.parametrize("name", ["mpc-preview", "mpc"])
def test_a_car_gets_the_same_actions_alone_and_in_a_batch(name):
    speed, n, steps = 12.0, 3, 60
    seeds = road_seeds(9, 0, n)
    venv = gym.make_vec(MR, num_envs=n, vectorization_mode="vector_entry_point", speed=speed)
    pol = registry.make(name, venv)
    obs, _ = venv.reset(seed=seeds)
    batch = []
    for _ in range(steps):
        a, _ = pol.predict(obs)
        batch.append(a)
        obs, *_ = venv.step(a)
    batch = np.array(batch)
    for k in (0, 2):
        env = gym.make(MR, speed=speed)
        alone = registry.make(name, env)
        o, _ = env.reset(seed=seeds[k])
        for t in range(steps):
            a = alone.act(o)
            assert a.tobytes() == batch[t, k].tobytes()
            o, *_ = env.step(a)


def test_vector_env_with_speed_draws_and_resets_and_an_env_without_preview():
    from halfcar_gym.envs.vector import HalfCarMRVectorEnv

    env = HalfCarMRVectorEnv(num_envs=3, max_episode_steps=120, speed_range=(8.0, 16.0))
    pol = registry.make("mpc-preview", env)
    obs, _ = env.reset(seed=2)
    start = np.ones(3, dtype=bool)
    for _ in range(300):
        actions, _ = pol.predict(obs, episode_start=start)
        assert actions.shape == (3, 2) and np.all(np.abs(actions) <= 1)
        obs, r, term, trunc, info = env.step(actions)
        start = term | trunc
        assert np.all(np.isfinite(r)) and not info["diverged"].any()
    single = gym.make(MR, preview_distance=0.0)
    pol = registry.make("mpc", single)
    o, _ = single.reset(seed=1)
    for _ in range(100):
        o, r, *_ = single.step(pol.act(o))
        assert np.isfinite(r)


def test_bad_arguments_name_the_field():
    env = gym.make(MR)
    with pytest.raises(ValueError, match="horizon"):
        registry.make("mpc-preview", env, horizon=0)
    with pytest.raises(ValueError, match="feedback"):
        registry.make("mpc", env, feedback="state")
    with pytest.raises(ValueError, match="preview_distance"):
        registry.make("mpc-preview", env, preview_distance=8.0)
    with pytest.raises(ValueError, match="env"):
        registry.make("mpc-preview", gym.make(MR, preview_distance=0.0))
    assert baselines.supports("mpc", gym.make(MR, preview_distance=0.0))
    with pytest.raises(ValueError, match="mode"):
        mpc.mpc_design(mpc.prediction_model(10.0, 0.005), 5, mode="oracle")
