"""The common policy interface and the reading of the environments' observation layout.

A policy is built for one environment (single or vector).  It reads everything it needs from
the observation vector, whose layout it takes from the environment's configuration
(:func:`halfcar_gym.envs.base.observation_entries`), and returns actions in the environment's
normalised action space [-1, 1].
"""

from __future__ import annotations

import numpy as np

from halfcar_gym.envs.base import EnvConfig, env_config, observation_entries

__all__ = ["Policy", "ObservationLayout", "env_config", "env_id"]

_KEYS = {
    "front suspension stroke": "stroke_front",
    "rear suspension stroke": "stroke_rear",
    "front stroke rate": "stroke_rate_front",
    "rear stroke rate": "stroke_rate_rear",
    "body heave rate": "heave_rate",
    "body pitch rate": "pitch_rate",
    "body heave acceleration": "heave_acc",
    "body pitch acceleration": "pitch_acc",
    "front wheel acceleration": "wheel_acc_front",
    "rear wheel acceleration": "wheel_acc_rear",
    "body heave y_c": "y_c",
    "body pitch theta": "theta",
    "front wheel position": "y_f",
    "front wheel velocity": "dy_f",
    "rear wheel position": "y_r",
    "rear wheel velocity": "dy_r",
    "front damper current": "applied_front",
    "rear damper current": "applied_rear",
    "front actuator force": "applied_front",
    "rear actuator force": "applied_rear",
    "speed V": "speed",
}


def env_id(env) -> str:
    """The registered id of the environment's family (from its model)."""
    if env_config(env).model == "semi-active":
        return "halfcar_gym/HalfCarMR-v0"
    return "halfcar_gym/HalfCarActive-v0"


class ObservationLayout:
    """Indices of the named entries of an observation vector.

    Names: ``stroke_front``, ``stroke_rate_front``, ``heave_rate``, ``heave_acc``, ...,
    ``y_c``, ``dy_c`` (full observations), ``applied_front`` / ``applied_rear``, ``speed``;
    ``preview`` is the slice of the road samples at :attr:`preview_points` [m] ahead of the
    front wheel, ``memory`` that of the stored road at :attr:`memory_points` [m] (<= 0, behind).
    """

    def __init__(self, config: EnvConfig):
        self.config = config
        self.index: dict[str, int] = {}
        entries = observation_entries(config)
        n_prev, n_mem = len(config.preview), len(config.memory)
        n_road = n_prev + n_mem
        for i, e in enumerate(entries[: len(entries) - n_road]):
            for prefix, key in _KEYS.items():
                if e.name.startswith(prefix) and key not in self.index:
                    self.index[key] = i
                    break
        if config.observation == "full":
            self.index["dy_c"] = 1
            self.index["dtheta"] = 3
        self.preview = slice(len(entries) - n_road, len(entries) - n_mem)
        self.preview_points = np.asarray(config.preview, dtype=float)
        self.memory = slice(len(entries) - n_mem, len(entries))
        self.memory_points = np.asarray(config.memory, dtype=float)
        self.size = len(entries)

    def __contains__(self, name: str) -> bool:
        return name in self.index

    def get(self, obs: np.ndarray, name: str) -> np.ndarray:
        """Column ``name`` of a batch of observations (N, size) as float64."""
        return obs[:, self.index[name]].astype(np.float64)

    def strokes(self, obs: np.ndarray) -> np.ndarray:
        """(N, 4) strokes [m] and stroke rates [m/s], front then rear, from either layout."""
        a, b = self.config.vehicle.a, self.config.vehicle.b
        if self.config.observation == "full":
            x = obs[:, :8].astype(np.float64)
            return np.column_stack([x[:, 0] + a * x[:, 2] - x[:, 4], x[:, 0] - b * x[:, 2] - x[:, 6],
                                    x[:, 1] + a * x[:, 3] - x[:, 5], x[:, 1] - b * x[:, 3] - x[:, 7]])
        return obs[:, [self.index[k] for k in ("stroke_front", "stroke_rear", "stroke_rate_front",
                                                 "stroke_rate_rear")]].astype(np.float64)

    def body_rates(self, obs: np.ndarray) -> np.ndarray:
        """(N, 2) absolute vertical velocities of the body at the front and rear corners [m/s]."""
        a, b = self.config.vehicle.a, self.config.vehicle.b
        if self.config.observation == "full":
            vc, om = obs[:, 1].astype(np.float64), obs[:, 3].astype(np.float64)
        else:
            vc, om = self.get(obs, "heave_rate"), self.get(obs, "pitch_rate")
        return np.column_stack([vc + a * om, vc - b * om])


class Policy:
    """Base class: ``reset()``, ``act(obs) -> action`` and SB3-style ``predict``.

    Subclasses implement :meth:`_physical` (N observations -> (N, 2) currents [A] or forces
    [N]) and may override :meth:`_reset_rows`.  Actions are mapped to the environment's
    normalised space ``a = (value - offset) / scale`` and clipped to [-1, 1].
    """

    #: env families the policy supports: "semi-active" and/or "active"
    models: tuple[str, ...] = ()
    #: observation kinds supported ("measured", "full")
    observations: tuple[str, ...] = ("measured", "full")
    #: needs road samples in the observation
    needs_preview: bool = False

    def __init__(self, env):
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
        self._n = None

    # -------------------------------------------------------------- interface
    def reset(self) -> None:
        """Forget all internal state (call at the start of every episode of a single env)."""
        self._n = None

    def act(self, observation) -> np.ndarray:
        """The normalised action (2,) float32 for one observation."""
        actions, _ = self.predict(np.asarray(observation)[None, :])
        return actions[0]

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """Actions (N, 2) float32 for observations (N, d) (or (d,)), and the state (None).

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
