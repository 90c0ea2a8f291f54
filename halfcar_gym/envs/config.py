"""The arguments of the half-car environments: validation into one :class:`EnvConfig`.

:func:`build_config` validates the constructor arguments of every environment (single and
vector, semi-active and active: one place, one set of error messages) into a frozen
:class:`EnvConfig` in SI units.  The defaults come from :mod:`halfcar_gym.physics.params`
(:data:`~halfcar_gym.physics.params.CONTROL_PERIOD`, ``PREVIEW_DISTANCE``, ...), where each is
defined once.  :data:`MODEL_ARGUMENTS` is the one description of what differs between the two
models' arguments.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from halfcar_gym.physics.metrics import METRIC_NAMES, PAPER_WEIGHTS
from halfcar_gym.physics.obstacles import make_event
from halfcar_gym.physics.params import (
    CONTROL_PERIOD,
    FORCE_MAX,
    ISO8608_CLASSES,
    ISO8608_REFUSED,
    PREVIEW_DISTANCE,
    PREVIEW_POINTS,
    SPEED_LIMITS,
    SUB_STEP,
    EndStopParams,
    MRDamperParams,
    ParameterError,
    RoadParams,
    VehicleParams,
    check_real,
    end_stop_params,
)
from halfcar_gym.physics.simulator import INTEGRATORS, SimulationDiverged

from .world import (
    GRAVITY,
    PREVIEW_ERROR_DEFAULT,
    RANDOMIZE_DEFAULT,
    SENSOR_NOISE_DEFAULT,
    PreviewError,
    Randomization,
)

__all__ = [
    "EnvArgumentError",
    "EnvConfig",
    "build_config",
    "env_config",
    "parameter_object",
    "at_fixed_speed",
    "SPEED_DRAW_KEYS",
    "MODEL_ARGUMENTS",
    "MODELS",
    "OBSERVATIONS",
    "passive_mean_squares",
    "SPEED_LIMITS",
    "SIGMA_CLASS_D",
    "MAX_ROAD_VARIANCE",
    "MAX_WHEELBASE",
    "MAX_STORED_POINTS",
    "MIN_SUB_STEP",
]

#: Standard deviation of the ISO 8608 class D road [m]; observation bounds are set for roads up
#: to this roughness and scaled by sigma / SIGMA_CLASS_D on rougher roads.
SIGMA_CLASS_D = math.sqrt(RoadParams.iso8608("D").variance)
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

#: The car models and the observation kinds.
MODELS = ("semi-active", "active")
OBSERVATIONS = ("measured", "full")
#: The arguments that belong to one model only (the other refuses them): what differs between
#: the constructors of ``HalfCarMR-v0`` and ``HalfCarActive-v0``.
MODEL_ARGUMENTS = {"semi-active": ("damper_front", "damper_rear"), "active": ("force_max",)}


class EnvArgumentError(ParameterError):
    """An environment argument outside its allowed range; the message names it."""


def _real(name: str, value: Any, low: float, high: float, unit: str, *, strict_low: bool = False) -> float:
    """:func:`~halfcar_gym.physics.params.check_real` raising :class:`EnvArgumentError`."""
    return check_real(name, value, low, high, strict_low=strict_low, unit=unit, error=EnvArgumentError)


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
    events: tuple = ()                        # road events (halfcar_gym.physics.obstacles)
    random_road: bool = True                  # the random road under the events
    end_stops: EndStopParams | None = None    # progressive bump / rebound stops (None: off)
    unilateral_tyres: bool = False            # tyres without tension (lift-off in info)
    # the world as it is (halfcar_gym.envs.world options; None / False: the paper's ideal world)
    sensor_noise: tuple = ()                  # ((observation key, std [SI]), ...)
    preview_error: PreviewError | None = None
    action_rate_limit: float | None = None    # [A/s] or [N/s]
    computation_delay: bool = False
    randomize: Randomization | None = None
    comfort_weights: tuple[float, float] = (0.0, 0.0)   # reward weights of heave_acc_wk, pitch_acc_we

    @property
    def applied_key(self) -> str:
        """The info key of the applied actions: "currents" [A] or "forces" [N]."""
        return "currents" if self.model == "semi-active" else "forces"

    @property
    def roughness(self) -> float:
        """Scale of the observation bounds: max(1, sigma / sigma_D), sigma of the roughest road
        the car may meet (``randomize`` may draw rougher roads than ``road``)."""
        variance = self.road.variance
        if self.randomize is not None:
            variance = max([variance] + [RoadParams.iso8608(c).variance for c in self.randomize.road_class])
        return max(1.0, math.sqrt(variance) / SIGMA_CLASS_D)

    @property
    def reference_speed(self) -> float:
        """Speed at which "normalized" weights are computed: the middle of the speed range."""
        return 0.5 * (self.speed_low + self.speed_high)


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


def parameter_object(name: str, value: Any, cls: type) -> Any:
    """``value`` as a ``cls`` (a parameter dataclass of :mod:`halfcar_gym.physics.params`): None, a
    ``cls``, or a mapping of its fields, the plain-data form ``EnvSpec.to_json`` writes
    (``dataclasses.asdict``), so that a spec survives a JSON round trip.  Unknown keys and values
    outside a field's range raise :class:`EnvArgumentError` naming ``name``."""
    if value is None or isinstance(value, cls):
        return value
    fields = sorted(f.name for f in dataclasses.fields(cls))
    if not isinstance(value, Mapping):
        raise EnvArgumentError(f"{name} must be a {cls.__name__} or a mapping of its fields {fields}, "
                               f"got {type(value).__name__}")
    unknown = sorted(set(value) - set(fields))
    if unknown:
        raise EnvArgumentError(f"{name}: unknown key {unknown[0]!r}; allowed {fields}")
    try:
        return cls(**value)
    except ParameterError as exc:
        raise EnvArgumentError(f"{name}: {exc}") from None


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
    else:
        road = parameter_object("road", road, RoadParams) or RoadParams()
    _real("road.variance", road.variance, 0.0, MAX_ROAD_VARIANCE, "m^2")
    return road


