"""The common policy interface and the reading of the environments' observation layout.

A policy is built for one environment (single or vector).  It reads everything it needs from
the observation vector, finding columns by key in the environment's layout
(:class:`halfcar_gym.envs.observation.ObservationLayout`, re-exported here), and returns
actions in the environment's normalised action space [-1, 1].
"""

from __future__ import annotations

import numpy as np

from halfcar_gym import ACTIVE_ENV, MR_ENV
from halfcar_gym.envs.config import env_config
from halfcar_gym.envs.family import FamilyLayout, family_env_config
from halfcar_gym.envs.observation import ObservationLayout

__all__ = ["Policy", "ObservationLayout", "PerSpeedControllers", "env_config", "env_id"]


def env_id(env) -> str:
    """The registered id of the environment's family (from its model)."""
    return MR_ENV if env_config(env).model == "semi-active" else ACTIVE_ENV


class PerSpeedControllers:
    """Controllers designed for each observed speed, shared by the rows (cars) at that speed.

    ``build(speed, n)`` makes the controller of one speed [m/s] for n rows; it must have
    ``reset(mask)``.  A row whose speed changed since the last call is reset in its new
    controller, so its state never mixes two designs.
    """

    def __init__(self, build):
        self.build = build
        self.controllers: dict[float, object] = {}
        self._row_speed: np.ndarray | None = None

    def start(self, n: int) -> None:
        """Forget every controller (n rows from now on)."""
        self.controllers = {}
        self._row_speed = np.full(n, np.nan)

    def reset_rows(self, mask: np.ndarray) -> None:
        """Reset the rows in ``mask`` in every controller."""
        for c in self.controllers.values():
            c.reset(mask)

    def groups(self, speed: np.ndarray):
        """Yield ``(rows, controller)`` for each distinct speed in ``speed`` (N,) [m/s]."""
        n = speed.shape[0]
        for s in np.unique(speed):
            rows = np.flatnonzero(speed == s)
            key = float(s)
            if key not in self.controllers:
                self.controllers[key] = self.build(key, n)
            ctl = self.controllers[key]
            changed = rows[self._row_speed[rows] != s]
            if changed.size:
                mask = np.zeros(n, dtype=bool)
                mask[changed] = True
                ctl.reset(mask)
                self._row_speed[changed] = s
            yield rows, ctl


class Policy:
    """Base class: ``reset()``, ``act(obs) -> action`` and SB3-style ``predict``.

    Subclasses implement :meth:`_physical` (N observations -> (N, C) currents [A] or forces
    [N], one per corner) and may override :meth:`_reset_rows`.  Actions are mapped to the environment's
    normalised space ``a = (value - offset) / scale`` and clipped to [-1, 1].
    """

    #: env families the policy supports: "semi-active" and/or "active"
    models: tuple[str, ...] = ()
    #: observation kinds supported ("measured", "full")
    observations: tuple[str, ...] = ("measured", "full")
    #: needs road samples in the observation
    needs_preview: bool = False

    #: vehicles the policy drives: "half" (HalfCarMR-v0 / HalfCarActive-v0) and the family's
    #: "quarter" and "full" (QuarterCarMR-v0, FullCarMR-v0, :mod:`halfcar_gym.envs.family`)
    vehicles: tuple[str, ...] = ("half",)

    def __init__(self, env):
        fam = family_env_config(env)
        if fam is not None:
            self._init_family(env, fam)
            return
        cfg = env_config(env)
        if cfg.model not in self.models:
            raise ValueError(f"env: {type(self).__name__} runs on {self.models} models, "
                             f"not on the {cfg.model!r} one")
        if cfg.observation not in self.observations:
            raise ValueError(f"env: {type(self).__name__} needs observation in {self.observations}, "
                             f"got {cfg.observation!r}")
        if self.needs_preview and not cfg.preview:
            raise ValueError(f"env: {type(self).__name__} needs preview samples in the observation "
                             "(preview_distance > 0)")
        self.config = cfg
        self.layout = ObservationLayout(cfg)
        self.num_envs = int(getattr(env, "num_envs", 1))
        self._offset = np.asarray(cfg.action_offset, dtype=float)
        self._scale = np.asarray(cfg.action_scale, dtype=float)
        #: each corner's largest current [A] (front, rear)
        self.current_max = np.array([cfg.damper_front.current_max, cfg.damper_rear.current_max])
        self.vehicle = None
        self._n = None

    def _init_family(self, env, cfg) -> None:
        """The set-up on a quarter- or full-car environment (its layout, corners and action map)."""
        kind = "quarter" if cfg.vehicle.body_dofs == 1 else "full"
        if kind not in self.vehicles:
            raise ValueError(f"env: {type(self).__name__} drives the {', '.join(self.vehicles)} car, not the "
                             f"{kind} car")
        if cfg.model not in self.models:
            raise ValueError(f"env: {type(self).__name__} runs on {self.models} models, not on the {cfg.model!r} one")
        if self.needs_preview and not cfg.preview:
            raise ValueError(f"env: {type(self).__name__} needs preview samples in the observation "
                             "(preview_distance > 0)")
        self.config = cfg
        self.vehicle = cfg.vehicle
        self.layout = FamilyLayout(cfg)
        self.num_envs = int(getattr(env, "num_envs", 1))
        self.current_max = np.array([c.damper.current_max for c in cfg.vehicle.corners])
        if cfg.model == "semi-active":
            self._offset, self._scale = 0.5 * self.current_max, 0.5 * self.current_max
        else:
            self._offset = np.zeros(len(cfg.vehicle.corners))
            self._scale = np.full(len(cfg.vehicle.corners), cfg.force_max)
        self._n = None

    # -------------------------------------------------------------- interface
    def reset(self) -> None:
        """Forget all internal state (call at the start of every episode of a single env)."""
        self._n = None

    def act(self, observation) -> np.ndarray:
        """The normalised action (C,) float32 for one observation (one entry per corner)."""
        actions, _ = self.predict(np.asarray(observation)[None, :])
        return actions[0]

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """Actions (N, C) float32 for observations (N, d) (or (d,)), and the state (None).

        ``episode_start`` (N,) bool marks observations that begin a new episode.
        """
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        if single:
            obs = obs[None, :]
        if obs.ndim != 2 or obs.shape[1] != self.layout.size:
            raise ValueError(f"observation must have shape (N, {self.layout.size}), "
                             f"got {np.shape(observation)}")
        n = obs.shape[0]
        if self._n != n:
            self._n = n
            self._start(n)
        elif episode_start is not None:
            mask = np.asarray(episode_start, dtype=bool).reshape(n)
            if mask.any():
                self._reset_rows(mask)
        value = self._physical(obs)
        act = np.clip((value - self._offset) / self._scale, -1.0, 1.0).astype(np.float32)
        return (act[0] if single else act), state

    # -------------------------------------------------------------- to implement
    def _start(self, n: int) -> None:
        """Allocate the internal state of n environments."""

    def _reset_rows(self, mask: np.ndarray) -> None:
        """Reset the internal state of the rows in ``mask``."""

    def _physical(self, obs: np.ndarray) -> np.ndarray:
        raise NotImplementedError
