"""Asymmetric actor-critic: privileged observations against single environments, actor blindness."""

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import torch  # noqa: E402
from halfcar_gym.agents import load  # noqa: E402
from halfcar_gym.agents.privileged import N_PRIVILEGED, ObservationActorSACPolicy, PrivilegedObservation  # noqa: E402
from halfcar_gym.agents.train import load_config  # noqa: E402
from halfcar_gym.agents.trainers import train  # noqa: E402
from stable_baselines3 import SAC  # noqa: E402

from halfcar_gym.envs.sb3 import make_sb3_vec_env  # noqa: E402

pytestmark = pytest.mark.rl

ENV = "halfcar_gym/HalfCarMR-v0"
KW = {"speed_range": [5.0, 24.0], "preview_distance": 5.0, "preview_points": 10}


def test_privileged_entries_are_the_simulator_state_also_at_the_episode_end():
    """Against single environments seeded alike, stepped by hand: state + road at the wheels."""
    n, steps = 2, 7
    venv = PrivilegedObservation(make_sb3_vec_env(ENV, num_envs=n, seed=4, info_keys=(), terminal_state=True,
                                                  max_episode_steps=steps, **KW))
    singles = [gym.make(ENV, max_episode_steps=steps, **KW) for _ in range(n)]
    obs = venv.reset()
    ref = [e.reset(seed=4 + i)[0] for i, e in enumerate(singles)]
    a = np.array([[0.3, -0.6], [-1.0, 1.0]], dtype=np.float32)

    def expected(env, o):
        core = env.unwrapped._core
        b = core.batch
        return np.concatenate([o, b.state[0], b.wheel_road(0)]).astype(np.float32)

    for i, e in enumerate(singles):
        np.testing.assert_array_equal(obs[i], expected(e, ref[i]))
    assert obs.shape[1] == singles[0].observation_space.shape[0] + N_PRIVILEGED
    for t in range(steps):
        venv.step_async(a)
        obs, _, dones, infos = venv.step_wait()
        for i, e in enumerate(singles):
            o, *_ = e.step(a[i])
            if t < steps - 1:
                np.testing.assert_array_equal(obs[i], expected(e, o))
            else:
                assert dones[i]
                np.testing.assert_array_equal(infos[i]["terminal_observation"], expected(e, o))
    with pytest.raises(ValueError, match="terminal_state"):
        PrivilegedObservation(make_sb3_vec_env(ENV, num_envs=1, seed=0, **KW))


def test_actor_reads_only_the_observation_critic_reads_everything():
    venv = PrivilegedObservation(make_sb3_vec_env(ENV, num_envs=2, seed=0, info_keys=(), terminal_state=True, **KW))
    d = venv.actor_obs_dim
    model = SAC(ObservationActorSACPolicy, venv, policy_kwargs={"actor_obs_dim": d, "net_arch": [16, 16]},
                learning_starts=10, seed=0, device="cpu")
    rng = np.random.default_rng(1)
    x = rng.normal(size=(5, d + N_PRIVILEGED)).astype(np.float32)
    y = x.copy()
    y[:, d:] = rng.normal(size=(5, N_PRIVILEGED))
    np.testing.assert_array_equal(model.predict(x, deterministic=True)[0], model.predict(y, deterministic=True)[0])
    with torch.no_grad():
        act = torch.zeros(5, 2)
        qx = model.critic(torch.as_tensor(x), act)[0]
        qy = model.critic(torch.as_tensor(y), act)[0]
    assert not torch.allclose(qx, qy)


def small_config():
    cfg = load_config("sac-preview")
    cfg.update(n_envs=2, residual={"base": "skyhook-continuous", "authority": 2.0, "repeat": 2},
               privileged_critic=True,
               hyperparams={"learning_starts": 100, "batch_size": 32, "buffer_size": 2000, "gamma": 0.98},
               policy_kwargs={"net_arch": [16, 16]}, checkpoint_every=0, env_kwargs=KW,
               eval={"speeds": [10.0], "realizations": 2, "duration": 0.5, "transient": 0.1, "seed": 7,
                     "every": 0})
    return cfg


