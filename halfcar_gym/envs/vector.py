"""Native vector environments: N half cars advanced by one call of the batch kernel per step.

``gymnasium.make_vec("halfcar_gym/HalfCarMR-v0", num_envs=N, vectorization_mode="vector_entry_point")``
builds :class:`HalfCarMRVectorEnv` (and likewise for ``HalfCarActive-v0``).  Sub-environment
``i`` behaves exactly as a single environment reset with the same seed: the observation,
reward, termination and info code is the single environment's (:class:`.core.HalfCarCore`),
each car draws from its own generator, and ``reset(seed=s)`` seeds car ``i`` with ``s + i`` as
``gymnasium.vector.SyncVectorEnv`` does.  Autoreset follows Gymnasium's default
``AutoresetMode.NEXT_STEP``: the step after a car's episode ended resets that car (its action
is ignored) and returns its first observation with reward 0, ``terminated = truncated = False``.
The other modes of ``SyncVectorEnv`` are offered too (``autoreset_mode``, see
:class:`HalfCarVectorEnv`).  Gymnasium hands a vector entry point the keyword arguments of
``make_vec`` only (it refuses ``vector_kwargs`` in this mode), so the mode is one of them:
``gymnasium.make_vec(env_id, num_envs=N, vectorization_mode="vector_entry_point",
autoreset_mode="SameStep")``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import error, logger, spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from halfcar_gym import MAX_EPISODE_STEPS
from halfcar_gym.physics.metrics import COMFORT_METRIC_NAMES, METRIC_NAMES

from .config import EnvArgumentError, EnvConfig, build_config
from .core import HalfCarCore

__all__ = ["HalfCarVectorEnv", "HalfCarMRVectorEnv", "HalfCarActiveVectorEnv"]


class HalfCarVectorEnv(VectorEnv):
    """N cars of one configuration (see :class:`HalfCarMRVectorEnv`).

    Unlike the single environment, which refuses to step a terminated episode, the vector
    environment resets a car whose episode ended (terminated, or truncated after
    ``max_episode_steps``) by itself, as ``gymnasium.vector.SyncVectorEnv`` does in the same
    ``autoreset_mode`` (an :class:`~gymnasium.vector.AutoresetMode` or its value, declared in
    ``metadata["autoreset_mode"]``):

    * ``NEXT_STEP`` ("NextStep", the default): the next :meth:`step` resets the car; that step
      ignores the car's action and returns the first observation of its new episode (drawn from
      the car's generator, as ``reset()`` without a seed would), reward 0,
      ``terminated = truncated = False``, and False in the info masks of the step entries
      (``_action_clipped``, ``_diverged`` and the metric names).
    * ``SAME_STEP`` ("SameStep"): the step that ends the episode resets the car; it returns the
      step's reward, terminated and truncated, the new episode's first observation, the last
      observation in ``info["final_obs"]`` and the step's info in ``info["final_info"]`` (masks
      ``_final_obs``, ``_final_info``), the new episode's entries in the info as for NEXT_STEP.
    * ``DISABLED`` ("Disabled"): no autoreset; reset ended cars with
      ``reset(options={"reset_mask": mask})``, stepping one before raises ``ResetNeeded``.

    ``info[name]`` of a metric name is its weighted mean-square term of the reward, as in the
    single environment (:data:`.env.INFO_TERMS`).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 200,
                "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, config: EnvConfig, num_envs: int = 1, max_episode_steps: int | None = MAX_EPISODE_STEPS,
                 render_mode: str | None = None, autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 threads: int | None = None):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise EnvArgumentError(f"num_envs must be a positive integer, got {num_envs!r}")
        if max_episode_steps is not None and (isinstance(max_episode_steps, bool) or not isinstance(
                max_episode_steps, (int, np.integer)) or max_episode_steps < 1):
            raise EnvArgumentError(f"max_episode_steps must be None or a positive integer, "
                                   f"got {max_episode_steps!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise EnvArgumentError(f"render_mode must be None or one of {self.metadata['render_modes']}, "
                                   f"got {render_mode!r}")
        self.autoreset_mode = _autoreset_mode(autoreset_mode)
        self.config = config
        self.num_envs = int(num_envs)
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.render_mode = render_mode
        self.metadata = {**type(self).metadata, "render_fps": int(round(1.0 / config.control_period)),
                         "autoreset_mode": self.autoreset_mode}
        n = self.num_envs
        self._core = HalfCarCore(config, n, render=render_mode is not None, threads=threads)
        self.layout = self._core.layout
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.action_space = batch_space(self.single_action_space, n)
        self.single_observation_space = spaces.Box(self._core.low, self._core.high, dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, n)
        self.reward_weights = dict(zip(METRIC_NAMES, config.weights))
        self._key = config.applied_key
        self._rngs: list[np.random.Generator | None] = [None] * n
        self._steps = np.zeros(n, dtype=np.int64)
        self._autoreset = np.zeros(n, dtype=bool)
        self._all = np.ones(n, dtype=bool)
        self._renderer = None

    # -------------------------------------------------------------- gymnasium API
    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        """Reset all cars (or those in ``options["reset_mask"]``).

        ``seed``: None (continue each car's generator), an int s (car i gets s + i) or one seed
        (or None) per car.
        """
        n = self.num_envs
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if options:
            raise ValueError(f"reset(options=...) takes only 'reset_mask' (got {sorted(options)}): speed, road and "
                             "the other settings are keyword arguments of gym.make_vec")
        if mask is not None:
            if not self._core.ready:
                raise error.ResetNeeded("reset all cars (without reset_mask) before a partial reset")
            mask = np.asarray(mask)
            if mask.shape != (n,) or mask.dtype != np.bool_ or not mask.any():
                raise ValueError(f"options['reset_mask'] must be a bool array of shape ({n},) with at "
                                 f"least one True, got {mask!r}")
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            super().reset(seed=int(seed))
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f"seed must be None, an int or a list of {n} seeds, got length {len(seeds)}")
        rows = self._all if mask is None else mask
        for i in np.flatnonzero(rows):
            if seeds[i] is not None or self._rngs[i] is None:
                self._rngs[i], _ = seeding.np_random(seeds[i])
        self._core.reset(self._rngs, None if mask is None else mask)
        self._steps[rows] = 0
        self._autoreset[rows] = False
        core = self._core
        info = {self._key: core.applied.copy(), f"_{self._key}": rows.copy()}
        if self.config.randomize is not None:
            info.update(self._randomized_info(rows))
        return core.obs.copy(), info

    def step(self, actions):
        core = self._core
        try:
            a = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"actions must be real numbers of shape ({self.num_envs}, 2), got {actions!r}") from None
        if a.shape != (self.num_envs, 2):
            raise ValueError(f"actions must have shape ({self.num_envs}, 2), got {a.shape}")
        ended = self._autoreset             # cars whose episode ended at the last step
        if self.autoreset_mode == AutoresetMode.DISABLED and ended.any():
            raise error.ResetNeeded(f"the episodes of cars {np.flatnonzero(ended).tolist()} are over "
                                    "(autoreset_mode Disabled): reset them with reset(options={'reset_mask': ...})")
        done = ended if self.autoreset_mode == AutoresetMode.NEXT_STEP else np.zeros(self.num_envs, dtype=bool)
        resetting = bool(done.any())
        if resetting:                       # actions of cars being reset are not used
            a = a.copy()
            a[done] = 0.0
        core.set_actions(a)
        core.step(done if resetting else None)
        self._steps += 1
        reward = core.reward.copy()
        terminated = core.terminated.copy()
        truncated = (self._steps >= self.max_episode_steps) if self.max_episode_steps is not None \
            else np.zeros(self.num_envs, dtype=bool)
        final: dict[str, Any] = {}
        if self.autoreset_mode == AutoresetMode.SAME_STEP and (terminated | truncated).any():
            done = terminated | truncated   # reset in this step, after the last observation and info
            resetting = True
            last = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(done):
                last[i] = core.obs[i].copy()
            step_info = self._step_info(np.zeros(self.num_envs, dtype=bool), self._all)
            final = {"final_obs": last, "_final_obs": done.copy(),
                     "final_info": _rows(step_info, done), "_final_info": done.copy()}
        if resetting:
            core.reset(self._rngs, done)
            self._steps[done] = 0
            if self.autoreset_mode == AutoresetMode.NEXT_STEP:
                reward[done] = 0.0
                terminated[done] = False
                truncated[done] = False
        info = self._step_info(done, ~done)
        if resetting and self.config.randomize is not None:
            info.update(self._randomized_info(done))
        info.update(final)
        self._autoreset = (terminated | truncated) if self.autoreset_mode != AutoresetMode.SAME_STEP \
            else np.zeros(self.num_envs, dtype=bool)
        return core.obs.copy(), reward, terminated, truncated, info

    def _step_info(self, done: np.ndarray, stepped: np.ndarray) -> dict[str, Any]:
        """The info of a step: the applied actions of all cars, the step entries of the cars
        ``stepped`` (0 and mask False for the cars ``done``, just reset)."""
        core = self._core
        terms = core.terms.T.copy()
        terms[:, done] = 0.0                # no step entries for cars that were reset
        info: dict[str, Any] = {
            self._key: core.applied.copy(), f"_{self._key}": self._all.copy(),
            "action_clipped": core.clipped & stepped, "_action_clipped": stepped,
            "diverged": core.diverged & stepped, "_diverged": stepped,
        }
        for q, name in enumerate(METRIC_NAMES):
            info[name] = terms[q]
            info[f"_{name}"] = stepped
        for name, value in core.limit_info(slice(None)).items():
            info[name] = np.where(stepped, value, 0.0)
            info[f"_{name}"] = stepped
        self._comfort_info(info, done, stepped)
        return info

    def _randomized_info(self, rows: np.ndarray) -> dict[str, Any]:
        """``info["randomized"]``: the values drawn by ``randomize`` per key, one entry per car,
        in the layout ``SyncVectorEnv`` gives the single envs' infos: the cars just reset
        (``info["_randomized"]`` and the inner masks ``_payload``, ...) hold their draw, the
        others 0 (None for ``road_class``)."""
        drawn: dict[str, Any] = {}
        for key in self._core.randomized[int(np.flatnonzero(rows)[0])]:
            values = np.full(self.num_envs, None, dtype=object) if key == "road_class" else np.zeros(self.num_envs)
            for i in np.flatnonzero(rows):
                values[i] = self._core.randomized[i][key]
            drawn[key], drawn[f"_{key}"] = values, rows.copy()
        return {"randomized": drawn, "_randomized": rows.copy()}

    def _comfort_info(self, info: dict[str, Any], done: np.ndarray, stepped: np.ndarray) -> None:
        """The squared ISO 2631-1 weighted accelerations of the step (see :class:`HalfCarEnv`), 0 for cars reset."""
        comfort = self._core.comfort.T.copy()
        comfort[:, done] = 0.0
        for q, name in enumerate(COMFORT_METRIC_NAMES):
            info[name] = comfort[q]
            info[f"_{name}"] = stepped

    def render(self):
        """A tuple of one RGB side view (H, W, 3) per car ("rgb_array" mode)."""
        if self.render_mode is None:
            logger.warn("You are calling render method without specifying any render mode. You can "
                        "specify the render_mode at initialization, e.g. gym.make_vec(id, num_envs=2, "
                        'vectorization_mode="vector_entry_point", render_mode="rgb_array")')
            return None
        if not self._core.ready:
            raise error.ResetNeeded("call reset() before render()")
        if self._renderer is None:
            from .render import HalfCarRenderer
            self._renderer = HalfCarRenderer("rgb_array", self.metadata["render_fps"])
        return tuple(self._renderer.draw(self._core.scene(i)) for i in range(self.num_envs))

    def close_extras(self, **kwargs):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # -------------------------------------------------------------- access
    @property
    def core(self) -> HalfCarCore:
        """The compiled core of the N cars (read it; stepping it directly desynchronises the
        environment); behind wrappers: :func:`.core.core_of`."""
        return self._core

    @property
    def batch(self):
        """The :class:`halfcar_gym.physics.simulator.HalfCarBatch` of the N cars."""
        return self._core.batch

    @property
    def speeds(self) -> np.ndarray:
        """Speeds of the current episodes [m s^-1] (N,)."""
        return self._core.speeds.copy()


