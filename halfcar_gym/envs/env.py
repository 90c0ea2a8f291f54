"""The single half-car environment (``gymnasium.Env``) and the description of its two models.

:class:`HalfCarEnv` is the common ``gymnasium.Env`` of ``HalfCarMR-v0`` and ``HalfCarActive-v0``;
the two registered classes differ only by their :class:`ModelDescription` (the car model, the
texts of their docstrings and the model's own arguments, :data:`.config.MODEL_ARGUMENTS`):
:func:`model_env_class` builds each from its description, with the constructor signature and
the observation tables generated from :func:`.config.build_config` and
:func:`.observation.observation_entries`.
"""

from __future__ import annotations

import dataclasses
import inspect
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from halfcar_gym import MAX_EPISODE_STEPS, MR_ENV
from halfcar_gym.physics import params
from halfcar_gym.physics.metrics import METRIC_NAMES
from halfcar_gym.physics.params import FORCE_MAX
from halfcar_gym.physics.simulator import HalfCarBatch

from .config import MODEL_ARGUMENTS, EnvArgumentError, EnvConfig, build_config
from .core import HalfCarCore
from .observation import observation_table

__all__ = ["HalfCarEnv", "ModelDescription", "model_env_class", "INFO_TERMS"]

#: What ``info[name]`` of a step holds for each metric name of
#: :data:`halfcar_gym.physics.metrics.METRIC_NAMES` (single and vector environments): the weighted
#: mean-square term ``rho_i E[m_i^2]`` of the reward (E the mean over the step's sub-steps).
#: Analysis results (``rms`` mappings) key the rms of the same metric by the same name.
INFO_TERMS = "weighted mean square rho_i E[m_i^2] over the step"


