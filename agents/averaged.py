"""Averaged agents: one configuration trained with several seeds, their actions averaged.

Seeds of one SAC configuration settle on different policies whose errors are partly
independent; the mean of their actions (for residual agents, the mean correction, held and
added to the reference once) has a lower J than either alone.  An average is a configuration
with ``"algo": "average"``, ``"member"``: the name (path, or object) of an ordinary training
configuration, and ``"seeds"``: the seeds to train it with, e.g.
``{"name": "sac-features-average", "algo": "average", "member": "sac-features-silu",
"seeds": [0, 1]}``; a speed schedule with ``"seeds"`` makes every band such an average
(:mod:`agents.scheduled`).

``halfcar-gym train --config <average>`` trains the member into ``out/seed-<s>/`` for every seed
(skipping seeds whose policy is there), then writes ``out/config.json`` (with the member's
environment, which the benchmark evaluates on) and ``out/average.json``.  :func:`agents.load`
returns an :class:`AveragedPolicy`.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from halfcar_gym.support.files import write_atomic

from .common import TrainResult, is_policy
from .policy import NetworkPolicy

__all__ = ["AveragedPolicy", "AVERAGE_FILE", "check_members", "train_average"]

AVERAGE_FILE = "average.json"
#: what the members of an average must share: the environment and how the correction is applied
SHARED_KEYS = ("env_id", "env_kwargs", "residual", "features")


class AveragedPolicy(NetworkPolicy):
    """The mean of the network actions of :class:`agents.LearnedPolicy` members that share their
    residual configuration; the mean correction is held and applied once."""

    def __init__(self, members: list, name: str = "averaged"):
        if not members:
            raise ValueError("an average needs at least one member")
        super().__init__(name, members[0].residual)
        self.members = list(members)

    def network_action(self, observation, deterministic: bool = True) -> np.ndarray:
        fmap = self.members[0].features          # shared by all members (check_members)
        seen = observation if fmap is None else fmap(observation)      # computed once for all
        acts = [m.action_of_seen(seen, deterministic=deterministic) for m in self.members]
        return np.mean(acts, axis=0, dtype=np.float64).astype(np.float32)


def check_members(configs: dict[str, dict[str, Any]]) -> None:
    """ValueError unless the members' configurations (folder name -> config.json) share
    :data:`SHARED_KEYS`."""
    names = list(configs)
    first = configs[names[0]]
    for n in names[1:]:
        differ = [k for k in SHARED_KEYS if configs[n].get(k) != first.get(k)]
        if differ:
            raise ValueError(f"average member {n!r} differs from {names[0]!r} in {differ}; "
                             f"members must share {list(SHARED_KEYS)}")


def train_average(cfg, out: str | Path, *, train_member, timesteps: int | None = None, resume: bool = False,
                  progress: bool = True, seed: int | None = None) -> TrainResult:
    """Train the member of ``cfg`` (a :class:`agents.config.TrainingConfig`) with every seed not yet
    trained in ``out/seed-<s>/`` by ``train_member`` (the dispatcher :func:`agents.trainers.run_trainer`),
    then write ``config.json`` and ``average.json``."""
    if seed is not None:
        raise ValueError("an average trains with the seeds of its config 'seeds'; do not pass a seed")
    out = Path(out)
    steps, wall, curve = 0, 0.0, []
    members = cfg.seed_members()
    for name, member in members:
        sub = out / name
        if is_policy(sub):
            continue
        res = train_member(member, sub, timesteps=timesteps, resume=resume and (sub / "checkpoints").exists(),
                          progress=progress)
        steps, wall = steps + res.timesteps, wall + res.wall_time
        curve += [dict(c, member=name) for c in res.curve]
    write_atomic(out / "config.json", json.dumps(cfg.to_dict(), indent=2))
    write_atomic(out / AVERAGE_FILE, json.dumps({"members": [n for n, _ in members]}, indent=2))
    return TrainResult(out=out, timesteps=steps, wall_time=wall, curve=curve)