def build_config(model: str, *, speed: float | None = None,
                 speed_range: tuple[float, float] | None = None,
                 speed_choices: Sequence[float] | None = None,
                 road: RoadParams | Mapping[str, float] | None = None, road_class: str | None = None,
                 control_period: float = CONTROL_PERIOD, sub_step: float = SUB_STEP,
                 preview_distance: float = PREVIEW_DISTANCE, preview_points: int = PREVIEW_POINTS,
                 road_memory: float = 0.0, observation: str = "measured",
                 reward_weights: str | Mapping[str, float] = "paper",
                 stroke_limit: float | None = None, divergence_penalty: float = 1000.0,
                 vehicle: VehicleParams | Mapping[str, float] | None = None,
                 damper_front: MRDamperParams | Mapping[str, float] | None = None,
                 damper_rear: MRDamperParams | Mapping[str, float] | None = None,
                 force_max: float | None = None, integrator: str = "adaptive",
                 events: Sequence = (), random_road: bool = True, end_stops: Any = None,
                 unilateral_tyres: bool = False,
                 sensor_noise: str | Mapping[str, float] | None = None,
                 preview_error: str | Mapping[str, float] | None = None,
                 action_rate_limit: float | None = None, computation_delay: bool = False,
                 randomize: str | Mapping[str, Any] | None = None) -> EnvConfig:
    """Validate the environment arguments (documented in the environments' docstrings).

    Every invalid argument raises :class:`EnvArgumentError` (a ``ValueError``) that names the
    argument and its allowed range.  ``road``, ``vehicle``, ``damper_front`` and ``damper_rear``
    are parameter objects or mappings of their fields (:func:`parameter_object`), and every
    argument accepts the plain data ``EnvSpec.to_json`` turns it into (mappings for dataclasses,
    lists for tuples), so ``gym.make(EnvSpec.from_json(env.spec.to_json()))`` rebuilds the
    environment (road events keep their ``kind`` field; a recorded profile round trips when given
    as a mapping with its ``elevation`` list).  ``damper_front`` / ``damper_rear`` apply to the
    semi-active model only, ``force_max`` to the active model only.  ``integrator``:
    "adaptive" (default; RK4 sub-steps split where the MR dampers are stiff) or "fixed" (one
    RK4 step per ``sub_step``), see :class:`halfcar_gym.physics.simulator.HalfCarBatch`.
    ``events``: road events at distances from the front wheel's start (objects or mappings of
    :mod:`halfcar_gym.physics.obstacles`, e.g. ``[{"kind": "hump", "at": 20.0}]``), on the random
    road or, with ``random_road=False``, on a flat one.  Physical limits outside the paper, off
    by default: ``end_stops`` (None, True, an EndStopParams or a mapping of its fields) and
    ``unilateral_tyres`` (then a step's info has ``lift_off_front`` / ``lift_off_rear`` [s]),
    see :class:`halfcar_gym.physics.simulator.HalfCarBatch`.  ``sensor_noise``, ``preview_error``,
    ``action_rate_limit``, ``computation_delay`` and ``randomize``: the imperfect world of
    :mod:`halfcar_gym.envs.world` (docs/world.md), all off by default.
    """
    if model not in MODELS:
        raise EnvArgumentError(f"model must be one of {MODELS}, got {model!r}")
    speed_low, speed_high, choices = _speed_bounds(speed, speed_range, speed_choices)
    road_p = _road(road, road_class)
    vehicle = parameter_object("vehicle", vehicle, VehicleParams) or VehicleParams()
    _real("vehicle.a + vehicle.b (the wheelbase)", vehicle.wheelbase, 0.0, MAX_WHEELBASE, "m")
    if model == "active":
        if damper_front is not None or damper_rear is not None:
            raise EnvArgumentError("damper_front / damper_rear apply to HalfCarMR only "
                                   "(the active model has passive dampers C_f, C_r in vehicle)")
        fmax = _real("force_max", FORCE_MAX if force_max is None else force_max, 0.0, 1e5, "N",
                     strict_low=True)
    elif force_max is not None:
        raise EnvArgumentError("force_max applies to HalfCarActive only "
                               "(the MR damper's current bound is MRDamperParams.current_max)")
    else:
        fmax = math.nan
    damper_front = parameter_object("damper_front", damper_front, MRDamperParams) or MRDamperParams()
    damper_rear = parameter_object("damper_rear", damper_rear, MRDamperParams) or MRDamperParams()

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

    if observation not in OBSERVATIONS:
        raise EnvArgumentError(f"observation must be one of {OBSERVATIONS}, got {observation!r}")

    if stroke_limit is None:
        limit = math.inf
    else:
        limit = _real("stroke_limit", stroke_limit, 0.0, 1.0, "m", strict_low=True)
    penalty = _real("divergence_penalty", divergence_penalty, 0.0, 1e12, "")
    events_t = _events(events, limit)
    if not isinstance(random_road, bool | np.bool_):
        raise EnvArgumentError(f"random_road must be True or False, got {random_road!r}")
    if not random_road and not events_t:
        raise EnvArgumentError("random_road=False needs events (a flat road without events is no test)")
    stops = end_stop_params(end_stops, error=EnvArgumentError)
    if not isinstance(unilateral_tyres, bool | np.bool_):
        raise EnvArgumentError(f"unilateral_tyres must be True or False, got {unilateral_tyres!r}")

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
                       speed_choices=choices, integrator=integrator, events=events_t,
                       random_road=bool(random_road), end_stops=stops,
                       unilateral_tyres=bool(unilateral_tyres))
    config = dataclasses.replace(config, **world_options(
        config, sensor_noise=sensor_noise, preview_error=preview_error, action_rate_limit=action_rate_limit,
        computation_delay=computation_delay, randomize=randomize))
    weights, name = _weights(reward_weights, config)
    return dataclasses.replace(config, weights=weights, weights_name=name,
                               comfort_weights=COMFORT_REWARD_WEIGHTS if name == "comfort" else (0.0, 0.0))