def _autoreset_mode(value) -> AutoresetMode:
    """``value`` as an :class:`~gymnasium.vector.AutoresetMode` (the enum or its value)."""
    try:
        return AutoresetMode(value)
    except ValueError:
        raise EnvArgumentError(f"autoreset_mode must be one of {[m.value for m in AutoresetMode]} "
                               f"(gymnasium.vector.AutoresetMode), got {value!r}") from None


def _rows(info: dict[str, Any], rows: np.ndarray) -> dict[str, Any]:
    """``info`` kept at ``rows`` only: other entries 0 and their masks False (the nested info
    ``SyncVectorEnv`` builds from the cars in ``rows``)."""
    out: dict[str, Any] = {}
    for key, value in info.items():
        if not key.startswith("_"):
            keep = rows.reshape((-1,) + (1,) * (np.ndim(value) - 1))
            out[key] = np.where(keep, value, np.zeros_like(value))
            out[f"_{key}"] = rows.copy()
    return out


class _ModelVectorEnv(HalfCarVectorEnv):
    """A vector environment of one car model (:attr:`model`), built from the single env's arguments."""

    model = ""

    def __init__(self, num_envs: int = 1, max_episode_steps: int | None = MAX_EPISODE_STEPS,
                 render_mode: str | None = None, autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 threads: int | None = None, **env_kwargs):
        super().__init__(build_config(self.model, **env_kwargs), num_envs, max_episode_steps, render_mode,
                         autoreset_mode, threads)


