"""The RL Zoo's hyper-parameter files are the shipped configurations (agents.zoo)."""

import inspect

import pytest
from halfcar_gym.agents import zoo

yaml = pytest.importorskip("yaml")

ZOO_KEYS = {"n_envs", "n_timesteps", "policy", "normalize", "policy_kwargs"}


@pytest.mark.parametrize("algo, name", sorted(zoo.ZOO_CONFIGS.items()))
def test_the_stored_zoo_file_is_the_configuration(algo, name):
    stored = (zoo.ZOO_DIR / f"{algo}.yml").read_text()
    assert stored == zoo.zoo_text(name), "agents/zoo is stale: run agents.zoo.zoo_files()"
    from halfcar_gym.agents.config import CONFIG_DIR, training_config

    cfg = training_config(str(CONFIG_DIR / f"{name}.json"))
    (env_id, entry), = yaml.safe_load(stored).items()
    assert env_id == cfg.env_id and entry["n_envs"] == cfg.n_envs and entry["n_timesteps"] == cfg.timesteps
    for key, value in cfg.hyperparams.items():
        assert entry[key] == value
    assert f"norm_reward={cfg.normalize_reward}" in entry["normalize"]


@pytest.mark.rl
@pytest.mark.parametrize("algo", sorted(zoo.ZOO_CONFIGS))
def test_every_hyper_parameter_is_an_argument_of_the_algorithm(algo):
    pytest.importorskip("stable_baselines3")
    from halfcar_gym.agents.common import algo_class

    entry = yaml.safe_load((zoo.ZOO_DIR / f"{algo}.yml").read_text())
    (params,) = entry.values()
    accepted = set(inspect.signature(algo_class(algo)).parameters)
    assert set(params) - ZOO_KEYS <= accepted, sorted(set(params) - ZOO_KEYS - accepted)


def test_options_without_a_zoo_counterpart_are_refused():
    from halfcar_gym.agents.config import CONFIG_DIR, training_config

    cfg = training_config(str(CONFIG_DIR / "sac-force-nopreview.json"))
    with pytest.raises(ValueError, match="Zoo counterpart"):
        zoo.zoo_entry(cfg)


@pytest.mark.rl
def test_a_zoo_folder_acts_as_the_policy_under_sb3s_own_loaders(tmp_path):
    """The folder's model.zip and vecnormalize.pkl, read by stable-baselines3 (as rl_zoo3.enjoy
    reads them), give the package's actions on a real episode."""
    pytest.importorskip("stable_baselines3")
    import numpy as np
    from halfcar_gym.agents import load
    from stable_baselines3 import SAC
    from stable_baselines3.common.vec_env import VecNormalize

    from halfcar_gym.envs.sb3 import make_sb3_vec_env

    run = zoo.zoo_folder("sac-preview", tmp_path)
    env_name = run.name.removesuffix("_1")
    policy = load("sac-preview")
    model = SAC.load(run / f"{env_name}.zip", device="cpu")
    venv = VecNormalize.load(str(run / env_name / "vecnormalize.pkl"),
                             make_sb3_vec_env(policy.env_id, num_envs=1, **policy.env_kwargs))
    args = yaml.safe_load((run / env_name / "args.yml").read_text())
    assert args["env"] == policy.env_id and args["env_kwargs"] == policy.env_kwargs
    env = policy.make_env()
    obs, _ = env.reset(seed=4)
    for _ in range(200):
        act = policy.act(obs)
        theirs, _ = model.predict(venv.normalize_obs(obs[None]), deterministic=True)
        np.testing.assert_allclose(theirs[0], act, atol=1e-6, rtol=0)
        obs, *_ = env.step(act)
    env.close()


@pytest.mark.rl
def test_rl_zoo3_enjoy_runs_the_folder(tmp_path):
    pytest.importorskip("rl_zoo3")
    import subprocess
    import sys

    run = zoo.zoo_folder("sac-preview", tmp_path)
    cmd = [sys.executable, "-m", "rl_zoo3.enjoy", "--algo", "sac", "--env", "halfcar_gym/HalfCarMR-v0",
           "--gym-packages", "halfcar_gym", "-f", str(tmp_path), "--exp-id", "1", "-n", "50", "--no-render",
           "--deterministic"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "Loading running average" in out.stdout and run.is_dir()


def test_a_policy_the_zoo_cannot_run_is_refused_before_anything_is_written(tmp_path):
    pytest.importorskip("stable_baselines3")
    with pytest.raises(ValueError, match="residual"):
        zoo.zoo_folder("sac-force-nopreview", tmp_path / "z")
    assert not (tmp_path / "z").exists()
