"""Machinery shared by the single and the vector half-car environments.

Nothing here integrates the vehicle: :class:`HalfCarCore` drives one
:class:`halfcar_gym.physics.simulator.HalfCarBatch` (N = 1 for a single environment, N for a vector
environment) and turns its state into observations, rewards and terminations with two compiled
helpers, so that a control step costs one call of the batch kernel plus two small compiled calls.

* :func:`build_config` validates the constructor arguments of every environment (one place,
  one set of error messages) into an :class:`EnvConfig`;
* :func:`observation_entries` is the single source of the observation layout (names, bounds,
  units) that the docstring tables of the environments document;
* :class:`HalfCarEnv` is the common ``gymnasium.Env`` of ``HalfCarMR-v0`` and ``HalfCarActive-v0``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numba import njit

from halfcar_gym.physics import kernels
from halfcar_gym.physics.metrics import METRIC_NAMES, PAPER_WEIGHTS
from halfcar_gym.physics.params import (
    ISO8608_CLASSES,
    ISO8608_REFUSED,
    SPEED_LIMITS,
    MRDamperParams,
    ParameterError,
    RoadParams,
    VehicleParams,
)
from halfcar_gym.physics.simulator import INTEGRATORS, HalfCarBatch, SimulationDiverged

__all__ = [
    "EnvArgumentError",
    "EnvConfig",
    "ObsEntry",
    "HalfCarCore",
    "HalfCarEnv",
    "build_config",
    "at_fixed_speed",
    "SPEED_DRAW_KEYS",
    "observation_entries",
    "passive_mean_squares",
    "SPEED_LIMITS",
]

#: Standard deviation of the ISO 8608 class D road [m]; observation bounds are set for roads up
#: to this roughness and scaled by sigma / SIGMA_CLASS_D on rougher roads.
SIGMA_CLASS_D = math.sqrt(RoadParams.iso8608("D").variance)
#: Bound of the observed positions and road elevations on roads up to class D [m].
ELEVATION_BOUND = 1.0
#: Largest road variance the environments accept [m^2]: sigma = 1 m, about 3.4 times the
#: roughest ISO 8608 class H (sigma = 0.30 m); beyond it the scaled bounds lose their meaning.
MAX_ROAD_VARIANCE = 1.0
#: Largest wheelbase a + b the environments accept [m], beyond any rigid road vehicle; the road
#: history the rear wheel needs grows with it.
MAX_WHEELBASE = 20.0
#: Most road elevations ``road_memory`` may store (as many as ``preview_points`` may be).
MAX_STORED_POINTS = 500
#: Shortest sub-step the environments accept [s]: 50 times finer than the default 0.5 ms; the
#: road buffers hold (a + b + preview) / (V dt) samples per car.
MIN_SUB_STEP = 1e-5

_MODELS = ("semi-active", "active")
_OBSERVATIONS = ("measured", "full")


class EnvArgumentError(ParameterError):
    """An environment argument outside its allowed range; the message names it."""


@dataclass(frozen=True)
class ObsEntry:
    """One entry of the observation vector: bounds before the roughness scaling."""

    name: str
    low: float
    high: float
    unit: str
    scaled: bool = True     # bounds scale with the road roughness


@dataclass(frozen=True)
class EnvConfig:
    """Validated configuration of a half-car environment (SI units); see :func:`build_config`."""

    model: str
    speed_low: float
    speed_high: float
    road: RoadParams
    vehicle: VehicleParams
    damper_front: MRDamperParams
    damper_rear: MRDamperParams
    control_period: float
    sub_step: float
    substeps: int
    preview: tuple[float, ...]
    observation: str
    weights: tuple[float, ...]
    weights_name: str
    stroke_limit: float
    action_offset: tuple[float, float]
    action_scale: tuple[float, float]
    force_max: float
    divergence_penalty: float
    memory: tuple[float, ...] = ()
    speed_choices: tuple[float, ...] = ()     # drawn from (uniformly) instead of the range
    integrator: str = "adaptive"              # HalfCarBatch's integrator: "adaptive" or "fixed"

    @property
    def applied_key(self) -> str:
        """The info key of the applied actions: "currents" [A] or "forces" [N]."""
        return "currents" if self.model == "semi-active" else "forces"

    @property
    def roughness(self) -> float:
        """Scale of the observation bounds: max(1, sigma / sigma_D)."""
        return max(1.0, math.sqrt(self.road.variance) / SIGMA_CLASS_D)

    @property
    def reference_speed(self) -> float:
        """Speed at which "normalized" weights are computed: the middle of the speed range."""
        return 0.5 * (self.speed_low + self.speed_high)


def _real(name: str, value: Any, low: float, high: float, unit: str, *, strict_low: bool = False) -> float:
    """``value`` as a float in the range, else EnvArgumentError naming ``name`` and the range.

    Booleans and strings are refused (``True`` or ``"5"`` is no speed), numpy scalars accepted.
    """
    allowed = f"{'(' if strict_low else '['}{low:g}, {high:g}]" + (f" {unit}" if unit else "")
    if isinstance(value, (bool, np.bool_, str, bytes)):
        raise EnvArgumentError(f"{name} must be a real number in {allowed}, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError, OverflowError):
        raise EnvArgumentError(f"{name} must be a real number in {allowed}, got {value!r}") from None
    if not math.isfinite(v):
        raise EnvArgumentError(f"{name} must be a finite number in {allowed}, got {value!r}")
    if not ((v > low if strict_low else v >= low) and v <= high):
        raise EnvArgumentError(f"{name} must lie in {allowed}, got {value!r}")
    return v


def _speed_bounds(speed, speed_range, speed_choices=None) -> tuple[float, float, tuple[float, ...]]:
    lo, hi = SPEED_LIMITS
    given = [k for k, v in (("speed", speed), ("speed_range", speed_range), ("speed_choices", speed_choices))
             if v is not None]
    if len(given) > 1:
        raise EnvArgumentError(f"give at most one of speed, speed_range and speed_choices, got {given}")
    if speed_choices is not None:
        try:
            vals = tuple(_real("speed_choices entry", v, lo, hi, "m/s") for v in speed_choices)
        except TypeError:
            raise EnvArgumentError(f"speed_choices must be a sequence of speeds in [{lo}, {hi}] m/s, "
                                   f"got {speed_choices!r}") from None
        if not vals:
            raise EnvArgumentError("speed_choices must hold at least one speed in "
                                   f"[{lo}, {hi}] m/s, got {speed_choices!r}")
        return min(vals), max(vals), vals
    if speed_range is None:
        v = _real("speed", 10.0 if speed is None else speed, lo, hi, "m/s")
        return v, v, ()
    try:
        a, b = speed_range
    except (TypeError, ValueError):
        raise EnvArgumentError(f"speed_range must be a pair (low, high) in [{lo}, {hi}] m/s, "
                               f"got {speed_range!r}") from None
    a = _real("speed_range low", a, lo, hi, "m/s")
    b = _real("speed_range high", b, lo, hi, "m/s")
    if a > b:
        raise EnvArgumentError(f"speed_range must have low <= high, got {speed_range!r}")
    return a, b, ()


#: constructor arguments that draw the speed per episode (dropped to build an env at one speed)
SPEED_DRAW_KEYS = ("speed_range", "speed_choices")


def at_fixed_speed(env_kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """``env_kwargs`` without the keys that draw the speed per episode (:data:`SPEED_DRAW_KEYS`)."""
    return {k: v for k, v in env_kwargs.items() if k not in SPEED_DRAW_KEYS}


def _road(road, road_class) -> RoadParams:
    """The road of ``road`` or ``road_class``.

    Class letters are case-insensitive by design: ISO 8608 names its classes by capital
    letters only, so "d" can mean nothing but class D.
    """
    if road is not None and road_class is not None:
        raise EnvArgumentError("give either road or road_class, not both")
    if road_class is not None:
        classes = tuple(ISO8608_CLASSES)
        if isinstance(road_class, str) and road_class.upper() in ISO8608_REFUSED:
            raise EnvArgumentError(f"road_class {road_class.upper()!r} is refused: "
                                   f"{ISO8608_REFUSED[road_class.upper()]}; road_class must be one of "
                                   f"{', '.join(classes)}")
        if not isinstance(road_class, str) or road_class.upper() not in ISO8608_CLASSES:
            raise EnvArgumentError(f"road_class must be one of the ISO 8608 classes {', '.join(classes)} "
                                   f"(either case), got {road_class!r}")
        road = RoadParams.iso8608(road_class.upper())
    elif road is None:
        road = RoadParams()
    elif not isinstance(road, RoadParams):
        raise EnvArgumentError(f"road must be a RoadParams, got {type(road).__name__}")
    _real("road.variance", road.variance, 0.0, MAX_ROAD_VARIANCE, "m^2")
    return road


def build_config(model: str, *, speed: float | None = None,
                 speed_range: tuple[float, float] | None = None,
                 speed_choices: Sequence[float] | None = None,
                 road: RoadParams | None = None, road_class: str | None = None,
                 control_period: float = 0.005, sub_step: float = 0.0005,
                 preview_distance: float = 5.0, preview_points: int = 10,
                 road_memory: float = 0.0, observation: str = "measured",
                 reward_weights: str | Mapping[str, float] = "paper",
                 stroke_limit: float | None = None, divergence_penalty: float = 1000.0,
                 vehicle: VehicleParams | None = None,
                 damper_front: MRDamperParams | None = None,
                 damper_rear: MRDamperParams | None = None,
                 force_max: float | None = None, integrator: str = "adaptive") -> EnvConfig:
    """Validate the environment arguments (documented in the environments' docstrings).

    Every invalid argument raises :class:`EnvArgumentError` (a ``ValueError``) that names the
    argument and its allowed range.  ``damper_front`` / ``damper_rear`` apply to the
    semi-active model only, ``force_max`` to the active model only.  ``integrator``:
    "adaptive" (default; RK4 sub-steps split where the MR dampers are stiff) or "fixed" (one
    RK4 step per ``sub_step``), see :class:`halfcar_gym.physics.simulator.HalfCarBatch`.
    """
    if model not in _MODELS:
        raise EnvArgumentError(f"model must be one of {_MODELS}, got {model!r}")
    speed_low, speed_high, choices = _speed_bounds(speed, speed_range, speed_choices)
    road_p = _road(road, road_class)
    if vehicle is not None and not isinstance(vehicle, VehicleParams):
        raise EnvArgumentError(f"vehicle must be a VehicleParams, got {type(vehicle).__name__}")
    vehicle = vehicle or VehicleParams()
    _real("vehicle.a + vehicle.b (the wheelbase)", vehicle.wheelbase, 0.0, MAX_WHEELBASE, "m")
    if model == "active":
        if damper_front is not None or damper_rear is not None:
            raise EnvArgumentError("damper_front / damper_rear apply to HalfCarMR only "
                                   "(the active model has passive dampers C_f, C_r in vehicle)")
        fmax = _real("force_max", 2000.0 if force_max is None else force_max, 0.0, 1e5, "N",
                     strict_low=True)
    elif force_max is not None:
        raise EnvArgumentError("force_max applies to HalfCarActive only "
                               "(the MR damper's current bound is MRDamperParams.current_max)")
    else:
        fmax = math.nan
    for name, d in (("damper_front", damper_front), ("damper_rear", damper_rear)):
        if d is not None and not isinstance(d, MRDamperParams):
            raise EnvArgumentError(f"{name} must be a MRDamperParams, got {type(d).__name__}")
    damper_front = damper_front or MRDamperParams()
    damper_rear = damper_rear or MRDamperParams()

    sub = _real("sub_step", sub_step, MIN_SUB_STEP, 0.01, "s")
    if not isinstance(integrator, str) or integrator not in INTEGRATORS:
        raise EnvArgumentError(f"integrator must be one of {sorted(INTEGRATORS)}, got {integrator!r}")
    period = _real("control_period", control_period, 0.0, 1.0, "s", strict_low=True)
    substeps = int(round(period / sub))
    if substeps < 1 or abs(substeps * sub - period) > 1e-9 * period:
        raise EnvArgumentError(f"control_period must be a whole multiple k * sub_step (k = 1, 2, ...), "
                               f"got control_period = {period:g} s and sub_step = {sub:g} s")

    dist = _real("preview_distance", preview_distance, 0.0, 50.0, "m")
    if isinstance(preview_points, bool) or not isinstance(preview_points, (int, np.integer)) \
            or not 0 <= preview_points <= 500:
        raise EnvArgumentError(f"preview_points must be an integer in [0, 500], got {preview_points!r}")
    if preview_points == 0 and dist > 0:    # one way to switch the sensor off: preview_distance = 0
        raise EnvArgumentError(f"preview_points = 0 with preview_distance = {dist:g} m > 0: a preview needs "
                               "preview_points in [1, 500]; preview_distance = 0 switches the preview off")
    n_prev = int(preview_points) if dist > 0 else 0
    preview = tuple(dist * (k + 1) / n_prev for k in range(n_prev)) if n_prev else ()
    mem = _real("road_memory", road_memory, 0.0, vehicle.wheelbase, "m (the wheelbase)")
    if mem > 0 and not preview:
        raise EnvArgumentError("road_memory needs a preview sensor (preview_distance > 0 and "
                               f"preview_points > 0), got road_memory = {road_memory!r}")
    # the stored preview: the front wheel's road (0) and behind it at the preview's spacing
    spacing = preview[0] if preview else 1.0
    if mem > 0 and mem / spacing + 1 > MAX_STORED_POINTS:
        raise EnvArgumentError(f"road_memory / (preview_distance / preview_points) + 1 stored road elevations "
                               f"must be at most {MAX_STORED_POINTS}, got road_memory = {mem:g} m with "
                               f"preview_distance = {dist:g} m, preview_points = {n_prev}")
    memory = tuple(0.0 - k * spacing for k in range(int(math.floor(mem / spacing + 1e-9)) + 1)) if mem > 0 else ()

    if observation not in _OBSERVATIONS:
        raise EnvArgumentError(f"observation must be one of {_OBSERVATIONS}, got {observation!r}")

    if stroke_limit is None:
        limit = math.inf
    else:
        limit = _real("stroke_limit", stroke_limit, 0.0, 1.0, "m", strict_low=True)
    penalty = _real("divergence_penalty", divergence_penalty, 0.0, 1e12, "")

    if model == "semi-active":
        imax = (damper_front.current_max, damper_rear.current_max)
        offset = (0.5 * imax[0], 0.5 * imax[1])
        scale = offset
    else:
        offset = (0.0, 0.0)
        scale = (fmax, fmax)

    config = EnvConfig(model=model, speed_low=speed_low, speed_high=speed_high, road=road_p,
                       vehicle=vehicle, damper_front=damper_front, damper_rear=damper_rear,
                       control_period=period, sub_step=sub, substeps=substeps, preview=preview,
                       observation=observation, weights=(), weights_name="",
                       stroke_limit=limit, action_offset=offset, action_scale=scale,
                       force_max=fmax, divergence_penalty=penalty, memory=memory,
                       speed_choices=choices, integrator=integrator)
    weights, name = _weights(reward_weights, config)
    return dataclasses.replace(config, weights=weights, weights_name=name)


def _weights(reward_weights, config: EnvConfig) -> tuple[tuple[float, ...], str]:
    if isinstance(reward_weights, str):
        if reward_weights == "paper":
            return tuple(PAPER_WEIGHTS[k] for k in METRIC_NAMES), "paper"
        if reward_weights == "normalized":
            try:
                ms = passive_mean_squares(config.model, config.reference_speed, config.vehicle,
                                          config.damper_front, config.damper_rear, config.road,
                                          config.sub_step, config.integrator)
            except SimulationDiverged as exc:
                raise EnvArgumentError(f"reward_weights='normalized' needs a passive response, but the "
                                       f"passive run diverged ({exc}); give the weights instead") from None
            ref = []
            for name, m in zip(METRIC_NAMES, ms):
                if m > 0:
                    ref.append(m)
                elif config.model == "active" and name.startswith("force_"):
                    ref.append(config.force_max ** 2)    # the passive car's actuator force is 0
                else:
                    raise EnvArgumentError(f"reward_weights='normalized' needs a passive response: "
                                           f"the mean square of {name} is {m} on this road")
            return tuple(1.0 / r for r in ref), "normalized"
        raise EnvArgumentError(f"reward_weights must be 'paper', 'normalized' or a mapping of "
                               f"{METRIC_NAMES} to weights >= 0, got {reward_weights!r}")
    if not isinstance(reward_weights, Mapping):
        raise EnvArgumentError(f"reward_weights must be 'paper', 'normalized' or a mapping, "
                               f"got {type(reward_weights).__name__}")
    unknown = set(reward_weights) - set(METRIC_NAMES)
    missing = set(METRIC_NAMES) - set(reward_weights)
    if unknown or missing:
        raise EnvArgumentError(f"reward_weights must have exactly the keys {METRIC_NAMES}; "
                               f"missing {sorted(missing)}, unknown {sorted(unknown)}")
    w = tuple(_real(f"reward_weights[{k!r}]", reward_weights[k], 0.0, math.inf, "")
              for k in METRIC_NAMES)
    return w, "custom"


@functools.lru_cache(maxsize=64)
def passive_mean_squares(model: str, speed: float, vehicle: VehicleParams, damper_front: MRDamperParams,
                         damper_rear: MRDamperParams, road: RoadParams, sub_step: float,
                         integrator: str = "adaptive") -> tuple[float, ...]:
    """Mean squares of the eight metrics of the passive car (0 A, or 0 N) at ``speed``.

    A short fixed-seed Monte-Carlo estimate (16 roads x 30 s after a 10 s transient; about 5 %
    standard error on each mean square), cached per configuration: it only scales the reward
    terms.
    """
    from halfcar_gym.analysis.montecarlo import simulate_rms

    res = simulate_rms(speed, 0.0, 0.0, duration=30.0, transient=10.0, realizations=16, seed=0,
                       vehicle=vehicle, damper_front=damper_front, damper_rear=damper_rear,
                       road=road, dt=sub_step, model=model, integrator=integrator)
    return tuple(res.rms[k] ** 2 for k in METRIC_NAMES)


# ------------------------------------------------------------------ observation layout
_MEASURED = (
    ObsEntry("front suspension stroke y_c + a theta - y_f", -1.0, 1.0, "m"),
    ObsEntry("rear suspension stroke y_c - b theta - y_r", -1.0, 1.0, "m"),
    ObsEntry("front stroke rate", -50.0, 50.0, "m/s"),
    ObsEntry("rear stroke rate", -50.0, 50.0, "m/s"),
    ObsEntry("body heave rate dy_c", -10.0, 10.0, "m/s"),
    ObsEntry("body pitch rate dtheta", -10.0, 10.0, "rad/s"),
    ObsEntry("body heave acceleration", -200.0, 200.0, "m/s^2"),
    ObsEntry("body pitch acceleration", -200.0, 200.0, "rad/s^2"),
    ObsEntry("front wheel acceleration", -5000.0, 5000.0, "m/s^2"),
    ObsEntry("rear wheel acceleration", -5000.0, 5000.0, "m/s^2"),
)
_FULL = (
    ObsEntry("body heave y_c", -1.0, 1.0, "m"),
    ObsEntry("body heave rate dy_c", -10.0, 10.0, "m/s"),
    ObsEntry("body pitch theta", -1.0, 1.0, "rad"),
    ObsEntry("body pitch rate dtheta", -10.0, 10.0, "rad/s"),
    ObsEntry("front wheel position y_f", -1.0, 1.0, "m"),
    ObsEntry("front wheel velocity dy_f", -50.0, 50.0, "m/s"),
    ObsEntry("rear wheel position y_r", -1.0, 1.0, "m"),
    ObsEntry("rear wheel velocity dy_r", -50.0, 50.0, "m/s"),
)


def env_config(env) -> EnvConfig:
    """The EnvConfig of a half-car environment (single, wrapped or vector)."""
    for obj in (env, getattr(env, "unwrapped", None)):
        cfg = getattr(obj, "config", None)
        if isinstance(cfg, EnvConfig):
            return cfg
    raise ValueError(f"env must be a halfcar_gym environment, got {type(env).__name__}")


def observation_entries(config: EnvConfig) -> list[ObsEntry]:
    """The observation vector of ``config``, entry by entry, with unscaled bounds."""
    rows = list(_MEASURED if config.observation == "measured" else _FULL)
    if config.model == "semi-active":
        rows += [ObsEntry("front damper current (applied)", 0.0, config.damper_front.current_max, "A",
                          scaled=False),
                 ObsEntry("rear damper current (applied)", 0.0, config.damper_rear.current_max, "A",
                          scaled=False)]
    else:
        f = config.force_max
        rows += [ObsEntry("front actuator force (applied)", -f, f, "N", scaled=False),
                 ObsEntry("rear actuator force (applied)", -f, f, "N", scaled=False)]
    rows.append(ObsEntry("speed V", SPEED_LIMITS[0], SPEED_LIMITS[1], "m/s", scaled=False))
    rows += [ObsEntry(f"road elevation {d:g} m ahead of the front wheel", -ELEVATION_BOUND,
                      ELEVATION_BOUND, "m") for d in config.preview]
    rows += [ObsEntry(f"stored road elevation {-d:g} m behind the front wheel" if d else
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


# ------------------------------------------------------------------ compiled helpers
@njit(cache=True)
def _map_actions(a, offset, scale, out, clipped):  # pragma: no cover - compiled
    """Normalised actions a (N, 2) -> physical out = offset + scale * clip(a, -1, 1).

    Returns False (and writes nothing) if any entry is not finite.
    """
    n = a.shape[0]
    for i in range(n):
        for k in range(2):
            if not math.isfinite(a[i, k]):
                return False
    for i in range(n):
        c = False
        for k in range(2):
            v = float(a[i, k])
            if v > 1.0:
                v = 1.0
                c = True
            elif v < -1.0:
                v = -1.0
                c = True
            out[i, k] = offset[k] + scale[k] * v
        clipped[i] = c
    return True


@njit(cache=True)
def _observe(rows, state, applied, params, kind, road, i0, lag, speeds, dt, preview, full,
             low, high, obs, score, mean_sq, weights, diverged, stroke_limit, penalty,
             reward, terms, terminated):  # pragma: no cover - compiled
    """Observations (and, if ``score``, rewards, terms and terminations) of the cars in ``rows``.

    Road heights are read from the batch's grids exactly as the kernel reads them (front wheel
    at grid point i0, rear ``lag`` points behind, linear in between); accelerations come from
    the kernel's right-hand side.  A diverged car keeps its previous observation, gets the
    reward ``-penalty``, NaN terms and terminates.
    """
    n_car = state.shape[0]
    n_prev = preview.shape[0]
    a = params[10]
    b = params[11]
    dx = np.empty(kernels.N_STATES)
    vals = np.empty(obs.shape[1])
    for n in range(n_car):
        if not rows[n]:
            continue
        if diverged[n]:
            if score:
                reward[n] = -penalty
                for q in range(kernels.N_METRICS):
                    terms[n, q] = np.nan
                terminated[n] = True
            continue
        x = state[n]
        row = road[n]
        if score:
            s = 0.0
            for q in range(kernels.N_METRICS):
                t = weights[q] * mean_sq[n, q]
                terms[n, q] = t
                s += t
            reward[n] = -s
            terminated[n] = (abs(x[0] + a * x[2] - x[4]) > stroke_limit
                             or abs(x[0] - b * x[2] - x[6]) > stroke_limit)
        j = 0
        if full:
            for q in range(8):
                vals[q] = x[q]
            j = 8
        else:
            lg = lag[n]
            nl = int(math.floor(lg))
            k = i0 - nl - 1
            hf = row[i0]
            hr = row[k] + (1.0 - (lg - nl)) * (row[k + 1] - row[k])
            kernels.rhs(x, hf, hr, params, kind, applied[n, 0], applied[n, 1], dx)
            vals[0] = x[0] + a * x[2] - x[4]
            vals[1] = x[0] - b * x[2] - x[6]
            vals[2] = x[1] + a * x[3] - x[5]
            vals[3] = x[1] - b * x[3] - x[7]
            vals[4] = x[1]
            vals[5] = x[3]
            vals[6] = dx[1]
            vals[7] = dx[3]
            vals[8] = dx[5]
            vals[9] = dx[7]
            j = 10
        vals[j] = applied[n, 0]
        vals[j + 1] = applied[n, 1]
        vals[j + 2] = speeds[n]
        j += 3
        grid = 1.0 / (speeds[n] * dt)
        for p in range(n_prev):
            pos = preview[p] * grid
            k = int(math.floor(pos))
            f = pos - k
            k += i0
            vals[j + p] = row[k] + f * (row[k + 1] - row[k])
        for q in range(obs.shape[1]):
            v = vals[q]
            if v < low[q]:
                v = low[q]
            elif v > high[q]:
                v = high[q]
            obs[n, q] = v


# ------------------------------------------------------------------ the core
class HalfCarCore:
    """N cars of one configuration: episode draws, actions, observations, rewards.

    Used with N = 1 by :class:`HalfCarEnv` and with N = num_envs by the vector environments,
    so that both run exactly the same code (and produce bitwise identical trajectories).
    ``render`` stores more road ahead of the front wheel (beyond the preview, for the picture);
    it does not change the road a car meets.
    """

    def __init__(self, config: EnvConfig, n: int, render: bool = False):
        self.config = config
        self.n = int(n)
        self.preview = np.asarray(config.preview, dtype=np.float64)
        # the road samples the compiled observer reads: ahead (preview), then behind (memory)
        self._road_points = np.asarray(config.preview + config.memory, dtype=np.float64)
        lookahead = self.preview[-1] if self.preview.size else 0.0
        if render:
            lookahead = max(lookahead + 1.5, 3.0)
        self.batch = HalfCarBatch(self.n, model=config.model, vehicle=config.vehicle,
                                  damper_front=config.damper_front, damper_rear=config.damper_rear,
                                  road=config.road, dt=config.sub_step, substeps=config.substeps,
                                  min_speed=config.speed_low, max_lookahead=lookahead,
                                  integrator=config.integrator)
        self.low, self.high = observation_bounds(config)
        self._low64 = self.low.astype(np.float64)
        self._high64 = self.high.astype(np.float64)
        self.obs_dim = self.low.size
        n_mem = len(config.memory)
        self._preview_columns = slice(self.obs_dim - n_mem - self.preview.size, self.obs_dim - n_mem)
        self.obs = np.zeros((self.n, self.obs_dim), dtype=np.float32)
        self.reward = np.zeros(self.n)
        self.terms = np.zeros((self.n, kernels.N_METRICS))
        self.terminated = np.zeros(self.n, dtype=bool)
        self.clipped = np.zeros(self.n, dtype=bool)
        self.speeds = np.full(self.n, config.speed_low)
        self.weights = np.asarray(config.weights, dtype=np.float64)
        self._offset = np.asarray(config.action_offset, dtype=np.float64)
        self._scale = np.asarray(config.action_scale, dtype=np.float64)
        self._physical = np.zeros((self.n, 2))
        self._all = np.ones(self.n, dtype=bool)
        self._no_mean_sq = np.zeros((self.n, kernels.N_METRICS))
        self._road_rngs: list = [None] * self.n
        self._full = config.observation == "full"
        self._ready = False

    # -------------------------------------------------------------- episodes
    def draw_episode(self, rng: np.random.Generator) -> tuple[float, np.random.Generator]:
        """Draw an episode's speed and road generator from ``rng`` (a fixed number of draws).

        The road gets its own generator (seeded from ``rng``) so that the number of road
        samples generated, which depends on buffer refills, never shifts later draws.
        """
        c = self.config
        if c.speed_choices:
            speed = float(c.speed_choices[int(rng.integers(len(c.speed_choices)))])
        else:
            speed = c.speed_low if c.speed_low == c.speed_high else float(rng.uniform(c.speed_low, c.speed_high))
        road_rng = np.random.default_rng(int(rng.integers(0, 2**63 - 1, dtype=np.int64)))
        return speed, road_rng

    def reset(self, rngs: Sequence[np.random.Generator], mask: np.ndarray | None = None) -> None:
        """Start new episodes for all cars (or those in ``mask``), drawing from ``rngs[i]``."""
        rows = self._all if mask is None else np.asarray(mask, dtype=bool)
        for i in np.flatnonzero(rows):
            self.speeds[i], self._road_rngs[i] = self.draw_episode(rngs[i])
        self.batch.reset(self.speeds, self._road_rngs, None if mask is None else rows)
        self._ready = True
        self._compute(rows, False, self._no_mean_sq)

    # -------------------------------------------------------------- stepping
    def set_actions(self, actions: np.ndarray) -> np.ndarray:
        """Map normalised actions (N, 2) in [-1, 1] to currents [A] or forces [N].

        Non-finite entries raise ValueError; entries outside [-1, 1] are clipped and their rows
        flagged in :attr:`clipped`.
        """
        if not _map_actions(actions, self._offset, self._scale, self._physical, self.clipped):
            raise ValueError(f"actions must be finite; got {np.asarray(actions).tolist()!r}")
        return self._physical

    def step(self) -> None:
        """One control step at the actions last given to :meth:`set_actions`."""
        if not self._ready:
            raise gym.error.ResetNeeded("call reset() before step()")
        res = self.batch.step(self._physical)
        self._compute(self._all, True, res.mean_square)

    def _compute(self, rows: np.ndarray, score: bool, mean_sq: np.ndarray) -> None:
        b = self.batch
        road, i0, lag = b.road_buffer()
        c = self.config
        _observe(rows, b.state, b.applied, b.params, b.kind, road, i0, lag, self.speeds, c.sub_step,
                 self._road_points, self._full, self._low64, self._high64, self.obs, score,
                 mean_sq, self.weights, b.diverged, c.stroke_limit,
                 c.divergence_penalty, self.reward, self.terms, self.terminated)

    def full_state(self) -> np.ndarray:
        """(N, 14) the simulator's state (12 entries, see :mod:`halfcar_gym.physics.kernels`) and the
        road heights h_f, h_r under the front and rear wheels [SI]: what the observation omits."""
        b = self.batch
        road = np.array([b.wheel_road(i) for i in range(self.n)])
        return np.concatenate([b.state, road], axis=1)

    @property
    def diverged(self) -> np.ndarray:
        """(N,) the car's numerical solution blew up (it is no longer integrated)."""
        return self.batch.diverged

    @property
    def applied(self) -> np.ndarray:
        """(N, 2) currents [A] (or forces [N]) applied at the end of the step."""
        return self.batch.applied

    # -------------------------------------------------------------- rendering
    def scene(self, i: int) -> dict[str, Any]:
        """What :mod:`halfcar_gym.envs.render` draws of car ``i`` (SI units)."""
        b = self.batch
        road, i0, lag = b.road_buffer()
        dx = self.speeds[i] * b.dt
        behind = int(math.floor(lag[i]))
        ahead = int(math.floor(b.max_lookahead / dx))
        k = np.arange(i0 - behind, i0 + ahead + 1)
        return {
            "state": b.state[i].copy(), "a": self.config.vehicle.a, "b": self.config.vehicle.b,
            "road_x": (k - i0) * dx, "road_h": road[i, k].copy(),
            "preview_x": self.preview.copy(), "preview_h": self.obs[i, self._preview_columns]
            .astype(np.float64), "applied": b.applied[i].copy(), "model": self.config.model,
            "speed": float(self.speeds[i]), "time": float(b.time[i]),
            "diverged": bool(b.diverged[i]),
            "applied_max": tuple(np.asarray(self.config.action_offset) + self.config.action_scale),
        }


