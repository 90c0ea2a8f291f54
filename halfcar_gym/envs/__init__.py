"""Gymnasium environments of the half car (registered by :mod:`halfcar_gym`).

* ``halfcar_gym/HalfCarMR-v0``: :class:`.halfcar_mr.HalfCarMREnv`, vector
  :class:`.vector.HalfCarMRVectorEnv`;
* ``halfcar_gym/HalfCarActive-v0``: :class:`.halfcar_active.HalfCarActiveEnv`, vector
  :class:`.vector.HalfCarActiveVectorEnv`.

Modules, one per concept: :mod:`.config` (the arguments, validated into an ``EnvConfig``),
:mod:`.observation` (the keyed observation layout), :mod:`.core` (the compiled core shared by the
single and vector envs, and :func:`.core.core_of`), :mod:`.env` (the single ``gymnasium.Env`` and
the description of the two models), :mod:`.halfcar_mr`, :mod:`.halfcar_active`, :mod:`.vector`,
:mod:`.render`; :mod:`.sb3` presents a vector environment as a stable-baselines3 ``VecEnv``
(needs the ``[rl]`` extra).  Submodules are imported on first use, so importing this package
is cheap.
"""

from __future__ import annotations

import importlib

_LAZY = {
    "HalfCarMREnv": "halfcar_mr",
    "HalfCarActiveEnv": "halfcar_active",
    "HalfCarMRVectorEnv": "vector",
    "HalfCarActiveVectorEnv": "vector",
}

__all__ = list(_LAZY)


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
