"""Speed-scheduled policies: one trained agent per speed band, chosen by the car's speed.

Gain scheduling by speed, as in vehicle control: an agent trained on a narrow band of speeds
meets fewer road spectra and suspension responses than one trained on 5-24 m/s, and a single
network learns the speed dependence of the best gains only partly.  A schedule is a
configuration with ``"algo": "schedule"`` and either

* ``"member"``: one training configuration, and ``"bands"``: its speed bands, each
  ``{"speed_range": [lo, hi], "eval_speeds": [...]}`` [m/s] (``"seeds"``: every band an average
  over them, :mod:`agents.averaged`), as ``agents/configs/sac-scheduled-average.json``; or
* ``"members"``: names (or paths) of training configurations whose ``env_kwargs`` differ only in
  ``speed_range``.

The ranges must tile the scheduled range without gaps or overlaps, e.g. 4-6.5, 6.5-16 and
16-24 m/s.  ``halfcar-gym train --config <schedule>`` trains each member into ``out/<member>/``
(skipping members whose policy is there, so members can also be trained in parallel with
``--out out/<member>``), then writes ``out/config.json`` (the members' environment over the union
of their ranges, which the benchmark evaluates on) and ``out/schedule.json``.
:func:`agents.load` returns a :class:`ScheduledPolicy`.
"""

from __future__ import annotations

import bisect
import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from halfcar_gym.baselines.base import ObservationLayout, env_config

import halfcar_gym  # noqa: F401  (registers the environments)
from halfcar_gym.support.files import write_atomic

from .common import TrainResult, is_policy
from .config import training_config
from .policy import EnvBound

__all__ = ["ScheduledPolicy", "SCHEDULE_FILE", "compose", "member_folder", "schedule_members", "speed_index",
           "train_schedule"]

SCHEDULE_FILE = "schedule.json"
_ONE_ROW = np.zeros(1, dtype=np.int64)


class ScheduledPolicy(EnvBound):
    """Acts with the member whose speed band holds each car's speed (the observation's ``speed``).

    Each member acts on the cars of its band only, keeping its held corrections per car
    (:meth:`agents.policy.NetworkPolicy.predict_rows`), so that a car's action is the one its
    member gives it alone.  Members that cannot act for a subset of cars (a residual on a
    reference policy with its own state, or any other policy) act on the whole batch at every
    step and each car takes its band's action.  A speed on a boundary belongs to the lower band.
    """

    def __init__(self, members: list, upper_speeds: list[float], speed_index: int,
                 name: str = "scheduled"):
        if len(members) != len(upper_speeds) or not members:
            raise ValueError("a schedule needs one upper speed per member and at least one member")
        self.members = list(members)
        self._bounds = np.asarray(upper_speeds[:-1], dtype=float)
        self._bound_list = [float(b) for b in self._bounds]
        self._speed = int(speed_index)
        self.name = name
        #: whether each member acts for its band's cars only (else every member on the whole batch)
        self.by_rows = all(getattr(m, "separable", False) for m in self.members)

    def member_index(self, speed: np.ndarray) -> np.ndarray:
        """(N,) index of the member for each speed [m/s]."""
        return np.searchsorted(self._bounds, np.asarray(speed, dtype=float), side="left")

    def reset(self) -> None:
        for m in self.members:
            m.reset()

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """Actions in [-1, 1] for a batch (or a single) observation; SB3's signature."""
        obs = np.asarray(observation)
        single = obs.ndim == 1
        flat = obs.reshape(-1, obs.shape[-1])
        if len(flat) == 1 and self.by_rows:          # one car: its band's member acts alone
            member = self.members[bisect.bisect_left(self._bound_list, float(flat[0, self._speed]))]
            start = None if episode_start is None else np.asarray(episode_start, dtype=bool).reshape(1)
            out = member.predict_rows(flat, _ONE_ROW, 1, start, deterministic)
            return (out[0] if single else out), state
        pick = self.member_index(flat[:, self._speed])
        if not self.by_rows:
            acts = [m.predict(obs, state=None, episode_start=episode_start, deterministic=deterministic)[0]
                    for m in self.members]
            if single:
                return acts[int(pick[0])], state
            return np.stack(acts)[pick, np.arange(len(flat))], state
        start = None if episode_start is None else np.asarray(episode_start, dtype=bool).reshape(len(flat))
        out = None
        for k in np.unique(pick):
            rows = np.flatnonzero(pick == k)
            act = self.members[k].predict_rows(flat[rows], rows, len(flat), None if start is None else start[rows],
                                               deterministic)
            if out is None:
                out = np.empty((len(flat), act.shape[-1]), dtype=act.dtype)
            out[rows] = act
        return (out[0] if single else out), state

    def act(self, observation) -> np.ndarray:
        """The deterministic action for one observation."""
        return self.predict(observation, deterministic=True)[0]