# ------------------------------------------------------------------ the single environment
class HalfCarEnv(gym.Env):
    """Common implementation of ``HalfCarMR-v0`` and ``HalfCarActive-v0`` (see those classes).

    ``info`` of a step holds the applied actions (``"currents"`` [A] or ``"forces"`` [N]),
    ``"action_clipped"``, ``"diverged"`` and, under each name of
    :data:`halfcar_gym.physics.metrics.METRIC_NAMES`, that metric's *weighted mean-square term*
    ``rho_i E[m_i^2]`` of the reward over the step (not an rms: with unit weights it is the
    plain mean square; see :data:`INFO_TERMS`).

    An episode that terminated (stroke limit or blow-up) is over: :meth:`step` raises
    ``gymnasium.error.ResetNeeded`` until :meth:`reset`, as it does before the first reset.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 200}

    def __init__(self, config: EnvConfig, render_mode: str | None = None):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise EnvArgumentError(f"render_mode must be None or one of {self.metadata['render_modes']}, "
                                   f"got {render_mode!r}")
        self.config = config
        self.render_mode = render_mode
        self.metadata = {**type(self).metadata, "render_fps": int(round(1.0 / config.control_period))}
        self._core = HalfCarCore(config, 1, render=render_mode is not None)
        self.layout = self._core.layout
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = spaces.Box(self._core.low, self._core.high, dtype=np.float32)
        self.reward_weights = dict(zip(METRIC_NAMES, config.weights))
        self._key = config.applied_key
        self._renderer = None
        self._ended: str | None = None      # why the episode is over, None while it runs
        # the core's arrays a step reads (updated in place), looked up once
        core = self._core
        self._action = np.zeros((1, 2))
        self._obs_row, self._info_row, self._applied_row = core.obs[0], core.info_values[0], core.applied[0]
        self._reward, self._terminated, self._diverged, self._clipped = (core.reward, core.terminated,
                                                                         core.diverged, core.clipped)
        self._limits = core.batch.lift_off is not None

    # -------------------------------------------------------------- gymnasium API
    def step(self, action):
        core = self._core
        if not core.ready:
            raise gym.error.ResetNeeded("call reset() before step()")
        if self._ended is not None:
            raise gym.error.ResetNeeded(f"the episode is over ({self._ended}): call reset() before step()")
        if type(action) is np.ndarray and action.shape == (2,) and action.dtype.kind == "f":
            self._action[0] = action                # the common case, without a temporary array
        else:
            self._action[0] = self._as_action(action)
        core.set_actions(self._action)
        core.step()
        diverged = bool(self._diverged[0])
        terminated = bool(self._terminated[0])
        if terminated:
            self._ended = ("terminated: the numerical solution diverged" if diverged else
                           f"terminated: a suspension stroke exceeded stroke_limit = {self.config.stroke_limit:g} m")
        info = dict(zip(core.info_names, self._info_row.tolist()))
        info[self._key] = self._applied_row.copy()
        info["action_clipped"] = bool(self._clipped[0])
        info["diverged"] = diverged
        if self._limits:
            info.update(core.limit_info(0))
        if self.render_mode == "human":
            self.render()
        return self._obs_row.copy(), float(self._reward[0]), terminated, False, info

    @staticmethod
    def _as_action(action) -> np.ndarray:
        """``action`` as 2 floats, or a ValueError that says what it got."""
        try:
            a = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"action must be 2 real numbers, got {action!r}") from None
        if a.size != 2:
            raise ValueError(f"action must have shape (2,), got {np.shape(action)}")
        return a.reshape(2)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if options:
            raise ValueError(f"reset(options=...) takes no options (got {sorted(options)}): speed, road and the "
                             "other settings are keyword arguments of gym.make")
        core = self._core
        core.reset([self.np_random])
        self._ended = None
        if self.render_mode == "human":
            self.render()
        info = {self._key: core.applied[0].copy()}
        if self.config.randomize is not None:
            info["randomized"] = dict(core.randomized[0])
        return core.obs[0].copy(), info

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("You are calling render method without specifying any render mode. "
                            "You can specify the render_mode at initialization, e.g. "
                            f'gym.make("{self.spec.id if self.spec else MR_ENV}", '
                            'render_mode="rgb_array")')
            return None
        if not self._core.ready:
            raise gym.error.ResetNeeded("call reset() before render()")
        if self._renderer is None:
            from .render import HalfCarRenderer
            self._renderer = HalfCarRenderer(self.render_mode, self.metadata["render_fps"])
        return self._renderer.draw(self._core.scene(0))

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # -------------------------------------------------------------- access for tests, controllers
    @property
    def core(self) -> HalfCarCore:
        """The compiled core of this environment (read it; stepping it directly desynchronises the
        environment).  Through wrappers: ``env.unwrapped.core`` or :func:`.core.core_of`."""
        return self._core

    @property
    def batch(self) -> HalfCarBatch:
        """The simulator (one car) behind this environment."""
        return self._core.batch

    @property
    def speed(self) -> float:
        """Speed of the current episode [m s^-1]."""
        return float(self._core.speeds[0])

    @property
    def preview_distances(self) -> np.ndarray:
        """Distances ahead of the front wheel of the preview entries [m]."""
        return self._core.preview.copy()


# ------------------------------------------------------------------ the two models
@dataclass(frozen=True)
class ModelDescription:
    """What differs between ``HalfCarMR-v0`` and ``HalfCarActive-v0``: the car model and the texts
    of the docstring sections that depend on it (Markdown, gymnasium's section layout)."""

    model: str              # "semi-active" or "active", see build_config
    env_id: str
    description: str
    action_space: str
    applied_bounds: str     # the observation bounds of the applied actions
    rewards: str
    starting_state: str
    example: str
    arguments: str          # the model's own arguments (MODEL_ARGUMENTS), as list items

    def docstring(self) -> str:
        """The environment's docstring: the model's texts and the shared ones, the observation
        tables generated from the layout at the default arguments."""
        measured = build_config(self.model)
        full = build_config(self.model, observation="full")
        p = {"control_period": f"{params.CONTROL_PERIOD:g}", "sub_step": f"{params.SUB_STEP:g}",
             "control_ms": f"{params.CONTROL_PERIOD * 1e3:g}", "preview_distance": f"{params.PREVIEW_DISTANCE:g}",
             "preview_points": str(params.PREVIEW_POINTS), "force_max": f"{params.FORCE_MAX:g}",
             "episode_steps": str(MAX_EPISODE_STEPS),
             "episode_s": f"{MAX_EPISODE_STEPS * params.CONTROL_PERIOD:g}"}
        d = dataclasses.replace(self, **{f: getattr(self, f).format(p=p) for f in _TEXT_FIELDS})
        return _DOC.format(
            d=d, p=p, measured_table=observation_table(measured),
            full_table=observation_table(full, elide_road_after=1))

    def signature(self) -> inspect.Signature:
        """The constructor's signature: ``render_mode`` then the keyword arguments of
        :func:`.config.build_config` that apply to this model."""
        other = {a for m, args in MODEL_ARGUMENTS.items() if m != self.model for a in args}
        params = [inspect.Parameter("self", inspect.Parameter.POSITIONAL_OR_KEYWORD),
                  inspect.Parameter("render_mode", inspect.Parameter.POSITIONAL_OR_KEYWORD, default=None,
                                    annotation="str | None")]
        for p in inspect.signature(build_config).parameters.values():
            if p.name == "model" or p.name in other:
                continue
            if p.name == "force_max":
                p = p.replace(default=FORCE_MAX, annotation="float")
            params.append(p)
        return inspect.Signature(params)


_TEXT_FIELDS = ("description", "action_space", "applied_bounds", "rewards", "starting_state", "example",
                "arguments")


def model_env_class(cls: type[HalfCarEnv]) -> type[HalfCarEnv]:
    """Class decorator: give a :class:`HalfCarEnv` subclass with a ``description`` its constructor
    (``render_mode`` and the model's keyword arguments, validated by :func:`.config.build_config`)
    and its docstring."""
    d: ModelDescription = cls.description
    sig = d.signature()

    def __init__(self, render_mode: str | None = None, **env_kwargs):
        bound = sig.bind(self, render_mode, **env_kwargs)      # TypeError naming an unknown argument
        del bound
        HalfCarEnv.__init__(self, build_config(d.model, **env_kwargs), render_mode)

    __init__.__signature__ = sig
    __init__.__qualname__ = f"{cls.__qualname__}.__init__"
    __init__.__doc__ = f"``{d.env_id}``: see the class docstring for the arguments."
    cls.__init__ = __init__
    cls.__doc__ = d.docstring()
    return cls


_DOC = """
## Description

{d.description}

## Action Space

{d.action_space}

## Observation Space

``Box(low, high, (13 + P + M',), float32)`` with ``P = preview_points`` (0 if
``preview_distance = 0``) and M' stored road elevations (0 unless ``road_memory > 0``).
With ``observation="measured"`` (default), P = {p[preview_points]}, ``preview_distance = {p[preview_distance]}``:

{measured_table}

Preview point k (k = 1..P) lies ``k * preview_distance / P`` metres ahead of the front
wheel; the front wheel meets it ``k * preview_distance / (P V)`` seconds later.  With
``road_memory = M > 0`` the observation ends with M' = floor(M P / preview_distance) + 1
more road elevations: what the preview sensor saw, stored, under the front wheel and
``j * preview_distance / P`` metres behind it (j = 1..M' - 1): the road the rear wheel
meets in the next ``a + b - j * preview_distance / P`` metres.  Strokes are
positive in extension, displacements upward from the static equilibrium on a flat road,
pitch positive nose up; accelerations are those of the state at the end of the step.
Every entry has a key besides its label (``stroke_front``, ``heave_rate``, ``applied_front``,
``speed``, ``preview``, ...: :class:`halfcar_gym.envs.observation.ObservationLayout`, also
``env.unwrapped.layout``); code should find columns by key.

With ``observation="full"`` the first ten rows are replaced by the eight mechanical states:

{full_table}

The MR dampers' internal states (y_1, z) are never observed.  {d.applied_bounds}  Bounds are
for roads up to ISO 8608 class D (the largest values simulated there at up to 50 m/s stay below
a quarter of each bound); on rougher roads every bound except those of the applied actions and
the speed is multiplied by ``sigma / sigma_D`` (road standard deviation over that of class D,
0.0184 m).  Values beyond a bound are clipped to it.

## Rewards

{d.rewards}

``info`` under each metric name holds that metric's term ``rho_i E[m_i^2]`` of the reward over
the step: a *weighted mean square*, not an rms (the analysis results key the rms of the metric
by the same name); give unit weights (``reward_weights={{name: 1.0, ...}}``) to read plain mean
squares.  ``info`` also holds the applied actions, ``"action_clipped"`` and ``"diverged"``, and
under ``"heave_acc_wk"`` [m^2 s^-4] and ``"pitch_acc_we"`` [rad^2 s^-4] the *squares* of the ISO 2631-1
Wk-weighted heave and We-weighted pitch accelerations of the body at the end of the step (the
accelerations filtered every control step from the episode's start, first-order-hold discretisations
of the weightings at the control period; not multiplied by any weight, their mean over an episode is
the weighted mean square).  ``reward_weights="comfort"`` charges them to the reward (with the
weights :data:`halfcar_gym.envs.config.COMFORT_REWARD_WEIGHTS`) in place of the unweighted
accelerations; the strokes, tyres and forces keep the paper's weights.

## Starting State

{d.starting_state}

## Episode End

The episode terminates if ``stroke_limit`` is set and a suspension stroke exceeds it at
the end of a step, or if the numerical solution blows up (a state beyond 100 SI units or
NaN, e.g. with a too long fixed ``sub_step``): then ``info["diverged"]`` is True, the observation
is the last finite one and the reward is ``-divergence_penalty``.  A terminated episode is
over: a further ``step()`` raises ``gymnasium.error.ResetNeeded`` until ``reset()``.  The
episode is truncated after ``max_episode_steps`` (:data:`halfcar_gym.MAX_EPISODE_STEPS` =
{p[episode_steps]} steps = {p[episode_s]} s at the default control period, set at registration)
by gymnasium's ``TimeLimit`` wrapper, which the environment does not see: the car can physically drive on, and every
further step through the wrapper returns ``truncated = True`` again; call ``reset()``.

## Arguments

```python
import gymnasium as gym
import halfcar_gym
{d.example}
```

- ``render_mode``: None, ``"rgb_array"`` (a side view as an RGB array) or ``"human"``
  (the same in a matplotlib window).
- ``speed``: fixed speed in [1, 50] [m/s]; 10 m/s if neither ``speed`` nor ``speed_range``.
- ``speed_range``: ``(low, high)`` in [1, 50] [m/s]: a speed drawn per episode.
- ``speed_choices``: speeds in [1, 50] [m/s], one drawn per episode with equal chances
  (instead of ``speed`` or ``speed_range``).
- ``road``: :class:`halfcar_gym.physics.params.RoadParams` (alpha_r [rad/m], variance in [0, 1]
  [m^2]); default the paper's road (alpha_r = 0.45 rad/m, sigma^2 = 3e-4 m^2).
- ``road_class``: an ISO 8608 class "A" to "F" instead of ``road`` (G and H are refused:
  the wheels would leave the ground, see ``halfcar_gym.physics.params.ISO8608_REFUSED``), in
  either case ("d" is class D).
- ``control_period``: time an action is held, in (0, 1] [s] and a whole multiple of
  ``sub_step`` (default :data:`halfcar_gym.physics.params.CONTROL_PERIOD` = {p[control_period]}).
- ``sub_step``: RK4 integration step in [1e-5, 0.01] [s] (default {p[sub_step]}).
- ``integrator``: ``"adaptive"`` (default) splits a sub-step further, per car and from the
  state alone, where the stiff Bouc-Wen element needs it (large stroke rates), so no speed,
  offered road class or action history diverges; ``"fixed"`` keeps exactly ``sub_step``
  (a 10 ms fixed step diverges).
- ``preview_distance``: farthest preview point ahead of the front wheel in [0, 50] [m]
  (default {p[preview_distance]}; 0 switches the preview off, whatever ``preview_points``).
- ``preview_points``: number of preview points in [1, 500] (default {p[preview_points]}); 0 only with
  ``preview_distance = 0`` (a distance without points is refused rather than dropped).
- ``road_memory``: how far behind the front wheel the previewed road stays in the
  observation, in [0, a + b] [m] (default 0: not at all; needs the preview; at most 500
  stored elevations, M' above).
- ``observation``: ``"measured"`` (default) or ``"full"`` (mechanical states).
- ``reward_weights``: ``"paper"`` (default), ``"normalized"``, ``"comfort"`` (see Rewards) or a mapping from the eight
  metric names to weights >= 0.
- ``stroke_limit``: stroke in (0, 1] [m] beyond which the episode terminates (default None).
- ``divergence_penalty``: minus the reward of a step that blows up (default 1000).
- ``vehicle``: :class:`halfcar_gym.physics.params.VehicleParams` (paper's values by default;
  wheelbase a + b up to 20 m).
- ``end_stops``: progressive bump and rebound stops (outside the paper; default None, off):
  True for the defaults of :class:`halfcar_gym.physics.params.EndStopParams`, an EndStopParams or
  a mapping of its fields (docs/limits.md).
- ``unilateral_tyres``: tyres that cannot pull the wheel down (default False, the paper's linear
  tyres); then ``info["lift_off_front"]`` / ``info["lift_off_rear"]`` hold the seconds each
  wheel was off the ground during the step.
{d.arguments}
- ``events``: road events at distances from the front wheel's start (objects or mappings of
  :mod:`halfcar_gym.physics.obstacles`, e.g. ``[{{"kind": "hump", "at": 20.0}}]``), met by the
  rear wheel a wheelbase later; ``random_road``: whether the random road lies under them
  (default True; False needs events).
- ``sensor_noise``, ``preview_error``, ``action_rate_limit``, ``computation_delay``,
  ``randomize``: sensors, preview, actuator and car as they are (default off: the paper's
  ideal world), see :mod:`halfcar_gym.envs.world` and docs/world.md; the values drawn by
  ``randomize`` are in ``info["randomized"]`` of ``reset()``.

Every invalid argument raises :class:`halfcar_gym.envs.config.EnvArgumentError` (a
``ValueError``) naming it and its allowed range.

## Version History

- v0: initial version.
"""