def _option_mapping(name: str, value, default: Mapping, allowed=None) -> Mapping | None:
    """None, "default" (-> ``default``) or a mapping whose keys lie in ``allowed``."""
    if value is None:
        return None
    if isinstance(value, str) and value == "default":
        return default
    if not isinstance(value, Mapping):
        raise EnvArgumentError(f"{name} must be None, 'default' or a mapping, got {value!r}")
    unknown = sorted(set(value) - set(default if allowed is None else allowed))
    if unknown:
        raise EnvArgumentError(f"{name}: unknown key {unknown[0]!r}; allowed "
                               f"{sorted(default if allowed is None else allowed)}")
    return value


def _range(name: str, value, low: float, high: float, unit: str, *, strict_low: bool = False):
    try:
        lo, hi = value
    except (TypeError, ValueError):
        raise EnvArgumentError(f"{name} must be a pair (low, high), got {value!r}") from None
    lo = _real(f"{name} low", lo, low, high, unit, strict_low=strict_low)
    hi = _real(f"{name} high", hi, low, high, unit, strict_low=strict_low)
    if lo > hi:
        raise EnvArgumentError(f"{name} must have low <= high, got {value!r}")
    return lo, hi


def preview_error_option(value, has_preview: bool) -> PreviewError | None:
    """The validated ``preview_error``: None, "default" or a mapping of :class:`PreviewError`'s fields
    (EnvArgumentError naming the key); it needs a preview sensor (``has_preview``)."""
    perr = _option_mapping("preview_error", value, PREVIEW_ERROR_DEFAULT)
    if perr is None:
        return None
    if not has_preview:
        raise EnvArgumentError("preview_error needs a preview sensor (preview_distance > 0)")
    return PreviewError(
        height_noise=_real("preview_error['height_noise']", perr.get("height_noise", 0.0), 0.0, 1.0, "m"),
        range=_real("preview_error['range']", perr["range"], 0.0, 1e3, "m") if "range" in perr else math.inf,
        resolution=_real("preview_error['resolution']", perr.get("resolution", 0.0), 0.0, 1.0, "m"),
        latency=_real("preview_error['latency']", perr.get("latency", 0.0), 0.0, 1.0, "s"))