# ------------------------------------------------------------------ the single environment
class HalfCarEnv(gym.Env):
    """Common implementation of ``HalfCarMR-v0`` and ``HalfCarActive-v0`` (see those classes).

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
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = spaces.Box(self._core.low, self._core.high, dtype=np.float32)
        self.reward_weights = dict(zip(METRIC_NAMES, config.weights))
        self._key = config.applied_key
        self._renderer = None
        self._ended: str | None = None      # why the episode is over, None while it runs

    # -------------------------------------------------------------- gymnasium API
    def step(self, action):
        core = self._core
        if not core._ready:
            raise gym.error.ResetNeeded("call reset() before step()")
        if self._ended is not None:
            raise gym.error.ResetNeeded(f"the episode is over ({self._ended}): call reset() before step()")
        try:
            a = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"action must be 2 real numbers, got {action!r}") from None
        if a.size != 2:
            raise ValueError(f"action must have shape (2,), got {np.shape(action)}")
        core.set_actions(a.reshape(1, 2))
        core.step()
        diverged = bool(core.diverged[0])
        terminated = bool(core.terminated[0])
        if terminated:
            self._ended = ("terminated: the numerical solution diverged" if diverged else
                           f"terminated: a suspension stroke exceeded stroke_limit = {self.config.stroke_limit:g} m")
        info = {self._key: core.applied[0].copy(), "action_clipped": bool(core.clipped[0]),
                "diverged": diverged}
        info.update(zip(METRIC_NAMES, core.terms[0].tolist()))
        if self.render_mode == "human":
            self.render()
        return core.obs[0].copy(), float(core.reward[0]), terminated, False, info

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if options:
            raise ValueError(f"options are not used by this environment, got {sorted(options)}")
        core = self._core
        core.reset([self.np_random])
        self._ended = None
        if self.render_mode == "human":
            self.render()
        return core.obs[0].copy(), {self._key: core.applied[0].copy()}

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("You are calling render method without specifying any render mode. "
                            "You can specify the render_mode at initialization, e.g. "
                            f'gym.make("{self.spec.id if self.spec else "halfcar_gym/HalfCarMR-v0"}", '
                            'render_mode="rgb_array")')
            return None
        if not self._core._ready:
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