def test_privileged_training_loads_and_acts_on_plain_observations(tmp_path):
    """The shipped form needs only the env's observation; actions are deterministic."""
    train(small_config(), tmp_path, timesteps=400, progress=False)
    pol = load(str(tmp_path))
    assert pol.model.observation_space.shape[0] == pol._mean.size
    env = gym.make_vec(ENV, num_envs=3, vectorization_mode="vector_entry_point", speed=12.0,
                       preview_distance=5.0, preview_points=10)
    runs = []
    for _ in range(2):
        obs, _ = env.reset(seed=3)
        pol.reset()
        acts = []
        for _ in range(10):
            a, _ = pol.predict(obs)
            acts.append(a)
            obs, *_ = env.step(a)
        runs.append(np.array(acts))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert np.all(np.abs(runs[0]) <= 1)


def test_privileged_critic_config_is_checked(tmp_path):
    cfg = load_config("ppo-preview")
    cfg["privileged_critic"] = True
    with pytest.raises(ValueError, match="privileged_critic"):
        train(cfg, tmp_path, timesteps=1, progress=False)
    cfg = small_config()
    cfg["privileged_critic"] = "yes"
    with pytest.raises(ValueError, match="privileged_critic"):
        train(cfg, tmp_path, timesteps=1, progress=False)


def test_actor_delay_keeps_the_actor_fixed_while_the_critic_learns(tmp_path):
    """With the delay beyond the budget the actor equals the untrained one (no update before
    learning_starts), the critic does not; without the delay both move."""
    def weights(folder, part):
        return {k: v.clone() for k, v in load(str(folder)).model.policy.state_dict().items() if k.startswith(part)}

    cfg = small_config()
    train(cfg, tmp_path / "untrained", timesteps=50, progress=False)
    train({**cfg, "actor_delay": 10_000}, tmp_path / "delayed", timesteps=400, progress=False)
    train(cfg, tmp_path / "free", timesteps=400, progress=False)
    for part, same in (("actor.", True), ("critic.", False)):
        a, b, c = (weights(tmp_path / f, part) for f in ("untrained", "delayed", "free"))
        assert all(torch.equal(a[k], b[k]) for k in a) is same
        assert not all(torch.equal(a[k], c[k]) for k in a)
    with pytest.raises(ValueError, match="actor_delay"):
        train({**load_config("ppo-preview"), "actor_delay": 10}, tmp_path / "ppo", timesteps=1, progress=False)


def test_speed_scaled_reward_divides_by_the_soft_J_of_the_episode_speed():
    """Against the unscaled rewards of an identical env, also on steps that end an episode
    (the next episode's speed is already drawn then); J_soft from the linearization directly."""
    from halfcar_gym.agents.speed_scale import SpeedScaledReward

    from halfcar_gym.analysis.linearization import equivalent_linearization

    kw = dict(num_envs=3, seed=8, info_keys=(), max_episode_steps=5, **KW)
    plain = make_sb3_vec_env(ENV, **kw)
    scaled = SpeedScaledReward(make_sb3_vec_env(ENV, **kw))
    plain.reset()
    scaled.reset()
    speeds = plain.venv._core.speeds.copy()
    a = np.zeros((3, 2), dtype=np.float32)
    ends = 0
    for _ in range(12):
        plain.step_async(a)
        scaled.step_async(a)
        r0, d0 = plain.step_wait()[1:3]
        r1 = scaled.step_wait()[1]
        j = np.array([equivalent_linearization(round(v * 4) / 4, 0.0, 0.0).J for v in speeds])
        np.testing.assert_allclose(r1, r0 / j, rtol=1e-6)
        ends += int(d0.sum())
        speeds = plain.venv._core.speeds.copy()
    assert ends == 6 and len(np.unique(speeds)) == 3


def test_initial_log_std_sets_the_exploration_of_every_state(tmp_path):
    cfg = {**small_config(), "initial_log_std": -2.5}
    train(cfg, tmp_path, timesteps=50, progress=False)            # before learning_starts
    model = load(str(tmp_path)).model
    obs = torch.as_tensor(np.random.default_rng(0).normal(size=(6, model.observation_space.shape[0])),
                          dtype=torch.float32)
    with torch.no_grad():
        _, log_std, _ = model.actor.get_action_dist_params(obs)
    np.testing.assert_array_equal(log_std.numpy(), np.full((6, 2), -2.5, dtype=np.float32))
    with pytest.raises(ValueError, match="initial_log_std"):
        train({**cfg, "initial_log_std": 5.0}, tmp_path / "bad", timesteps=1, progress=False)