def world_options(config: EnvConfig, *, sensor_noise=None, preview_error=None, action_rate_limit=None,
                  computation_delay=False, randomize=None) -> dict[str, Any]:
    """The validated world options of :mod:`halfcar_gym.envs.world` as EnvConfig fields.

    The keys of ``sensor_noise`` are checked against the observation layout by the core
    (:class:`halfcar_gym.envs.core.HalfCarCore`), which knows it.
    """
    out: dict[str, Any] = {}
    if isinstance(sensor_noise, str) and sensor_noise == "default":
        noise = SENSOR_NOISE_DEFAULT
    elif sensor_noise is None or isinstance(sensor_noise, Mapping):
        noise = sensor_noise
    else:
        raise EnvArgumentError(f"sensor_noise must be None, 'default' or a mapping of observation keys to "
                               f"standard deviations >= 0, got {sensor_noise!r}")
    if noise is not None:
        out["sensor_noise"] = tuple((str(k), _real(f"sensor_noise[{k!r}]", v, 0.0, 1e6, "(SI unit of the channel)"))
                                    for k, v in noise.items())
    p = preview_error_option(preview_error, bool(config.preview))
    if p is not None:
        out["preview_error"] = p
    if action_rate_limit is not None:
        unit = "A/s" if config.model == "semi-active" else "N/s"
        out["action_rate_limit"] = _real("action_rate_limit", action_rate_limit, 0.0, 1e12, unit,
                                         strict_low=True)
    if not isinstance(computation_delay, bool | np.bool_):
        raise EnvArgumentError(f"computation_delay must be True or False, got {computation_delay!r}")
    out["computation_delay"] = bool(computation_delay)
    rand = _option_mapping("randomize", randomize, RANDOMIZE_DEFAULT)
    if rand is not None:
        out["randomize"] = _randomization(rand, config)
    return out


