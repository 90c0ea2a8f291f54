"""Residual policies and LQ potential shaping, each against an independent construction."""

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from halfcar_gym.agents import load  # noqa: E402
from halfcar_gym.agents.residual import HeldLaw, ResidualSpec, ResidualVecEnv, compose  # noqa: E402
from halfcar_gym.agents.shaping import LQPotentialShaping, lq_value_matrix  # noqa: E402
from halfcar_gym.agents.train import load_config  # noqa: E402
from halfcar_gym.agents.trainers import train  # noqa: E402

from halfcar_gym import (
    registry,
)
from halfcar_gym.envs.sb3 import make_sb3_vec_env  # noqa: E402

pytestmark = pytest.mark.rl

ENV = "halfcar_gym/HalfCarMR-v0"
KW = {"speed_range": [5.0, 24.0], "preview_distance": 5.0, "preview_points": 10}


def test_compose_is_the_clipped_sum():
    b = np.array([[-1.0, 1.0], [0.5, -0.2]])
    r = np.array([[0.3, 0.4], [-0.5, 0.0]])
    np.testing.assert_array_equal(compose(b, r, 2.0), np.float32([[-0.4, 1.0], [-0.5, -0.2]]))
    np.testing.assert_array_equal(compose(b, np.zeros_like(b), 2.0), b.astype(np.float32))


def test_bad_residual_spec_is_a_clear_error():
    with pytest.raises(ValueError, match="base"):
        ResidualSpec({"base": "nope"}, ENV, KW)
    with pytest.raises(ValueError, match="authority"):
        ResidualSpec({"base": "skyhook", "authority": 3.0}, ENV, KW)
    with pytest.raises(ValueError, match="repeat"):
        ResidualSpec({"base": "skyhook", "repeat": 0}, ENV, KW)
    with pytest.raises(ValueError, match="space"):
        ResidualSpec({"base": "skyhook", "space": "torque"}, ENV, KW)
    with pytest.raises(ValueError, match="force"):            # on-off skyhook asks for no force
        ResidualSpec({"base": "skyhook", "space": "force"}, ENV, KW)


def rollout(n_steps, speed=12.0, seed=1, **env_kwargs):
    """Observations of continuous skyhook driving the paper's road."""
    env = gym.make(ENV, speed=speed, **(env_kwargs or {"preview_distance": 5.0, "preview_points": 10}))
    sky = registry.make("skyhook-continuous", env.unwrapped)
    obs, _ = env.reset(seed=seed)
    out = []
    for _ in range(n_steps):
        out.append(obs)
        obs, *_ = env.step(sky.act(obs))
    return np.array(out), sky


def test_force_residual_of_zero_is_continuous_skyhook_exactly():
    obs, sky = rollout(400)
    spec = ResidualSpec({"base": "skyhook-continuous", "space": "force"}, ENV, KW)
    np.testing.assert_array_equal(spec.act(obs, np.zeros((len(obs), 2))), sky.predict(obs)[0])


def test_force_residual_only_ever_pushes_against_the_stroke():
    """Asking for the full upward body force gives the full current exactly when the damper is
    compressed (stroke rate < 0, its force then lifts the body) and none in extension; asking
    for the full downward force the reverse, at every corner."""
    obs, sky = rollout(400)
    spec = ResidualSpec({"base": "skyhook-continuous", "space": "force"}, ENV, KW)
    rate = sky.layout.strokes(obs)[:, 2:]
    assert (rate > 0).any() and (rate < 0).any()
    full, off = 1.0, -1.0                                      # actions of I_max and of 0 A
    for sign in (1.0, -1.0):
        a = spec.act(obs, np.full((len(obs), 2), sign))
        pushes = sign * rate < 0
        np.testing.assert_array_equal(a[pushes], full)
        np.testing.assert_array_equal(a[~pushes & (rate != 0)], off)


