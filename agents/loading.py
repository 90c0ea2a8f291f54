"""Load a policy folder: a stable-baselines3 model, a searched law, a speed schedule or an average.

Composed folders (``schedule.json``, ``average.json``) are loaded member by member here, so that
:mod:`agents.scheduled` and :mod:`agents.averaged` need not load policies themselves.  Every
policy returned knows the environment of its ``config.json`` (:class:`agents.policy.EnvBound`).
"""

from __future__ import annotations

import json
from pathlib import Path

from .common import algo_class, available, policy_folder
from .config import TrainingConfig
from .policy import LearnedPolicy

__all__ = ["load", "load_folder"]


def load(name: str):
    """A shipped policy by name (see :func:`agents.available`), or a training output folder."""
    folder = policy_folder(name)
    if folder is None:
        raise ValueError(f"no trained policy {name!r}; shipped: {available()}")
    return load_folder(folder)


def load_folder(folder: Path):
    """The policy in ``folder``, bound to the environment of its ``config.json``."""
    folder = Path(folder)
    cfg = json.loads((folder / "config.json").read_text())
    if (folder / "schedule.json").exists():
        policy = _load_schedule(folder, cfg)
    elif (folder / "average.json").exists():
        policy = _load_average(folder)
    elif (folder / "law.json").exists():
        from .structured import load_law
        policy = load_law(folder)
    else:
        policy = _load_network(folder, TrainingConfig.from_dict(cfg, str(folder)))
    return policy.bind_env(cfg["env_id"], cfg.get("env_kwargs", {}))


def _load_network(folder: Path, cfg: TrainingConfig) -> LearnedPolicy:
    from .features import feature_map
    from .residual import residual_spec

    norm = json.loads((folder / "normalization.json").read_text())
    model = algo_class(cfg.algo).load(folder / "model.zip", device="cpu")
    return LearnedPolicy(model, norm["mean"], norm["var"], norm["clip_obs"], norm["epsilon"],
                         name=folder.name, residual=residual_spec(cfg), features=feature_map(cfg))


def _load_average(folder: Path):
    from .averaged import AVERAGE_FILE, AveragedPolicy, check_members

    names = json.loads((folder / AVERAGE_FILE).read_text())["members"]
    check_members({n: json.loads((folder / n / "config.json").read_text()) for n in names})
    return AveragedPolicy([load_folder(folder / n) for n in names], name=folder.name)


def _load_schedule(folder: Path, cfg: dict):
    from .scheduled import SCHEDULE_FILE, ScheduledPolicy, speed_index

    spec = json.loads((folder / SCHEDULE_FILE).read_text())
    members = [load_folder(folder / m["folder"]) for m in spec["members"]]
    return ScheduledPolicy(members, [m["speed_range"][1] for m in spec["members"]],
                           speed_index(cfg["env_id"], cfg.get("env_kwargs", {})), name=folder.name)
