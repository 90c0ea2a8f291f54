"""Speed-scheduled policies: one trained agent per speed band, chosen by the car's speed.

Gain scheduling by speed, as in vehicle control: an agent trained on a narrow band of speeds
meets fewer road spectra and suspension responses than one trained on 5-24 m/s, and a single
network learns the speed dependence of the best gains only partly.  A schedule is a
configuration with ``"algo": "schedule"`` and ``"members"``: names (or paths) of ordinary
training configurations whose ``env_kwargs`` differ only in ``speed_range``, and whose ranges
tile the scheduled range without gaps or overlaps, e.g. 5-8, 8-16 and 16-24 m/s.

``halfcar-gym train --config sac-scheduled`` trains each member into ``out/<member name>/``
(skipping members whose policy is there, so members can also be trained in parallel with
``--out out/<member name>``), then writes ``out/config.json`` (the members' environment over
the union of their ranges, which the benchmark evaluates on) and ``out/schedule.json``.
:func:`agents.load` returns a :class:`ScheduledPolicy`.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["ScheduledPolicy", "SCHEDULE_FILE", "compose", "load_schedule", "member_folder", "train_schedule"]

SCHEDULE_FILE = "schedule.json"


class ScheduledPolicy:
    """Acts with the member whose speed band holds each car's speed (the observation's ``speed``).

    Every member acts on the whole batch at every step, so that each keeps its own held
    corrections consistent (:class:`agents.LearnedPolicy`); each car takes the action of its
    band.  A speed on a boundary belongs to the lower band.
    """

    def __init__(self, members: list, upper_speeds: list[float], speed_index: int,
                 name: str = "scheduled"):
        if len(members) != len(upper_speeds) or not members:
            raise ValueError("a schedule needs one upper speed per member and at least one member")
        self.members = list(members)
        self._bounds = np.asarray(upper_speeds[:-1], dtype=float)
        self._speed = int(speed_index)
        self.name = name

    def member_index(self, speed: np.ndarray) -> np.ndarray:
        """(N,) index of the member for each speed [m/s]."""
        return np.searchsorted(self._bounds, np.asarray(speed, dtype=float), side="left")

    def reset(self) -> None:
        for m in self.members:
            m.reset()

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """Actions in [-1, 1] for a batch (or a single) observation; SB3's signature."""
        obs = np.asarray(observation)
        acts = [m.predict(obs, state=None, episode_start=episode_start, deterministic=deterministic)[0]
                for m in self.members]
        if obs.ndim == 1:
            return acts[int(self.member_index(obs[self._speed]))], state
        pick = self.member_index(obs[:, self._speed])
        return np.stack(acts)[pick, np.arange(len(obs))], state

    def act(self, observation) -> np.ndarray:
        """The deterministic action for one observation."""
        return self.predict(observation, deterministic=True)[0]


def _bands(configs: list[dict[str, Any]]):
    """The members' common env id, their options without speed_range, their bands [m/s] sorted
    by speed, and the members' order in that sorting."""
    env_ids = {c["env_id"] for c in configs}
    if len(env_ids) != 1:
        raise ValueError(f"schedule members must share one env_id, got {sorted(env_ids)}")
    rest = [{k: v for k, v in c.get("env_kwargs", {}).items() if k != "speed_range"} for c in configs]
    if any(r != rest[0] for r in rest):
        raise ValueError("schedule members' env_kwargs may differ only in 'speed_range'")
    bands = []
    for c in configs:
        lo, hi = (float(v) for v in c.get("env_kwargs", {}).get("speed_range", (None, None)))
        if not hi > lo:
            raise ValueError(f"member {c.get('name')!r}: 'speed_range' must be an interval with "
                             f"low < high [m/s], got {[lo, hi]}")
        bands.append((lo, hi))
    order = sorted(range(len(bands)), key=lambda i: bands[i][0])
    bands = [bands[i] for i in order]
    for (_, hi), (lo, _) in zip(bands, bands[1:]):
        if lo != hi:
            raise ValueError(f"schedule members' speed ranges must meet without gap or overlap; "
                             f"one ends at {hi} m/s and the next starts at {lo} m/s")
    return env_ids.pop(), rest[0], bands, order


def member_folder(member: str) -> str:
    """The sub-folder name of a member given by config name or JSON path: ``sac-band-5-6.5``."""
    return Path(str(member)).name.removesuffix(".json")


def compose(cfg: dict[str, Any], out: str | Path) -> Path:
    """Write ``config.json`` and ``schedule.json`` for the members trained in ``out/<name>/``."""
    from . import _is_policy
    from .train import _write_atomic

    out = Path(out)
    names = [member_folder(m) for m in cfg["members"]]
    configs = []
    for name in names:
        path = out / name / "config.json"
        if not _is_policy(out / name):
            raise ValueError(f"schedule member {name!r} is not trained: no policy in {out / name}")
        configs.append(json.loads(path.read_text()))
    env_id, kwargs, bands, order = _bands(configs)
    kwargs = dict(kwargs, speed_range=[bands[0][0], bands[-1][1]])
    _write_atomic(out / "config.json", json.dumps(dict(cfg, env_id=env_id, env_kwargs=kwargs), indent=2))
    _write_atomic(out / SCHEDULE_FILE, json.dumps(
        {"members": [{"folder": names[i], "speed_range": list(b)} for i, b in zip(order, bands)]}, indent=2))
    return out


def train_schedule(cfg: dict[str, Any], out: str | Path, *, timesteps: int | None = None,
                   resume: bool = False, progress: bool = True, seed: int | None = None):
    """Train the members not yet trained in ``out/<member name>/``, then :func:`compose`."""
    from . import _is_policy
    from .train import TrainResult, load_config, train

    members = cfg.get("members")
    if not isinstance(members, list) or not members:
        raise ValueError(f"config 'members' must be a non-empty list of configuration names, got {members!r}")
    member_cfgs = [load_config(m) for m in members]
    if any(c["algo"] == "schedule" for c in member_cfgs):
        raise ValueError("schedule members must be training configurations or averages, not schedules")
    _bands(member_cfgs)                  # check the tiling before hours of training
    out = Path(out)
    steps, wall, curve = 0, 0.0, []
    for name, mcfg in zip(members, member_cfgs):
        sub = out / member_folder(name)
        if _is_policy(sub):
            continue
        res = train(mcfg, sub, timesteps=timesteps, resume=resume and (sub / "checkpoints").exists(),
                    progress=progress, seed=seed)
        steps, wall = steps + res.timesteps, wall + res.wall_time
        curve += [dict(c, member=sub.name) for c in res.curve]
    compose(cfg, out)
    return TrainResult(out=out, timesteps=steps, wall_time=wall, curve=curve)


def load_schedule(folder: str | Path) -> ScheduledPolicy:
    """The :class:`ScheduledPolicy` of a composed folder (``schedule.json`` and member folders)."""
    import gymnasium as gym
    from halfcar_gym.baselines.base import ObservationLayout, env_config

    import halfcar_gym  # noqa: F401  (registers the environments)

    from . import load

    folder = Path(folder)
    spec = json.loads((folder / SCHEDULE_FILE).read_text())
    cfg = json.loads((folder / "config.json").read_text())
    env = gym.make(cfg["env_id"], **cfg.get("env_kwargs", {}))
    try:
        speed_index = ObservationLayout(env_config(env)).index["speed"]
    finally:
        env.close()
    members = [load(str(folder / m["folder"])) for m in spec["members"]]
    return ScheduledPolicy(members, [m["speed_range"][1] for m in spec["members"]], speed_index,
                           name=folder.name)