def test_held_law_decides_every_repeat_periods_and_is_the_law_at_one():
    """A searched law acted out as a correction on continuous skyhook: with repeat 1 its action is
    the law's own at every step; with repeat 3 the correction taken at steps 0, 3, 6, ... is held
    while skyhook still acts on each step's observation."""
    law = load("es-preview-memory")
    kw = {k: v for k, v in law.env_kwargs.items() if k != "speed_range"}
    obs, _ = rollout(300, **kw)
    held = HeldLaw(ResidualSpec({"base": "skyhook-continuous", "space": "force", "repeat": 1}, ENV, kw), law)
    mine = np.array([held.predict(o[None])[0][0] for o in obs])
    np.testing.assert_allclose(mine, law.predict(obs)[0], atol=1e-6)
    spec3 = ResidualSpec({"base": "skyhook-continuous", "space": "force", "repeat": 3}, ENV, kw)
    held3 = HeldLaw(spec3, law)
    for t, o in enumerate(obs[:30]):
        taken = held3.correction(obs[3 * (t // 3)][None])
        np.testing.assert_array_equal(held3.predict(o[None])[0], spec3.act(o[None], taken))
    with pytest.raises(ValueError, match="force"):
        HeldLaw(ResidualSpec({"base": "skyhook"}, ENV, KW), law)


def test_residual_env_with_repeat_equals_stepping_the_reference_by_hand():
    """k inner steps with the reference acting at each and the correction held; reward = mean."""
    k, n = 3, 4
    spec = ResidualSpec({"base": "skyhook", "authority": 2.0, "repeat": k}, ENV, KW)
    wrapped = ResidualVecEnv(make_sb3_vec_env(ENV, num_envs=n, seed=5, info_keys=(), **KW), spec)
    plain = make_sb3_vec_env(ENV, num_envs=n, seed=5, info_keys=(), **KW)
    sky = registry.make("skyhook", gym.make(ENV, preview_distance=5.0, preview_points=10).unwrapped)
    obs_w, obs_p = wrapped.reset(), plain.reset()
    rng = np.random.default_rng(0)
    for _ in range(5):
        r = rng.uniform(-1, 1, size=(n, 2)).astype(np.float32)
        obs_w, rew_w, _, _ = wrapped.step(r)
        total = np.zeros(n)
        for _ in range(k):
            obs_p, rew, _, _ = plain.step(np.clip(sky.predict(obs_p)[0] + 2.0 * r, -1, 1))
            total += rew
        np.testing.assert_array_equal(obs_w, obs_p)
        np.testing.assert_allclose(rew_w, total / k, rtol=1e-6)


def residual_config():
    cfg = load_config("sac-preview")
    cfg.update(n_envs=2, residual={"base": "skyhook", "authority": 2.0, "repeat": 2}, shaping="lq",
               hyperparams={"learning_starts": 100, "batch_size": 32, "buffer_size": 2000, "gamma": 0.98},
               policy_kwargs={"net_arch": [16, 16]}, checkpoint_every=0,
               env_kwargs={**KW, "control_period": 0.005},
               eval={"speeds": [10.0], "realizations": 2, "duration": 0.5, "transient": 0.1, "seed": 7,
                     "every": 0})
    return cfg


def test_untrained_residual_policy_is_its_reference_exactly(tmp_path):
    """The output layer starts at zero, so before learning the policy is skyhook bit for bit."""
    train(residual_config(), tmp_path, timesteps=50, progress=False)   # before learning_starts
    pol = load(str(tmp_path))
    env = gym.make_vec(ENV, num_envs=3, vectorization_mode="vector_entry_point", speed=12.0,
                       preview_distance=5.0, preview_points=10, control_period=0.005)
    sky = registry.make("skyhook", env)
    obs, _ = env.reset(seed=1)
    pol.reset()
    for _ in range(20):
        a, _ = pol.predict(obs)
        np.testing.assert_array_equal(a, sky.predict(obs)[0])
        obs, *_ = env.step(a)


@pytest.mark.parametrize("space", ["current", "force"])
def test_loaded_residual_policy_holds_its_correction_for_repeat_steps(tmp_path, space):
    cfg = residual_config()
    cfg["residual"].update(base="skyhook-continuous", space=space)
    train(cfg, tmp_path, timesteps=300, progress=False)
    pol = load(str(tmp_path))
    assert pol.residual.repeat == 2 and pol.residual.space == space
    obs = np.random.default_rng(0).normal(size=(4, pol.model.observation_space.shape[0])) * 0.1
    pol.reset()
    pol.predict(obs)
    held = pol._held.copy()
    pol.predict(obs + 0.05)                                  # second step: still the first correction
    np.testing.assert_array_equal(pol._held, held)
    pol.predict(obs + 0.1)                                   # third step: a new one
    assert not np.array_equal(pol._held, held)


def test_lq_value_matrix_is_symmetric_positive_semidefinite():
    S = lq_value_matrix(10.0)
    assert S.shape == (10, 10)
    np.testing.assert_allclose(S, S.T, rtol=1e-9, atol=1e-9 * np.abs(S).max())
    assert np.linalg.eigvalsh(0.5 * (S + S.T)).min() > -1e-9 * np.abs(S).max()


def test_shaping_adds_exactly_the_telescoping_potential_difference():
    """Within an episode the shaped minus plain rewards sum to gamma^T Phi_T - Phi_0 (discounted)."""
    gamma, dt, n = 0.97, 0.005, 3
    plain = make_sb3_vec_env(ENV, num_envs=n, seed=2, info_keys=(), **KW)
    shaped = LQPotentialShaping(make_sb3_vec_env(ENV, num_envs=n, seed=2, info_keys=(), **KW), gamma, dt)
    plain.reset()
    shaped.reset()
    phi0 = shaped.potential()
    diff, size = np.zeros(n), np.zeros(n)
    rng = np.random.default_rng(3)
    T = 40
    for t in range(T):
        a = rng.uniform(-1, 1, size=(n, 2)).astype(np.float32)
        _, r_p, d_p, _ = plain.step(a)
        _, r_s, d_s, _ = shaped.step(a)
        assert not d_p.any() and not d_s.any()
        diff += gamma**t * (r_s.astype(np.float64) - r_p)
        size += np.abs(r_s) + np.abs(r_p)
    expected = gamma**T * shaped.potential() - phi0
    # the rewards are float32: each carries a rounding error of at most 2^-24 of its size
    np.testing.assert_array_less(np.abs(diff - expected), 2.0**-23 * size + 1e-12)
    assert np.abs(expected).max() > 1e3 * 2.0**-23 * size.max()        # the check is not vacuous
