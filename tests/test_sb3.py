"""stable-baselines3: its env checker, and the VecEnv adapter against SB3's DummyVecEnv."""

import warnings

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
from stable_baselines3.common.env_checker import check_env  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor, VecNormalize  # noqa: E402

import halfcar_gym  # noqa: E402
from halfcar_gym.envs.sb3 import HalfCarSB3VecEnv, make_sb3_vec_env  # noqa: E402

pytestmark = pytest.mark.rl

MR = "halfcar_gym/HalfCarMR-v0"
VARIANTS = ({}, {"observation": "full", "speed_range": (5.0, 20.0), "preview_distance": 0.0})


@pytest.mark.parametrize("env_id", halfcar_gym.HALF_CAR_ENV_IDS)
@pytest.mark.parametrize("kwargs", VARIANTS, ids=["default", "full-range-nopreview"])
def test_sb3_check_env_without_warnings(env_id, kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make(env_id, **kwargs), warn=True)


@pytest.mark.parametrize("env_id", halfcar_gym.HALF_CAR_ENV_IDS)
def test_adapter_equals_dummy_vec_env(env_id):
    """Step for step, bitwise, across episode ends (terminal_observation, TimeLimit.truncated)."""
    n = 4
    kw = {"max_episode_steps": 30, "speed_range": (5.0, 20.0), "stroke_limit": 0.012, "road_class": "E"}
    ours = make_sb3_vec_env(env_id, n, seed=5, **kw)
    ref = DummyVecEnv([lambda: gym.make(env_id, **kw) for _ in range(n)])
    ref.seed(5)
    np.testing.assert_array_equal(ours.reset(), ref.reset())
    for a, b in zip(ours.reset_infos, ref.reset_infos):
        assert a.keys() == b.keys()
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(100):
        act = rng.uniform(-1.2, 1.2, size=(n, 2)).astype(np.float32)
        o1, r1, d1, i1 = ours.step(act)
        o2, r2, d2, i2 = ref.step(act)
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2)
        assert r1.dtype == r2.dtype
        np.testing.assert_array_equal(d1, d2)
        for a, b in zip(i1, i2):
            assert a.keys() == b.keys()
            for k in a:
                np.testing.assert_array_equal(a[k], b[k], err_msg=k)
        ends += int(d1.sum())
    assert ends > n


@pytest.mark.parametrize("env_id", halfcar_gym.FAMILY_ENV_IDS)
def test_adapter_equals_dummy_vec_env_on_the_family(env_id):
    """The quarter and the full car through the adapter: step for step, bitwise, across episode ends."""
    n = 3
    kw = {"max_episode_steps": 30, "speed_range": (5.0, 20.0)}
    ours = make_sb3_vec_env(env_id, n, seed=5, **kw)
    ref = DummyVecEnv([lambda: gym.make(env_id, **kw) for _ in range(n)])
    ref.seed(5)
    np.testing.assert_array_equal(ours.reset(), ref.reset())
    rng = np.random.default_rng(0)
    for _ in range(70):
        act = rng.uniform(-1.2, 1.2, size=(n,) + ours.action_space.shape).astype(np.float32)
        o1, r1, d1, i1 = ours.step(act)
        o2, r2, d2, i2 = ref.step(act)
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(d1, d2)
        for a, b in zip(i1, i2):
            assert a.keys() == b.keys()
            for k in a:
                np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_module_example():
    import doctest

    import halfcar_gym.envs.sb3 as mod
    assert doctest.testmod(mod).failed == 0


def test_adapter_info_keys():
    venv = make_sb3_vec_env(MR, 3, seed=0, info_keys=("diverged",), max_episode_steps=2)
    venv.reset()
    _, _, done, infos = venv.step(np.zeros((3, 2), dtype=np.float32))
    assert [set(i) for i in infos] == [{"diverged", "TimeLimit.truncated"}] * 3
    _, _, done, infos = venv.step(np.zeros((3, 2), dtype=np.float32))
    assert done.all() and all(i["TimeLimit.truncated"] and "terminal_observation" in i for i in infos)
    with pytest.raises(ValueError, match="info_keys"):
        make_sb3_vec_env(MR, 2, info_keys=("speed",))


def test_adapter_rejects_other_vector_envs():
    with pytest.raises(TypeError, match="HalfCarVectorEnv or VehicleVectorEnv"):
        HalfCarSB3VecEnv(gym.make_vec(MR, num_envs=2, vectorization_mode="sync"))


def test_ppo_learns_a_few_steps_on_the_adapter():
    from stable_baselines3 import PPO
    from stable_baselines3.common.evaluation import evaluate_policy

    venv = VecNormalize(VecMonitor(make_sb3_vec_env(MR, 4, seed=0, max_episode_steps=50)))
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=256)
    mean, std = evaluate_policy(model, venv, n_eval_episodes=4)
    assert np.isfinite(mean) and mean < 0
    venv.close()


def test_sb3_trains_on_the_full_car_through_the_adapter():
    """stable-baselines3's own SAC on FullCarMR-v0's native vector env (a few updates)."""
    from stable_baselines3 import SAC

    venv = make_sb3_vec_env(halfcar_gym.FULL_MR_ENV, 4, seed=0, max_episode_steps=50)
    model = SAC("MlpPolicy", venv, learning_starts=50, batch_size=32, train_freq=1, gradient_steps=1, seed=0,
                policy_kwargs={"net_arch": [16, 16]})
    model.learn(total_timesteps=300)
    act, _ = model.predict(venv.reset(), deterministic=True)
    assert act.shape == (4, 4) and np.all(np.abs(act) <= 1.0)
