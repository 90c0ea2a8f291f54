"""The shipped SB3 configurations as hyper-parameter files of the RL Baselines3 Zoo (``rl_zoo3``).

:func:`zoo_entry` turns a training configuration (``agents/configs/<name>.json``) into the
mapping the Zoo reads for one environment (its ``hyperparams/<algo>.yml`` format: ``n_envs``,
``n_timesteps``, ``policy``, ``normalize``, ``policy_kwargs`` and the algorithm's own
arguments); :func:`zoo_files` writes one file per algorithm of :data:`ZOO_CONFIGS` into
``agents/zoo/``, and :func:`zoo_command` gives the ``python -m rl_zoo3.train`` command line with
the configuration's environment options (the Zoo takes them as ``--env-kwargs``, not from the
file).  The Zoo builds its environments one car at a time (``make_vec_env``: a DummyVecEnv or
SubprocVecEnv of single envs), so it cannot use the native vector environment; the package's own
trainer (``halfcar-gym train --config NAME``) does (``benchmarks/bench_zoo.py`` times both).
Written without PyYAML: every value is a number, a bool or a string.

:func:`zoo_folder` lays a trained network policy out as a Zoo log folder
(``<folder>/<algo>/<env>_1/``: the model, and beside it ``config.yml``, ``args.yml`` and
``vecnormalize.pkl`` with the policy's observation statistics), so that ``rl_zoo3.enjoy`` and
stable-baselines3's ``VecNormalize.load`` take it as they take their own.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from .config import CONFIG_DIR, training_config

__all__ = ["ZOO_DIR", "ZOO_CONFIGS", "zoo_entry", "zoo_text", "zoo_files", "zoo_command", "zoo_folder"]

#: where the generated Zoo files are kept
ZOO_DIR = Path(__file__).resolve().parent / "zoo"
#: the shipped configuration written for each algorithm: plain SB3 agents on the observation
ZOO_CONFIGS = {"sac": "sac-preview", "td3": "td3-preview", "ppo": "ppo-preview"}


def zoo_entry(cfg) -> dict[str, Any]:
    """The Zoo's hyper-parameters of one configuration (a TrainingConfig or its dict); ValueError
    for options the Zoo has no counterpart for (residuals, features, shaping, ...)."""
    cfg = training_config(cfg)
    if cfg.algo not in ZOO_CONFIGS:
        raise ValueError(f"algo: the Zoo file covers sac, td3 and ppo, got {cfg.algo!r}")
    extra = {k: getattr(cfg, k) for k in ("residual", "features", "shaping", "reward_scale", "actor_phases")
             if getattr(cfg, k)}
    if extra or cfg.privileged_critic or cfg.actor_delay or cfg.lr_schedule != "constant":
        raise ValueError(f"{cfg.name}: options without a Zoo counterpart: {sorted(extra) or 'schedules, critics'}")
    entry: dict[str, Any] = {"n_envs": cfg.n_envs, "n_timesteps": cfg.timesteps, "policy": "MlpPolicy",
                             # the package's trainer: VecNormalize(norm_obs, norm_reward, clip_obs=10)
                             "normalize": f"dict(norm_obs=True, norm_reward={cfg.normalize_reward}, clip_obs=10.0)"}
    entry.update(cfg.hyperparams)
    if cfg.policy_kwargs:
        args = ", ".join(f"{k}={v!r}" for k, v in cfg.policy_kwargs.items())
        entry["policy_kwargs"] = f"dict({args})"
    return entry


def _scalar(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    return json.dumps(str(value))          # a quoted string is valid YAML


def zoo_text(name: str) -> str:
    """The Zoo file (YAML) of the shipped configuration ``name``."""
    cfg = training_config(json.loads((CONFIG_DIR / f"{name}.json").read_text()))
    lines = [f"# rl_zoo3 hyper-parameters of agents/configs/{name}.json, written by agents.zoo.zoo_files;",
             f"# train with: {' '.join(zoo_command(cfg))}", f"{cfg.env_id}:"]
    lines += [f"  {k}: {_scalar(v)}" for k, v in zoo_entry(cfg).items()]
    return "\n".join(lines) + "\n"


def zoo_files(folder: str | Path = ZOO_DIR) -> list[Path]:
    """Write ``<algo>.yml`` for every algorithm of :data:`ZOO_CONFIGS` into ``folder``."""
    from halfcar_gym.support.files import write_atomic

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for algo, name in ZOO_CONFIGS.items():
        out.append(folder / f"{algo}.yml")
        write_atomic(out[-1], zoo_text(name))
    return out


def zoo_command(cfg, timesteps: int | None = None) -> list[str]:
    """``python -m rl_zoo3.train`` for one configuration, its env options as ``--env-kwargs``."""
    cfg = training_config(cfg)
    kwargs = [f"{k}:{json.dumps(v, separators=(',', ':'))}" for k, v in cfg.env_kwargs.items()]
    cmd = ["python", "-m", "rl_zoo3.train", "--algo", cfg.algo, "--env", cfg.env_id, "--gym-packages",
           "halfcar_gym", "--conf-file", f"agents/zoo/{cfg.algo}.yml", "--seed", str(cfg.seed),
           "--env-kwargs", *kwargs]
    if timesteps is not None:
        cmd += ["-n", str(int(timesteps))]
    return cmd


def zoo_folder(name: str, folder: str | Path) -> Path:
    """Write policy ``name`` (a shipped name or training folder of a SAC, TD3 or PPO agent on the
    observation) as an rl_zoo3 log folder under ``folder``; returns the run folder.  ValueError for
    a policy the Zoo cannot run as it is (residuals, features, privileged critics, composed ones)."""
    import shutil

    import numpy as np

    from halfcar_gym.envs.sb3 import make_sb3_vec_env

    from . import load, policy_folder
    from .policy import LearnedPolicy

    src = policy_folder(name)
    if src is None:
        raise ValueError(f"policy: no trained policy {name!r}")
    policy = load(name)
    if not isinstance(policy, LearnedPolicy) or policy.residual is not None or policy.features is not None:
        what = "a residual or feature agent" if isinstance(policy, LearnedPolicy) else f"a {type(policy).__name__}"
        raise ValueError(f"policy {name!r}: the Zoo runs a network on the observation; this one is {what}")
    cfg = training_config(json.loads((src / "config.json").read_text()))
    env = policy.make_env()
    size = env.observation_space.shape[0]
    env.close()
    if len(policy._mean) != size:
        raise ValueError(f"policy {name!r}: its statistics cover privileged entries beyond the observation")
    from stable_baselines3.common.vec_env import VecNormalize

    env_name = cfg.env_id.replace("/", "-")          # huggingface_sb3.EnvironmentName
    run = Path(folder) / cfg.algo / f"{env_name}_1"
    stats = run / env_name
    stats.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src / "model.zip", run / f"{env_name}.zip")
    norm = json.loads((src / "normalization.json").read_text())      # the statistics the policy reads
    venv = VecNormalize(make_sb3_vec_env(cfg.env_id, num_envs=1, **cfg.env_kwargs), norm_obs=True,
                        norm_reward=False, clip_obs=float(norm["clip_obs"]), epsilon=float(norm["epsilon"]))
    venv.obs_rms.mean = np.asarray(norm["mean"], dtype=np.float64)
    venv.obs_rms.var = np.asarray(norm["var"], dtype=np.float64)
    venv.training = False
    venv.save(str(stats / "vecnormalize.pkl"))
    venv.close()
    entry = zoo_entry(cfg)
    (stats / "config.yml").write_text("".join(f"{k}: {_scalar(v)}\n" for k, v in entry.items()))
    kwargs = "".join(f"  {k}: {json.dumps(v)}\n" for k, v in cfg.env_kwargs.items())
    (stats / "args.yml").write_text(f"algo: {cfg.algo}\nenv: {cfg.env_id}\nenv_kwargs:\n{kwargs}")
    return run

