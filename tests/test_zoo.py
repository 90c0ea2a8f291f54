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
