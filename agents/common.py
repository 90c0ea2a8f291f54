"""What the trainers and the loaders share: policy folders, training results, metadata.

A *policy folder* holds ``config.json`` and one of :data:`POLICY_MARKERS`; the shipped ones are
in ``agents/policies/<name>/``.  Which function trains which algorithm is :mod:`agents.trainers`.
Light: numpy and the standard library only (listing and describing policies needs no torch).
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from halfcar_gym.support.files import write_atomic

from .config import training_config

__all__ = ["POLICY_DIR", "POLICY_MARKERS", "POLICY_FILES", "METADATA_FILE", "TrainResult", "is_policy", "policy_folder",
           "available", "member_folders", "algo_class", "save_normalization", "read_curve", "held_out_of_curve",
           "held_out_J_of", "write_metadata", "write_atomic", "vec_env_core"]

POLICY_DIR = Path(__file__).resolve().parent / "policies"
#: a folder with config.json and one of these is a policy
POLICY_MARKERS = ("model.zip", "law.json", "student.npz", "schedule.json", "average.json")
#: the files of a policy folder that define its behaviour (hashed by :func:`agents.policy_digest`)
POLICY_FILES = ("config.json", "law.json", "student.npz", "model.zip", "normalization.json", "schedule.json",
                "average.json")
#: where a policy was trained and how well: env, config, seed, training time [s], held-out J
METADATA_FILE = "metadata.json"

@dataclass(frozen=True)
class TrainResult:
    """Where the policy was written, how long training took [s], and the held-out curve."""

    out: Path
    timesteps: int
    wall_time: float
    curve: list[dict[str, float]]


def is_policy(folder: Path) -> bool:
    """Whether ``folder`` holds a policy (``config.json`` and one of :data:`POLICY_MARKERS`)."""
    folder = Path(folder)
    return (folder / "config.json").exists() and any((folder / f).exists() for f in POLICY_MARKERS)


def member_folders(folder: Path) -> list[Path]:
    """The policy folders a composed policy (a speed schedule or an average) is made of, at
    every depth; empty for a single agent or law."""
    folder = Path(folder)
    if (folder / "schedule.json").exists():
        subs = [m["folder"] for m in json.loads((folder / "schedule.json").read_text())["members"]]
    elif (folder / "average.json").exists():
        subs = json.loads((folder / "average.json").read_text())["members"]
    else:
        return []
    return [f for sub in subs for f in (folder / sub, *member_folders(folder / sub))]


def policy_folder(name: str) -> Path | None:
    """The folder of a shipped policy name or a training output path, None if it is neither."""
    for folder in (POLICY_DIR / name, Path(name)):
        if is_policy(folder):
            return folder
    return None


def available() -> list[str]:
    """Names of the shipped policies."""
    return sorted(p.name for p in POLICY_DIR.iterdir() if is_policy(p)) if POLICY_DIR.exists() else []


def vec_env_core(venv):
    """The simulator core under a half-car SB3 VecEnv and any wrappers around it (for the full
    state and the episode speeds); :func:`halfcar_gym.envs.core.core_of`."""
    from halfcar_gym.envs.core import core_of

    return core_of(venv)


def algo_class(name: str):
    """The stable-baselines3 class of ``"sac"``, ``"td3"`` or ``"ppo"`` (needs the ``[rl]`` extra)."""
    try:
        from stable_baselines3 import PPO, SAC, TD3
    except ImportError as exc:          # pragma: no cover - depends on the installation
        from gymnasium.error import DependencyNotInstalled
        raise DependencyNotInstalled('learned agents need the [rl] extra: pip install "halfcar-gym[rl]"') from exc
    return {"sac": SAC, "td3": TD3, "ppo": PPO}[name]


def save_normalization(venv, path: Path) -> None:
    """Observation statistics of a VecNormalize as JSON (written atomically)."""
    rms = venv.obs_rms
    write_atomic(path, json.dumps({"mean": rms.mean.tolist(), "var": rms.var.tolist(),
                                   "count": float(rms.count), "clip_obs": float(venv.clip_obs),
                                   "epsilon": float(venv.epsilon)}))


def read_curve(path: Path) -> list[dict[str, float]]:
    """The rows of a ``learning_curve.csv`` as floats (empty if there is none)."""
    path = Path(path)
    if not path.exists():
        return []
    with path.open() as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


def held_out_of_curve(folder: Path) -> tuple[float | None, float | None]:
    """(training wall time [s], held-out J of the written policy) from a folder's learning curve:
    the lowest J for a ``"keep_best"`` run, the last one otherwise; None where there is no curve."""
    folder = Path(folder)
    curve = read_curve(folder / "learning_curve.csv")
    if not curve:
        return None, None
    cfg = json.loads((folder / "config.json").read_text())
    j = min(c["J"] for c in curve) if cfg.get("keep_best") else curve[-1]["J"]
    return curve[-1]["wall_time"], j


def held_out_J_of(policy, cfg) -> float:
    """Mean over the config's evaluation speeds of ``policy``'s J (Eq. 26) on its held-out roads
    (``cfg``: a :class:`agents.config.TrainingConfig` or its dict)."""
    from halfcar_gym import FAMILY_ENV_IDS
    from halfcar_gym.evaluation.evaluate import evaluate, evaluate_family

    cfg = training_config(cfg)
    ev = cfg.eval
    kw = dict(env_kwargs=cfg.env_kwargs, realizations=ev.realizations, duration=ev.duration, transient=ev.transient,
              seed=ev.seed)
    if cfg.env_id in FAMILY_ENV_IDS:         # the quarter and the full car
        js = [evaluate_family(policy, v, cfg.env_id, speed_index=i, **kw)["J"] for i, v in enumerate(ev.speeds)]
    else:
        js = [evaluate(policy, v, env_id=cfg.env_id, speed_index=i, **kw).J for i, v in enumerate(ev.speeds)]
    return float(np.mean(js))


def write_metadata(folder: Path, **extra: Any) -> dict[str, Any]:
    """Write ``folder``'s :data:`METADATA_FILE`: the env id and kwargs it acts on, the name of its
    configuration (the full configuration is ``config.json``), the seed, the training wall time [s]
    and the held-out J of its learning curve (:func:`held_out_of_curve`; None when unknown), and for
    a composed policy the same of every member; ``extra`` entries are added."""
    folder = Path(folder)
    cfg = json.loads((folder / "config.json").read_text())
    wall, j = held_out_of_curve(folder)
    subs = [m["folder"] for m in json.loads((folder / "schedule.json").read_text())["members"]] \
        if (folder / "schedule.json").exists() else \
        json.loads((folder / "average.json").read_text())["members"] if (folder / "average.json").exists() else []
    members = [json.loads((folder / s / METADATA_FILE).read_text()) if (folder / s / METADATA_FILE).exists()
               else write_metadata(folder / s) for s in subs]
    walls = [m["training_time_s"] for m in members]
    if members and None not in walls:
        wall = round(float(sum(walls)), 1)
    seed = cfg.get("seed", 0)
    if members:                           # the seeds of the agents it is made of
        seeds = [m["seed"] for m in members]
        seed = sorted({x for s in seeds for x in (s if isinstance(s, list) else [s])})
    meta = {"name": cfg.get("name", folder.name), "env_id": cfg["env_id"], "env_kwargs": cfg.get("env_kwargs", {}),
            "config": "config.json", "algo": cfg["algo"], "seed": seed, "training_time_s": wall, "held_out_J": j,
            "eval": cfg.get("eval", members[0].get("eval") if members and cfg["algo"] == "average" else None)}
    if members:
        meta["members"] = {s: m for s, m in zip(subs, members)}
    meta.update(extra)
    write_atomic(folder / METADATA_FILE, json.dumps(meta, indent=2) + "\n")
    return meta
