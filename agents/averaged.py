"""Averaged agents: one configuration trained with several seeds, their actions averaged.

Seeds of one SAC configuration settle on different policies whose errors are partly
independent; the mean of their actions (for residual agents, the mean correction, held and
added to the reference once) has a lower J than either alone.  An average is a configuration
with ``"algo": "average"``, ``"member"``: the name (or path) of an ordinary training
configuration, and ``"seeds"``: the seeds to train it with, e.g.
``{"name": "sac-band-4-6.5-average", "algo": "average", "member": "sac-band-4-6.5",
"seeds": [0, 1]}``.

``halfcar-gym train --config <average>`` trains the member into ``out/seed-<s>/`` for every seed
(skipping seeds whose policy is there), then writes ``out/config.json`` (the member's
environment, which the benchmark evaluates on) and ``out/average.json``.  An average can be a
member of a speed schedule (:mod:`agents.scheduled`).  :func:`agents.load` returns an
:class:`AveragedPolicy`.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from . import NetworkPolicy

__all__ = ["AveragedPolicy", "AVERAGE_FILE", "average_config", "load_average", "train_average"]

AVERAGE_FILE = "average.json"


class AveragedPolicy(NetworkPolicy):
    """The mean of the network actions of :class:`agents.LearnedPolicy` members that share their
    residual configuration; the mean correction is held and applied once."""

    def __init__(self, members: list, name: str = "averaged"):
        if not members:
            raise ValueError("an average needs at least one member")
        super().__init__(name, members[0].residual)
        self.members = list(members)

    def network_action(self, observation, deterministic: bool = True) -> np.ndarray:
        acts = [m.network_action(observation, deterministic=deterministic) for m in self.members]
        return np.mean(acts, axis=0, dtype=np.float64).astype(np.float32)


def _seeds(cfg: dict[str, Any]) -> list[int]:
    seeds = cfg.get("seeds")
    if (not isinstance(seeds, list) or not seeds or len(set(seeds)) != len(seeds)
            or not all(isinstance(s, int) and s >= 0 for s in seeds)):
        raise ValueError(f"config 'seeds' must be a non-empty list of distinct integers >= 0, got {seeds!r}")
    return seeds


def average_config(cfg: dict[str, Any]) -> dict[str, Any]:
    """``cfg`` with its member's ``env_id`` and ``env_kwargs`` (what a schedule checks)."""
    from .train import load_config

    member = load_config(cfg.get("member", ""))
    if member["algo"] in ("average", "schedule", "cma-es"):
        raise ValueError(f"an average's 'member' must be a stable-baselines3 training configuration, "
                         f"got algo {member['algo']!r}")
    _seeds(cfg)
    return dict(cfg, env_id=member["env_id"], env_kwargs=member.get("env_kwargs", {}))


def train_average(cfg: dict[str, Any], out: str | Path, *, timesteps: int | None = None,
                  resume: bool = False, progress: bool = True, seed: int | None = None):
    """Train the member with every seed not yet trained in ``out/seed-<s>/``, then compose."""
    from . import _is_policy
    from .train import TrainResult, _write_atomic, load_config, train

    if seed is not None:
        raise ValueError("an average trains with the seeds of its config 'seeds'; do not pass a seed")
    cfg = average_config(cfg)
    member = load_config(cfg["member"])
    out = Path(out)
    steps, wall, curve = 0, 0.0, []
    folders = [f"seed-{s}" for s in cfg["seeds"]]
    for s, name in zip(cfg["seeds"], folders):
        sub = out / name
        if _is_policy(sub):
            continue
        res = train(member, sub, timesteps=timesteps, resume=resume and (sub / "checkpoints").exists(),
                    progress=progress, seed=s)
        steps, wall = steps + res.timesteps, wall + res.wall_time
        curve += [dict(c, member=name) for c in res.curve]
    _write_atomic(out / "config.json", json.dumps(cfg, indent=2))
    _write_atomic(out / AVERAGE_FILE, json.dumps({"members": folders}, indent=2))
    return TrainResult(out=out, timesteps=steps, wall_time=wall, curve=curve)


def load_average(folder: str | Path) -> AveragedPolicy:
    """The :class:`AveragedPolicy` of a composed folder (``average.json`` and seed folders)."""
    from . import load

    folder = Path(folder)
    names = json.loads((folder / AVERAGE_FILE).read_text())["members"]
    configs = [json.loads((folder / n / "config.json").read_text()) for n in names]
    shared = ("env_id", "env_kwargs", "residual", "features")
    for n, c in zip(names[1:], configs[1:]):
        differ = [k for k in shared if c.get(k) != configs[0].get(k)]
        if differ:
            raise ValueError(f"average member {n!r} differs from {names[0]!r} in {differ}; "
                             f"members must share {list(shared)}")
    return AveragedPolicy([load(str(folder / n)) for n in names], name=folder.name)
