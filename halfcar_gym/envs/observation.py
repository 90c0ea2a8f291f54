"""The observation vector of the half-car environments, entry by entry, with a key per entry.

:func:`observation_entries` is the single source of the layout (keys, display labels, bounds,
units) that the environments' docstring tables show and the policies read.  Every entry has a
``key`` (``stroke_front``, ``heave_rate``, ``applied_front``, ``speed``, ``preview``, ...) that
code looks columns up by, and a ``name``, the human-readable label of the docs table; the road
samples share the keys ``preview`` and ``memory``.  :class:`ObservationLayout` turns the entries
into column indices and slices.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from halfcar_gym.physics import kernels
from halfcar_gym.physics.params import SPEED_LIMITS

from .config import EnvConfig

__all__ = ["ObsEntry", "ObservationLayout", "observation_entries", "observation_bounds", "ELEVATION_BOUND",
           "ALIASES", "STATE_KEYS"]

#: Bound of the observed positions and road elevations on roads up to class D [m].
ELEVATION_BOUND = 1.0


@dataclass(frozen=True)
class ObsEntry:
    """One entry of the observation vector: its key, display label, bounds (before the roughness
    scaling) and unit."""

    key: str
    name: str
    low: float
    high: float
    unit: str
    scaled: bool = True     # bounds scale with the road roughness


_MEASURED = (
    ObsEntry("stroke_front", "front suspension stroke y_c + a theta - y_f", -1.0, 1.0, "m"),
    ObsEntry("stroke_rear", "rear suspension stroke y_c - b theta - y_r", -1.0, 1.0, "m"),
    ObsEntry("stroke_rate_front", "front stroke rate", -50.0, 50.0, "m/s"),
    ObsEntry("stroke_rate_rear", "rear stroke rate", -50.0, 50.0, "m/s"),
    ObsEntry("heave_rate", "body heave rate dy_c", -10.0, 10.0, "m/s"),
    ObsEntry("pitch_rate", "body pitch rate dtheta", -10.0, 10.0, "rad/s"),
    ObsEntry("heave_acc", "body heave acceleration", -200.0, 200.0, "m/s^2"),
    ObsEntry("pitch_acc", "body pitch acceleration", -200.0, 200.0, "rad/s^2"),
    ObsEntry("wheel_acc_front", "front wheel acceleration", -5000.0, 5000.0, "m/s^2"),
    ObsEntry("wheel_acc_rear", "rear wheel acceleration", -5000.0, 5000.0, "m/s^2"),
)
#: the eight mechanical states, in the order of the simulator's state vector
_FULL = (
    ObsEntry("y_c", "body heave y_c", -1.0, 1.0, "m"),
    ObsEntry("heave_rate", "body heave rate dy_c", -10.0, 10.0, "m/s"),
    ObsEntry("theta", "body pitch theta", -1.0, 1.0, "rad"),
    ObsEntry("pitch_rate", "body pitch rate dtheta", -10.0, 10.0, "rad/s"),
    ObsEntry("y_f", "front wheel position y_f", -1.0, 1.0, "m"),
    ObsEntry("dy_f", "front wheel velocity dy_f", -50.0, 50.0, "m/s"),
    ObsEntry("y_r", "rear wheel position y_r", -1.0, 1.0, "m"),
    ObsEntry("dy_r", "rear wheel velocity dy_r", -50.0, 50.0, "m/s"),
)
#: keys of the eight mechanical states of the full observation, in state-vector order
STATE_KEYS = tuple(e.key for e in _FULL)
#: other keys of the same entries (the state names of the full observation)
ALIASES = {"dy_c": "heave_rate", "dtheta": "pitch_rate"}


def observation_entries(config: EnvConfig) -> list[ObsEntry]:
    """The observation vector of ``config``, entry by entry, with unscaled bounds."""
    rows = list(_MEASURED if config.observation == "measured" else _FULL)
    if config.model == "semi-active":
        rows += [ObsEntry("applied_front", "front damper current (applied)", 0.0, config.damper_front.current_max,
                          "A", scaled=False),
                 ObsEntry("applied_rear", "rear damper current (applied)", 0.0, config.damper_rear.current_max,
                          "A", scaled=False)]
    else:
        f = config.force_max
        rows += [ObsEntry("applied_front", "front actuator force (applied)", -f, f, "N", scaled=False),
                 ObsEntry("applied_rear", "rear actuator force (applied)", -f, f, "N", scaled=False)]
    rows.append(ObsEntry("speed", "speed V", SPEED_LIMITS[0], SPEED_LIMITS[1], "m/s", scaled=False))
    rows += [ObsEntry("preview", f"road elevation {d:g} m ahead of the front wheel", -ELEVATION_BOUND,
                      ELEVATION_BOUND, "m") for d in config.preview]
    rows += [ObsEntry("memory", f"stored road elevation {-d:g} m behind the front wheel" if d else
                      "stored road elevation under the front wheel", -ELEVATION_BOUND, ELEVATION_BOUND, "m")
             for d in config.memory]
    return rows


def observation_bounds(config: EnvConfig) -> tuple[np.ndarray, np.ndarray]:
    """float32 (low, high) of the observation space (scaled by the road roughness)."""
    r = config.roughness
    rows = observation_entries(config)
    low = np.array([e.low * r if e.scaled else e.low for e in rows], dtype=np.float32)
    high = np.array([e.high * r if e.scaled else e.high for e in rows], dtype=np.float32)
    return low, high


def observation_table(config: EnvConfig, *, elide_road_after: int | None = None) -> str:
    """The Markdown table (Num, Observation, Min, Max, Unit) of the layout, unscaled bounds.

    ``elide_road_after``: show that many preview rows and the last one, an ellipsis between.
    """
    entries = observation_entries(config)
    lines = ["| Num | Observation                                   | Min   | Max  | Unit    |",
             "|-----|-----------------------------------------------|-------|------|---------|"]
    first_road = next((i for i, e in enumerate(entries) if e.key == "preview"), len(entries))
    for i, e in enumerate(entries):
        if elide_road_after is not None and first_road + elide_road_after <= i < len(entries) - 1:
            if i == first_road + elide_road_after:
                lines.append(f"| {'...':<3} | {'(as the rows of the measured layout above)':<45} |       |      |"
                             "         |")
            continue
        lines.append(f"| {i:<3} | {e.name:<45} | {e.low:<5g} | {e.high:<4g} | {e.unit:<7} |")
    return "\n".join(lines)


class ObservationLayout:
    """Indices of the keyed entries of an observation vector (:func:`observation_entries`).

    ``index[key]`` is the column of ``stroke_front``, ``stroke_rate_front``, ``heave_rate``,
    ``heave_acc``, ..., ``y_c``, ``theta`` (full observations; ``dy_c`` and ``dtheta`` are
    aliases of ``heave_rate`` and ``pitch_rate``), ``applied_front`` / ``applied_rear``, ``speed``;
    ``preview`` is the slice of the road samples at :attr:`preview_points` [m] ahead of the
    front wheel, ``memory`` that of the stored road at :attr:`memory_points` [m] (<= 0, behind).
    """

    def __init__(self, config: EnvConfig):
        self.config = config
        self.entries = observation_entries(config)
        self.index: dict[str, int] = {e.key: i for i, e in enumerate(self.entries)
                                      if e.key not in ("preview", "memory")}
        self.index.update({alias: self.index[key] for alias, key in ALIASES.items() if key in self.index
                           and config.observation == "full"})
        n_mem = len(config.memory)
        n_road = len(config.preview) + n_mem
        self.size = len(self.entries)
        self.preview = slice(self.size - n_road, self.size - n_mem)
        self.preview_points = np.asarray(config.preview, dtype=float)
        self.memory = slice(self.size - n_mem, self.size)
        self.memory_points = np.asarray(config.memory, dtype=float)

    def __contains__(self, key: str) -> bool:
        return key in self.index

    def column(self, key: str) -> int:
        """The column of ``key``; KeyError naming the keys of this layout otherwise."""
        try:
            return self.index[key]
        except KeyError:
            raise KeyError(f"{key!r} is not in this observation; its keys are {sorted(self.index)}") from None

    def get(self, obs: np.ndarray, key: str) -> np.ndarray:
        """Column ``key`` of a batch of observations (N, size) as float64."""
        return obs[:, self.column(key)].astype(np.float64)

    def columns(self, obs: np.ndarray, *keys: str) -> np.ndarray:
        """Columns ``keys`` of a batch of observations, (N, len(keys)) float64."""
        return obs[:, [self.column(k) for k in keys]].astype(np.float64)

    def states(self, obs: np.ndarray) -> np.ndarray:
        """(N, 8) the mechanical states y_c, dy_c, theta, dtheta, y_f, dy_f, y_r, dy_r [SI] of a full
        observation (KeyError for a measured one)."""
        return self.columns(obs, *STATE_KEYS)

    def strokes(self, obs: np.ndarray) -> np.ndarray:
        """(N, 4) strokes [m] and stroke rates [m/s], front then rear, from either layout."""
        if self.config.observation == "full":
            v = self.config.vehicle
            x = self.states(obs).T       # state-vector order, as the kernels index it
            return np.column_stack(kernels.strokes(x, v.a, v.b) + kernels.stroke_rates(x, v.a, v.b))
        return self.columns(obs, "stroke_front", "stroke_rear", "stroke_rate_front", "stroke_rate_rear")

    def corner_rates(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 2) the body's absolute vertical velocity above the front and rear corners and (N, 2)
        the stroke rates [m/s]: what the semi-active laws read, as for every vehicle
        (:class:`halfcar_gym.envs.family.FamilyLayout`)."""
        return self.body_rates(obs), self.strokes(obs)[:, 2:]

    def body_rates(self, obs: np.ndarray) -> np.ndarray:
        """(N, 2) absolute vertical velocities of the body at the front and rear corners [m/s]."""
        a, b = self.config.vehicle.a, self.config.vehicle.b
        vc, om = self.get(obs, "heave_rate"), self.get(obs, "pitch_rate")
        return np.column_stack([vc + a * om, vc - b * om])