def _randomization(rand: Mapping, config: EnvConfig) -> Randomization:
    v = config.vehicle
    payload = tire = damper = None
    classes: tuple[str, ...] = ()
    if "payload" in rand:
        payload = _range("randomize['payload']", rand["payload"], -math.inf, 1e5, "kg")
        if v.sprung_mass + payload[0] <= 0:
            raise EnvArgumentError(f"randomize['payload']: low = {payload[0]:g} kg leaves a sprung mass "
                                   f"M + payload <= 0 (M = {v.sprung_mass:g} kg)")
        k2f = config.damper_front.k2 if config.model == "semi-active" else 0.0
        k2r = config.damper_rear.k2 if config.model == "semi-active" else 0.0
        load = payload[1] * GRAVITY
        sag = max(load * v.b / v.wheelbase / (v.spring_front + k2f), load * v.a / v.wheelbase / (v.spring_rear + k2r))
        if sag >= config.stroke_limit:
            raise EnvArgumentError(f"randomize['payload']: high = {payload[1]:g} kg sags the suspension "
                                   f"{sag:g} m at rest, beyond stroke_limit = {config.stroke_limit:g} m")
    if "tire_scale" in rand:
        tire = _range("randomize['tire_scale']", rand["tire_scale"], 0.0, 10.0, "", strict_low=True)
    if "damper_scale" in rand:
        if config.model != "semi-active":
            raise EnvArgumentError("randomize['damper_scale'] applies to HalfCarMR only (MR damper parameters)")
        damper = _range("randomize['damper_scale']", rand["damper_scale"], 0.0, 10.0, "", strict_low=True)
    if "road_class" in rand:
        rc = rand["road_class"]
        if isinstance(rc, str) or not isinstance(rc, Sequence) or not rc:
            raise EnvArgumentError(f"randomize['road_class'] must be a non-empty list of ISO 8608 classes, got {rc!r}")
        for c in rc:
            try:
                _road(None, c)
            except EnvArgumentError as exc:
                raise EnvArgumentError(f"randomize['road_class']: {exc}") from None
        classes = tuple(c.upper() for c in rc)
    return Randomization(payload=payload, tire_scale=tire, damper_scale=damper, road_class=classes)


def _events(events, stroke_limit: float) -> tuple:
    """The road events, each checked (EnvArgumentError naming ``events[i]``)."""
    if isinstance(events, (str, bytes, Mapping)) or not isinstance(events, Sequence):
        raise EnvArgumentError(f"events must be a list of road events, got {events!r}")
    out = []
    for i, spec in enumerate(events):
        try:
            e = make_event(spec)
        except ParameterError as exc:
            raise EnvArgumentError(f"events[{i}]: {exc}") from None
        if e.peak >= stroke_limit:
            raise EnvArgumentError(f"events[{i}]: an event {e.peak:g} m high meets a stroke_limit of "
                                   f"{stroke_limit:g} m: it must be lower than the stroke limit")
        out.append(e)
    return tuple(out)


#: ``reward_weights="comfort"``: weights of the squared ISO 2631-1 weighted accelerations
#: (heave_acc_wk [m s^-2], pitch_acc_we [rad s^-2]) that replace the paper's rho_1 = rho_2 = 1 on the
#: unweighted ones.  1 on the Wk-weighted heave and 0.4^2 m^2/rad^2 on the We-weighted pitch: the
#: vibration total value of ISO 2631-1:1997 (8.2.3, Eq. 9) of a seated person, with the standard's
#: multiplying factor r_y = 0.40 m/rad of pitch on the seat surface, so that the two terms are the
#: comfort the standard counts.  The strokes, tyre deflections and forces keep the paper's weights.
COMFORT_REWARD_WEIGHTS: tuple[float, float] = (1.0, 0.4 ** 2)


def _comfort_weights() -> tuple[float, ...]:
    """The eight weights of ``reward_weights="comfort"``: the paper's, without the unweighted accelerations."""
    return tuple(0.0 if k in ("heave_acc", "pitch_acc") else PAPER_WEIGHTS[k] for k in METRIC_NAMES)


def _weights(reward_weights, config: EnvConfig) -> tuple[tuple[float, ...], str]:
    if isinstance(reward_weights, str):
        if reward_weights == "paper":
            return tuple(PAPER_WEIGHTS[k] for k in METRIC_NAMES), "paper"
        if reward_weights == "comfort":
            return _comfort_weights(), "comfort"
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
        raise EnvArgumentError(f"reward_weights must be 'paper', 'normalized', 'comfort' or a mapping of "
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


def env_config(env) -> EnvConfig:
    """The EnvConfig of a half-car environment (single, wrapped or vector)."""
    for obj in (env, getattr(env, "unwrapped", None)):
        cfg = getattr(obj, "config", None)
        if isinstance(cfg, EnvConfig):
            return cfg
    raise ValueError(f"env must be a halfcar_gym environment, got {type(env).__name__}")
