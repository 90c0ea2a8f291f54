"""The native vector environments as a stable-baselines3 ``VecEnv`` (needs the ``[rl]`` extra): the
half car's and the family's (QuarterCarMR-v0, FullCarMR-v0, ...).

stable-baselines3 resets a finished sub-environment within the same step and returns its
final observation in ``info["terminal_observation"]``, with ``info["TimeLimit.truncated"]``;
:class:`HalfCarSB3VecEnv` does that with a partial reset of the native vector env, so that it
behaves step for step like ``DummyVecEnv([lambda: gym.make(env_id)] * N)`` seeded alike, while
all N cars are advanced by one kernel call.

>>> from halfcar_gym.envs.sb3 import make_sb3_vec_env
>>> venv = make_sb3_vec_env("halfcar_gym/HalfCarMR-v0", num_envs=8, seed=0)
>>> obs = venv.reset()
>>> obs.shape
(8, 23)
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

try:
    from stable_baselines3.common.vec_env import VecEnv
except ImportError as exc:   # pragma: no cover - depends on the installation
    from gymnasium.error import DependencyNotInstalled
    raise DependencyNotInstalled(
        'stable-baselines3 is not installed, run `pip install "halfcar-gym[rl]"`') from exc

from halfcar_gym import MR_ENV
from halfcar_gym.physics.metrics import COMFORT_METRIC_NAMES, METRIC_NAMES

from .family import VehicleVectorEnv
from .vector import HalfCarVectorEnv

__all__ = ["HalfCarSB3VecEnv", "make_sb3_vec_env"]


class HalfCarSB3VecEnv(VecEnv):
    """A :class:`halfcar_gym.envs.vector.HalfCarVectorEnv` (or a family vehicle's
    :class:`halfcar_gym.envs.family.VehicleVectorEnv`) behind stable-baselines3's VecEnv API.

    :param venv: the native vector environment (e.g. from ``gymnasium.make_vec(...,
        vectorization_mode="vector_entry_point")``).
    :param info_keys: the keys of the single environment's step info to copy into each car's
        info dict (default: all of them, as ``DummyVecEnv`` would).  Building N dicts per step
        costs about 1 us per car and key set; ``info_keys=()`` keeps only
        ``"TimeLimit.truncated"`` and ``"terminal_observation"``, which stable-baselines3 uses.
    :param terminal_state: also put the car's :meth:`~halfcar_gym.envs.core.HalfCarCore.full_state`
        at the end of an episode into ``info["terminal_state"]`` (before the car is reset).
    """

    def __init__(self, venv: HalfCarVectorEnv, info_keys: Sequence[str] | None = None,
                 terminal_state: bool = False):
        base = getattr(venv, "unwrapped", venv)
        if not isinstance(base, HalfCarVectorEnv | VehicleVectorEnv):
            raise TypeError(f"venv must be a HalfCarVectorEnv or VehicleVectorEnv (from gymnasium.make_vec(..., "
                            f"vectorization_mode='vector_entry_point')), got {type(venv).__name__}")
        if terminal_state and not isinstance(base, HalfCarVectorEnv):
            raise ValueError("terminal_state needs a half-car environment (its full_state)")
        self.venv = base
        self._actions: np.ndarray | None = None
        super().__init__(base.num_envs, base.single_observation_space, base.single_action_space)
        self._key = base.config.applied_key
        metrics = (*METRIC_NAMES, *COMFORT_METRIC_NAMES) if isinstance(base, HalfCarVectorEnv) else \
            (*base.metric_names, *base.comfort_names)
        all_keys = (self._key, "action_clipped", "diverged", *metrics)
        keys = all_keys if info_keys is None else tuple(info_keys)
        unknown = set(keys) - set(all_keys)
        if unknown:
            raise ValueError(f"info_keys must be among {all_keys}, got unknown {sorted(unknown)}")
        self._info_keys = keys
        self._terminal_state = bool(terminal_state)
        self._keys_out = (*keys, "TimeLimit.truncated")

    # -------------------------------------------------------------- VecEnv API
    def reset(self) -> np.ndarray:
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        options = [o for o in self._options if o]
        if options:
            raise ValueError(f"HalfCar environments take no reset options, got {options}")
        obs, info = self.venv.reset(seed=seeds)
        applied = info[self._key]
        self.reset_infos = [{self._key: applied[i]} for i in range(self.num_envs)]
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("call step_async(actions) before step_wait()")
        obs, reward, terminated, truncated, info = self.venv.step(self._actions)
        self._actions = None
        done = terminated | truncated
        cols = [list(info[k]) if k == self._key else info[k].tolist() for k in self._info_keys]
        cols.append((truncated & ~terminated).tolist())
        infos: list[dict[str, Any]] = [dict(zip(self._keys_out, vals)) for vals in zip(*cols)]
        if done.any():
            full = self.venv.core.full_state() if self._terminal_state else None
            for i in np.flatnonzero(done):
                infos[i]["terminal_observation"] = obs[i].copy()
                if full is not None:
                    infos[i]["terminal_state"] = full[i]
            new_obs, reset_info = self.venv.reset(options={"reset_mask": done})
            obs[done] = new_obs[done]
            for i in np.flatnonzero(done):
                self.reset_infos[i] = {self._key: reset_info[self._key][i]}
        return obs, reward.astype(np.float32), done, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        value = getattr(self.venv, attr_name)
        return [value for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        if len(self._indices(indices)) != self.num_envs:
            raise ValueError("the cars share one configuration: set attributes on all of them")
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            return [None for _ in range(self.num_envs)]
        return list(self.venv.render())

    def _indices(self, indices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, (int, np.integer)):
            return [int(indices)]
        return list(indices)


def make_sb3_vec_env(env_id: str = MR_ENV, num_envs: int = 8,
                     seed: int | None = None, info_keys: Sequence[str] | None = None,
                     terminal_state: bool = False, **kwargs) -> HalfCarSB3VecEnv:
    """A stable-baselines3 VecEnv of ``num_envs`` cars of ``env_id`` (keyword arguments as for
    ``gymnasium.make``, plus ``max_episode_steps``); ``seed`` seeds car i with seed + i;
    ``info_keys`` and ``terminal_state`` as in :class:`HalfCarSB3VecEnv`."""
    import gymnasium as gym

    import halfcar_gym  # noqa: F401  (registers the ids)

    venv = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs)
    env = HalfCarSB3VecEnv(venv, info_keys=info_keys, terminal_state=terminal_state)
    if seed is not None:
        env.seed(seed)
    return env
