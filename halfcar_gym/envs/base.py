"""Deprecated: the names of this module moved to modules named for their concept.

* :mod:`halfcar_gym.envs.config`: :class:`EnvArgumentError`, :class:`EnvConfig`,
  :func:`build_config`, :func:`env_config`, :func:`at_fixed_speed`, :data:`SPEED_DRAW_KEYS`,
  :func:`passive_mean_squares`;
* :mod:`halfcar_gym.envs.observation`: :class:`ObsEntry` (now with a ``key``),
  :func:`observation_entries`, :func:`observation_bounds`, :class:`ObservationLayout`;
* :mod:`halfcar_gym.envs.core`: :class:`HalfCarCore`, :func:`core_of`;
* :mod:`halfcar_gym.envs.env`: :class:`HalfCarEnv`.

This module re-exports them for one release and warns (``DeprecationWarning``) on import.
"""

from __future__ import annotations

import warnings

from halfcar_gym.physics.params import SPEED_LIMITS

from .config import (
    MAX_ROAD_VARIANCE,
    MAX_STORED_POINTS,
    MAX_WHEELBASE,
    MIN_SUB_STEP,
    SIGMA_CLASS_D,
    SPEED_DRAW_KEYS,
    EnvArgumentError,
    EnvConfig,
    at_fixed_speed,
    build_config,
    env_config,
    passive_mean_squares,
)
from .core import HalfCarCore, core_of
from .env import HalfCarEnv
from .observation import ELEVATION_BOUND, ObsEntry, ObservationLayout, observation_bounds, observation_entries

warnings.warn("halfcar_gym.envs.base is deprecated: import from halfcar_gym.envs.config, .observation, .core "
              "or .env (see the module docstring)", DeprecationWarning, stacklevel=2)

__all__ = [
    "EnvArgumentError", "EnvConfig", "ObsEntry", "ObservationLayout", "HalfCarCore", "HalfCarEnv",
    "build_config", "env_config", "at_fixed_speed", "SPEED_DRAW_KEYS", "observation_entries",
    "observation_bounds", "passive_mean_squares", "core_of", "SPEED_LIMITS", "SIGMA_CLASS_D",
    "ELEVATION_BOUND", "MAX_ROAD_VARIANCE", "MAX_WHEELBASE", "MAX_STORED_POINTS", "MIN_SUB_STEP",
]