class HalfCarMRVectorEnv(_ModelVectorEnv):
    """``num_envs`` copies of ``HalfCarMR-v0`` stepped together (see the module docstring).

    :param num_envs: number of cars N.
    :param max_episode_steps: truncation length (:data:`halfcar_gym.MAX_EPISODE_STEPS` by default;
        None: never truncate).
    :param render_mode: None or ``"rgb_array"`` (one frame per car).
    :param autoreset_mode: "NextStep" (default), "SameStep" or "Disabled" (see :class:`HalfCarVectorEnv`).
    :param threads: threads the cars are split over (default: all cores, ``NUMBA_NUM_THREADS``; the
        same bits per car for any number, see :class:`~halfcar_gym.physics.simulator.HalfCarBatch`).
    :param env_kwargs: the keyword arguments of :class:`.halfcar_mr.HalfCarMREnv`.
    """

    model = "semi-active"


class HalfCarActiveVectorEnv(_ModelVectorEnv):
    """``num_envs`` copies of ``HalfCarActive-v0`` stepped together (see the module docstring).

    :param num_envs: number of cars N.
    :param max_episode_steps: truncation length (:data:`halfcar_gym.MAX_EPISODE_STEPS` by default;
        None: never truncate).
    :param render_mode: None or ``"rgb_array"`` (one frame per car).
    :param autoreset_mode: "NextStep" (default), "SameStep" or "Disabled" (see :class:`HalfCarVectorEnv`).
    :param threads: threads the cars are split over (as :class:`HalfCarMRVectorEnv`).
    :param env_kwargs: the keyword arguments of :class:`.halfcar_active.HalfCarActiveEnv`.
    """

    model = "active"
