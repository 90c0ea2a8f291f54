"""Reference policies: registry, support matrix, full episodes from observations alone."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import halfcar_gym  # noqa: F401  (registers the environments)
from halfcar_gym import FULL_MR_ENV, baselines, registry
from halfcar_gym.envs.vector import HalfCarActiveVectorEnv, HalfCarMRVectorEnv

#: every (policy, environment) the support matrix claims; the EL-optimal search on the full car
#: (a few dozen linearizations on isotropic tracks) runs with the slow tests
CLAIMS = [pytest.param(name, env_id, marks=[pytest.mark.slow] if (name, env_id) == ("el-optimal", FULL_MR_ENV) else [])
          for name, envs in baselines.support_matrix().items() for env_id in envs]


def test_registry_and_matrix():
    assert set(baselines.support_matrix()) == {
        "soft", "hard", "hinf-equivalent", "hinf-equivalent-preview", "el-optimal", "skyhook", "skyhook-continuous",
        "groundhook", "hybrid", "clipped-optimal", "hinf-active", "hinf-active-preview", "mpc", "mpc-preview"}
    with pytest.raises(ValueError, match="policy must be one of"):
        registry.make("nope", gym.make("halfcar_gym/HalfCarMR-v0"))
    mr = gym.make("halfcar_gym/HalfCarActive-v0")
    with pytest.raises(ValueError, match="env"):
        registry.make("soft", mr)
    assert not baselines.supports("soft", mr)
    no_preview = gym.make("halfcar_gym/HalfCarActive-v0", preview_distance=0.0)
    assert not baselines.supports("hinf-active-preview", no_preview)
    with pytest.raises(ValueError, match="env"):
        registry.make("hinf-active-preview", no_preview)


@pytest.mark.parametrize("name,env_id", CLAIMS)
def test_full_episode_on_claimed_env(name, env_id):
    """The policy is built on one env instance and drives another: it reads only observations."""
    speed = 12.0
    policy = registry.make(name, gym.make(env_id, speed=speed))
    env = gym.make(env_id, speed=speed)
    assert baselines.supports(name, env)
    obs, _ = env.reset(seed=5)
    policy.reset()
    steps, total, done = 0, 0.0, False
    while not done:
        a = policy.act(obs)
        assert a.shape == env.action_space.shape and a.dtype == np.float32 and env.action_space.contains(a)
        obs, r, term, trunc, info = env.step(a)
        assert not info["diverged"]
        total += r
        steps += 1
        done = term or trunc
    assert steps == halfcar_gym.MAX_EPISODE_STEPS and np.isfinite(total)


@pytest.mark.parametrize("name", ["skyhook", "clipped-optimal", "hinf-equivalent", "hinf-active-preview"])
def test_predict_on_vector_env_with_resets(name):
    """SB3-shaped predict: batched observations, episode_start resets, different speeds."""
    cls = HalfCarMRVectorEnv if "semi-active" in baselines.models_of(name) else HalfCarActiveVectorEnv
    env = cls(num_envs=3, max_episode_steps=150, speed_range=(8.0, 16.0))
    policy = registry.make(name, env)
    obs, _ = env.reset(seed=2)
    start = np.ones(3, dtype=bool)
    state = None
    for _ in range(400):
        actions, state = policy.predict(obs, state, episode_start=start)
        assert actions.shape == (3, 2) and np.all(np.abs(actions) <= 1)
        obs, r, term, trunc, info = env.step(actions)
        start = term | trunc
        assert np.all(np.isfinite(r))


def test_semi_active_actions_map_to_currents():
    env = gym.make("halfcar_gym/HalfCarMR-v0", speed=10.0)
    obs, _ = env.reset(seed=0)
    for name, expect in (("soft", 0.0), ("hard", 1.5)):
        p = registry.make(name, env)
        _, _, _, _, info = env.step(p.act(obs))
        np.testing.assert_allclose(info["currents"], [expect, expect])


def test_equivalent_policy_interpolates_node_currents():
    from halfcar_gym.control.equivalence import equivalent_currents

    env = gym.make("halfcar_gym/HalfCarMR-v0", speed=10.5)
    p = registry.make("hinf-equivalent-preview", env, grid=(10.0, 11.0))
    lo = equivalent_currents(10.0, 5.0).currents
    hi = equivalent_currents(11.0, 5.0).currents
    np.testing.assert_allclose(p.currents(10.5), 0.5 * (np.array(lo) + np.array(hi)), rtol=1e-9)
    obs, _ = env.reset(seed=0)
    _, _, _, _, info = env.step(p.act(obs))
    np.testing.assert_allclose(info["currents"], p.currents(10.5), rtol=1e-6)


def test_continuous_skyhook_law_from_simulator_state():
    """Currents from the simulator's true velocities: I_max min(1, |v_b|/v_sat) while v_b v_rel > 0."""
    env = gym.make("halfcar_gym/HalfCarMR-v0", speed=15.0)
    v = env.unwrapped.core.config.vehicle
    cont = registry.make("skyhook-continuous", env, saturation_speed=0.1)
    onoff = registry.make("skyhook", env)
    sharp = registry.make("skyhook-continuous", env, saturation_speed=1e-9)
    obs, _ = env.reset(seed=3)
    partial = 0
    for _ in range(400):
        x = env.unwrapped.core.batch.state[0]
        vb = np.array([x[1] + v.a * x[3], x[1] - v.b * x[3]])
        vrel = vb - np.array([x[5], x[7]])
        expect = np.where(vb * vrel > 0, 1.5 * np.minimum(1.0, np.abs(vb) / 0.1), 0.0)
        a = cont.act(obs)
        np.testing.assert_allclose(0.75 * (a + 1.0), expect, atol=2e-6)   # action -1..1 is 0..1.5 A
        np.testing.assert_array_equal(sharp.act(obs), onoff.act(obs))
        partial += int(np.any((expect > 0) & (expect < 1.5)))
        obs, *_ = env.step(a)
    assert partial > 50
    with pytest.raises(ValueError, match="saturation_speed"):
        registry.make("skyhook-continuous", env, saturation_speed=0.0)


def test_per_speed_controllers_reset_a_row_that_changes_speed():
    """One controller per speed; a row that moves to another speed is reset in its new one."""
    from halfcar_gym.baselines.base import PerSpeedControllers

    class Recorder:
        def __init__(self, speed, n):
            self.speed, self.resets = speed, []

        def reset(self, mask):
            self.resets.append(np.flatnonzero(mask).tolist())

    ctl = PerSpeedControllers(Recorder)
    ctl.start(3)
    first = {c.speed: rows.tolist() for rows, c in ctl.groups(np.array([10.0, 20.0, 10.0]))}
    assert first == {10.0: [0, 2], 20.0: [1]}
    assert ctl.controllers[10.0].resets == [[0, 2]] and ctl.controllers[20.0].resets == [[1]]
    list(ctl.groups(np.array([10.0, 20.0, 10.0])))           # same speeds: nothing reset
    assert ctl.controllers[10.0].resets == [[0, 2]]
    list(ctl.groups(np.array([20.0, 20.0, 10.0])))           # row 0 moves to 20 m/s
    assert ctl.controllers[20.0].resets == [[1], [0]] and len(ctl.controllers) == 2