def speed_index(env_id: str, env_kwargs: dict[str, Any]) -> int:
    """The column of the car's speed [m/s] in the observation of ``env_id`` with ``env_kwargs``."""
    env = gym.make(env_id, **env_kwargs)
    try:
        return ObservationLayout(env_config(env)).index["speed"]
    finally:
        env.close()


def member_folder(member) -> str:
    """The sub-folder name of a member given by config name, JSON path or object: ``sac-band-5-6.5``."""
    if isinstance(member, dict):
        return str(member.get("name") or member.get("algo"))
    return Path(str(member)).name.removesuffix(".json")


def _bands(configs: list) -> list[tuple[float, float]]:
    """The members' speed bands [m/s], checked: one env id, env_kwargs that differ only in
    speed_range, and ranges that meet without gap or overlap."""
    env_ids = {c.env_id for c in configs}
    if len(env_ids) != 1:
        raise ValueError(f"schedule members must share one env_id, got {sorted(env_ids)}")
    rest = [{k: v for k, v in c.env_kwargs.items() if k != "speed_range"} for c in configs]
    if any(r != rest[0] for r in rest):
        raise ValueError("schedule members' env_kwargs may differ only in 'speed_range'")
    bands = []
    for c in configs:
        lo, hi = (float(v) for v in c.env_kwargs.get("speed_range", (None, None)))
        if not hi > lo:
            raise ValueError(f"member {c.name!r}: 'speed_range' must be an interval with low < high [m/s], "
                             f"got {[lo, hi]}")
        bands.append((lo, hi))
    ordered = sorted(bands)
    for (_, hi), (lo, _) in zip(ordered, ordered[1:]):
        if lo != hi:
            raise ValueError(f"schedule members' speed ranges must meet without gap or overlap; "
                             f"one ends at {hi} m/s and the next starts at {lo} m/s")
    return bands


def schedule_members(cfg) -> list[tuple[str, Any]]:
    """(folder name, :class:`agents.config.TrainingConfig`) of every member of the schedule
    ``cfg``, slowest band first, their bands checked."""
    if cfg.members is not None:
        members = [(member_folder(m), training_config(m)) for m in cfg.members]
    else:
        members = cfg.band_members()
    if any(c.algo == "schedule" for _, c in members):
        raise ValueError("schedule members must be training configurations or averages, not schedules")
    bands = _bands([c for _, c in members])
    return [m for _, m in sorted(zip(bands, members), key=lambda bm: bm[0])]


def compose(cfg, out: str | Path) -> Path:
    """Write ``config.json`` and ``schedule.json`` for the members trained in ``out/<name>/``."""
    out = Path(out)
    entries = []
    for name, member in schedule_members(cfg):
        if not is_policy(out / name):
            raise ValueError(f"schedule member {name!r} is not trained: no policy in {out / name}")
        entries.append({"folder": name, "speed_range": [float(v) for v in member.env_kwargs["speed_range"]]})
    write_atomic(out / "config.json", json.dumps(cfg.to_dict(), indent=2))
    write_atomic(out / SCHEDULE_FILE, json.dumps({"members": entries}, indent=2))
    return out


def train_schedule(cfg, out: str | Path, *, train_member, timesteps: int | None = None, resume: bool = False,
                   progress: bool = True, seed: int | None = None) -> TrainResult:
    """Train the members not yet trained in ``out/<member name>/`` with ``train_member`` (the
    dispatcher :func:`agents.trainers.run_trainer`: a member may be an average), then :func:`compose`."""
    members = schedule_members(cfg)            # the tiling is checked before hours of training
    out = Path(out)
    steps, wall, curve = 0, 0.0, []
    for name, member in members:
        sub = out / name
        if is_policy(sub):
            continue
        started = (sub / "checkpoints").exists() or (sub / "rounds").exists()     # SB3 / CMA-ES, imitation
        res = train_member(member, sub, timesteps=timesteps, resume=resume and started,
                          progress=progress, seed=None if member.algo == "average" else seed)
        steps, wall = steps + res.timesteps, wall + res.wall_time
        curve += [dict(c, member=name) for c in res.curve]
    compose(cfg, out)
    return TrainResult(out=out, timesteps=steps, wall_time=wall, curve=curve)
