"""The vehicle family as Gymnasium environments: the quarter car and the full car, MR or active.

* ``halfcar_gym/QuarterCarMR-v0`` / ``QuarterCarActive-v0``: the half car's front (or rear) corner
  with its share of the body, heave only; one MR damper current (one actuator force) as action.
* ``halfcar_gym/FullCarMR-v0`` / ``FullCarActive-v0``: two half cars side by side (heave, pitch,
  roll; four corners, optional anti-roll bars) on two wheel tracks; four currents (forces).

Both follow HalfCarMR-v0 (:mod:`halfcar_gym.envs.env`): actions in [-1, 1] mapped affinely onto
[0, I_max] [A] (or [-F_max, F_max] [N]), a control period of 5 ms with ten RK4 sub-steps, the
reward ``-J`` of the step (Eq. 26 over the vehicle's metrics, :func:`metric_weights`), episodes of
2000 steps (10 s), termination with ``info["diverged"]`` and the divergence penalty where the
numerical solution blows up, a native vector environment (``gymnasium.make_vec(...,
vectorization_mode="vector_entry_point")``) whose sub-environment i behaves as the single one
seeded with s + i.  The vehicles are :mod:`halfcar_gym.physics.vehicles`, integrated by
:mod:`halfcar_gym.physics.vehicle_kernel`.

Observation (float32; :func:`observation_keys` names the entries): each corner's stroke [m] and
stroke rate [m/s], the body rates (heave [m/s], pitch and roll [rad/s] where the body has them),
each corner's applied current [A] (or force [N]), the speed [m/s], then the preview: the road
elevation [m] at ``preview_points`` distances up to ``preview_distance`` ahead of the front axle,
for each track (left first).

Arguments (``gym.make(id, ...)``, all optional; SI units): ``speed`` (default 10 m/s) or
``speed_range`` (drawn per episode); ``road`` (RoadParams or mapping) or ``road_class`` (ISO 8608
"A"-"F"); ``preview_distance`` (5 m) and ``preview_points`` (10); ``vehicle`` (the half car's
VehicleParams the corners are taken from) and ``damper`` (MRDamperParams of every damper, MR
only) or ``force_max`` (active only, 2000 N); ``divergence_penalty`` (1000).  The quarter car
also takes ``side`` ("front" or "rear"); the full car ``tracks`` ("isotropic", default,
"identical" or "independent", :mod:`halfcar_gym.physics.tracks`), ``track_width`` [m],
``roll_inertia`` [kg m^2] and ``anti_roll_front`` / ``anti_roll_rear`` [N/m].  Of the world options
of HalfCarMR-v0: ``end_stops`` and ``unilateral_tyres`` (the physical limits of every corner;
``info["lift_off_<corner>"]`` [s] with unilateral tyres) and ``sensor_noise`` (None, "default":
:func:`sensor_noise_default`, or {observation key: std}), ``action_rate_limit`` [A/s or N/s] and
``computation_delay`` (the actuator as HalfCarMR-v0's, per corner), ``events`` (road events across
the whole road, :mod:`halfcar_gym.physics.obstacles`), ``random_road`` and ``randomize`` (the
mismatched car per episode, :func:`draw_vehicle`; the reset's ``info["randomized"]``) and
``preview_error`` (the preview sensor's noise, range, resolution and latency, as HalfCarMR-v0's,
on each track); ``reward_weights`` ("paper", or a weight for each of the vehicle's metric names).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numba import njit

from halfcar_gym import MAX_EPISODE_STEPS
from halfcar_gym.analysis.comfort import discretize, filter_sample
from halfcar_gym.physics import vehicles
from halfcar_gym.physics.params import (
    CONTROL_PERIOD,
    FORCE_MAX,
    PREVIEW_DISTANCE,
    PREVIEW_POINTS,
    SPEED_LIMITS,
    SUB_STEP,
    EndStopParams,
    MRDamperParams,
    RoadParams,
    VehicleParams,
    check_real,
    end_stop_params,
)
from halfcar_gym.physics.road import episode_road_rng
from halfcar_gym.physics.tracks import TRACKS
from halfcar_gym.physics.vehicle_kernel import CORNER_SIZE, HEAD
from halfcar_gym.physics.vehicle_simulator import VehicleBatch, corner_names, metric_names, metric_weights

from .config import EnvArgumentError, _events, _real, _road, _speed_bounds, parameter_object, preview_error_option
from .core import COMFORT_FILTER_METHOD, _actuate
from .observation import ELEVATION_BOUND
from .world import DAMPER_FORCE_FIELDS, RANDOMIZE_DEFAULT, PreviewError, Randomization

__all__ = ["FamilyConfig", "family_config", "family_env_config", "sensor_noise_default", "draw_vehicle",
           "FamilyLayout", "metric_weights", "observation_keys", "VehicleEnv", "VehicleVectorEnv", "QuarterCarMREnv",
           "QuarterCarActiveEnv", "FullCarMREnv", "FullCarActiveEnv", "QuarterCarMRVectorEnv",
           "QuarterCarActiveVectorEnv", "FullCarMRVectorEnv", "FullCarActiveVectorEnv"]

VEHICLES = ("quarter", "full")


@dataclass(frozen=True)
class FamilyConfig:
    """Validated configuration of a family environment (SI units); see :func:`family_config`."""

    vehicle: vehicles.Vehicle
    model: str
    speed_low: float
    speed_high: float
    road: RoadParams
    tracks: str
    preview: tuple[float, ...]
    weights: tuple[float, ...]
    force_max: float
    divergence_penalty: float
    control_period: float = CONTROL_PERIOD
    sub_step: float = SUB_STEP
    end_stops: EndStopParams | None = None       # progressive bump / rebound stops (None: off)
    unilateral_tyres: bool = False                # tyres without tension (lift-off in info)
    sensor_noise: tuple = ()                      # ((observation key, std [SI]), ...)
    action_rate_limit: float | None = None        # [A/s] or [N/s]
    computation_delay: bool = False               # the command takes effect one step late
    events: tuple = ()                            # road events across the road (obstacles)
    random_road: bool = True                      # the random road under the events
    randomize: Randomization | None = None        # the mismatched car, drawn per episode
    preview_error: PreviewError | None = None     # the preview sensor as it is

    @property
    def applied_key(self) -> str:
        """The info key of the applied actions: "currents" [A] or "forces" [N]."""
        return "currents" if self.model == "semi-active" else "forces"


def family_config(kind: str, model: str, *, speed=None, speed_range=None, road=None, road_class=None,
                  preview_distance: float = PREVIEW_DISTANCE, preview_points: int = PREVIEW_POINTS,
                  vehicle=None, damper=None, force_max=None, divergence_penalty: float = 1000.0,
                  side: str | None = None, tracks: str | None = None, track_width: float | None = None,
                  roll_inertia: float | None = None, anti_roll_front: float | None = None,
                  anti_roll_rear: float | None = None, end_stops=None, unilateral_tyres: bool = False,
                  sensor_noise=None, action_rate_limit: float | None = None,
                  computation_delay: bool = False, events=(), random_road: bool = True,
                  randomize=None, preview_error=None, reward_weights="paper") -> FamilyConfig:
    """Validate a family environment's arguments (see the module docstring); every invalid one
    raises :class:`~halfcar_gym.envs.config.EnvArgumentError` naming it and its allowed range."""
    if kind not in VEHICLES:
        raise EnvArgumentError(f"kind must be one of {VEHICLES}, got {kind!r}")
    low, high, _ = _speed_bounds(speed, speed_range)
    road_p = _road(road, road_class)
    half = parameter_object("vehicle", vehicle, VehicleParams) or VehicleParams()
    if model == "active":
        if damper is not None:
            raise EnvArgumentError("damper applies to the MR models only (the active car has passive dampers)")
        fmax = _real("force_max", FORCE_MAX if force_max is None else force_max, 0.0, 1e5, "N", strict_low=True)
    else:
        if force_max is not None:
            raise EnvArgumentError("force_max applies to the active models only")
        fmax = math.nan
    d = parameter_object("damper", damper, MRDamperParams) or MRDamperParams()
    full_only = {"tracks": tracks, "track_width": track_width, "roll_inertia": roll_inertia,
                 "anti_roll_front": anti_roll_front, "anti_roll_rear": anti_roll_rear}
    if kind == "quarter":
        given = [k for k, v in full_only.items() if v is not None]
        if given:
            raise EnvArgumentError(f"{', '.join(given)} apply to the full car only")
        if side not in (None, "front", "rear"):
            raise EnvArgumentError(f"side must be 'front' or 'rear', got {side!r}")
        veh = vehicles.quarter_car(half, side or "front", d)
        tr = "identical"
    else:
        if side is not None:
            raise EnvArgumentError("side applies to the quarter car only")
        tr = "isotropic" if tracks is None else tracks
        if tr not in TRACKS:
            raise EnvArgumentError(f"tracks must be one of {TRACKS}, got {tracks!r}")
        width = vehicles.TRACK_WIDTH if track_width is None else _real("track_width", track_width, 0.0, 5.0, "m",
                                                                       strict_low=True)
        inertia = vehicles.ROLL_INERTIA if roll_inertia is None else _real("roll_inertia", roll_inertia, 0.0, 1e6,
                                                                           "kg m^2", strict_low=True)
        arb = [0.0 if v is None else _real(k, v, 0.0, 1e7, "N/m")
               for k, v in (("anti_roll_front", anti_roll_front), ("anti_roll_rear", anti_roll_rear))]
        veh = vehicles.full_car(half, d, d, track_width=width, roll_inertia=inertia, anti_roll_front=arb[0],
                                anti_roll_rear=arb[1])
    dist = _real("preview_distance", preview_distance, 0.0, 50.0, "m")
    if isinstance(preview_points, bool) or not isinstance(preview_points, (int, np.integer)) \
            or not 0 <= preview_points <= 500:
        raise EnvArgumentError(f"preview_points must be an integer in [0, 500], got {preview_points!r}")
    n_prev = int(preview_points) if dist > 0 else 0
    preview = tuple(dist * (k + 1) / n_prev for k in range(n_prev))
    penalty = _real("divergence_penalty", divergence_penalty, 0.0, 1e12, "")
    stops = end_stop_params(end_stops, error=EnvArgumentError)
    if not isinstance(unilateral_tyres, bool | np.bool_):
        raise EnvArgumentError(f"unilateral_tyres must be True or False, got {unilateral_tyres!r}")
    if not isinstance(computation_delay, bool | np.bool_):
        raise EnvArgumentError(f"computation_delay must be True or False, got {computation_delay!r}")
    rate = None if action_rate_limit is None else _real(
        "action_rate_limit", action_rate_limit, 0.0, 1e12, "A/s" if model == "semi-active" else "N/s", strict_low=True)
    events_t = _events(events, math.inf)
    if not isinstance(random_road, bool | np.bool_):
        raise EnvArgumentError(f"random_road must be True or False, got {random_road!r}")
    if not random_road and not events_t:
        raise EnvArgumentError("random_road=False needs events (a flat road without events is no test)")
    config = FamilyConfig(vehicle=veh, model=model, speed_low=low, speed_high=high, road=road_p, tracks=tr,
                          preview=preview, weights=_reward_weights(reward_weights, veh), force_max=fmax,
                          divergence_penalty=penalty,
                          end_stops=stops, unilateral_tyres=bool(unilateral_tyres), action_rate_limit=rate,
                          computation_delay=bool(computation_delay), events=events_t,
                          random_road=bool(random_road), randomize=_randomize(randomize, veh, model),
                          preview_error=preview_error_option(preview_error, bool(preview)))
    return dataclasses.replace(config, sensor_noise=_sensor_noise(sensor_noise, config))


def _reward_weights(value, veh: vehicles.Vehicle) -> tuple[float, ...]:
    """The reward's weights per metric: "paper" (:func:`metric_weights`) or a mapping of every one of
    the vehicle's metric names to a weight >= 0."""
    names = metric_names(veh)
    if isinstance(value, str):
        if value == "paper":
            return metric_weights(veh)
        raise EnvArgumentError(f"reward_weights must be 'paper' or a mapping of {names} to weights >= 0, "
                               f"got {value!r}")
    if not hasattr(value, "items"):
        raise EnvArgumentError(f"reward_weights must be 'paper' or a mapping, got {type(value).__name__}")
    unknown, missing = set(value) - set(names), set(names) - set(value)
    if unknown or missing:
        raise EnvArgumentError(f"reward_weights must have exactly the keys {names}; missing {sorted(missing)}, "
                               f"unknown {sorted(unknown)}")
    return tuple(_real(f"reward_weights[{k!r}]", value[k], 0.0, math.inf, "") for k in names)


def _randomize(value, veh: vehicles.Vehicle, model: str) -> Randomization | None:
    """The validated ``randomize``: None, "default" (:data:`halfcar_gym.envs.world.RANDOMIZE_DEFAULT`)
    or a mapping of its keys (payload [kg], tire_scale, damper_scale: (low, high); road_class)."""
    if value is None:
        return None
    if isinstance(value, str):
        if value != "default":
            raise EnvArgumentError(f"randomize must be None, 'default' or a mapping, got {value!r}")
        value = RANDOMIZE_DEFAULT
    if not hasattr(value, "items"):
        raise EnvArgumentError(f"randomize must be None, 'default' or a mapping, got {value!r}")
    bad = sorted(set(value) - set(RANDOMIZE_DEFAULT))
    if bad:
        raise EnvArgumentError(f"randomize: unknown keys {bad}; allowed {sorted(RANDOMIZE_DEFAULT)}")

    def pair(key, low, high, strict):
        try:
            a, b = value[key]
        except (TypeError, ValueError):
            raise EnvArgumentError(f"randomize[{key!r}] must be a pair (low, high), got {value[key]!r}") from None
        a = check_real(f"randomize[{key!r}] low", a, low, high, strict_low=strict, error=EnvArgumentError)
        b = check_real(f"randomize[{key!r}] high", b, a, high, error=EnvArgumentError)
        return a, b

    payload = pair("payload", -veh.sprung_mass, 1e5, True) if "payload" in value else None
    tire = pair("tire_scale", 0.0, 10.0, True) if "tire_scale" in value else None
    if "damper_scale" in value and model != "semi-active":
        raise EnvArgumentError("randomize['damper_scale'] applies to the MR models only")
    damper = pair("damper_scale", 0.0, 10.0, True) if "damper_scale" in value else None
    classes: tuple[str, ...] = ()
    if "road_class" in value:
        rc = value["road_class"]
        if isinstance(rc, str) or not rc:
            raise EnvArgumentError(f"randomize['road_class'] must be a non-empty list of ISO 8608 classes, got {rc!r}")
        for c in rc:
            try:
                _road(None, c)
            except EnvArgumentError as exc:
                raise EnvArgumentError(f"randomize['road_class']: {exc}") from None
        classes = tuple(str(c).upper() for c in rc)
    return Randomization(payload=payload, tire_scale=tire, damper_scale=damper, road_class=classes)


def draw_vehicle(rand: Randomization, rng: np.random.Generator, veh: vehicles.Vehicle, road: RoadParams):
    """One episode's mismatched vehicle and road, ``(vehicle, road, drawn)``, with the half car's
    draws in its order (:func:`halfcar_gym.envs.world.draw_car`): the payload [kg] added to the body
    (its inertias scaled with its mass, the centre of gravity kept), every tyre and every damper's
    force coefficients scaled, the ISO 8608 class of the road."""
    drawn: dict = {}
    corners = list(veh.corners)
    if rand.payload is not None:
        m = drawn["payload"] = float(rng.uniform(*rand.payload))
        scale = (veh.sprung_mass + m) / veh.sprung_mass
        veh = dataclasses.replace(veh, sprung_mass=veh.sprung_mass + m, pitch_inertia=veh.pitch_inertia * scale,
                                  roll_inertia=veh.roll_inertia * scale)
    if rand.tire_scale is not None:
        k = drawn["tire_scale"] = float(rng.uniform(*rand.tire_scale))
        corners = [dataclasses.replace(c, tire=c.tire * k) for c in corners]
    if rand.damper_scale is not None:
        k = drawn["damper_scale"] = float(rng.uniform(*rand.damper_scale))
        corners = [dataclasses.replace(c, damper=dataclasses.replace(
            c.damper, **{f: getattr(c.damper, f) * k for f in DAMPER_FORCE_FIELDS})) for c in corners]
    if rand.road_class:
        drawn["road_class"] = rand.road_class[int(rng.integers(len(rand.road_class)))]
        road = RoadParams.iso8608(drawn["road_class"], road.alpha_r)
    return dataclasses.replace(veh, corners=tuple(corners)), road, drawn


def sensor_noise_default(config: FamilyConfig) -> dict[str, float]:
    """``sensor_noise="default"``: the half car's assumed sensor accuracies
    (:data:`halfcar_gym.envs.world.SENSOR_NOISE_DEFAULT`) on every corner's stroke and stroke rate
    and the body rates (roll as pitch), standard deviations [SI unit of the channel]."""
    from halfcar_gym.envs.world import SENSOR_NOISE_DEFAULT as d

    out = {}
    for key in observation_keys(config):
        for prefix, std in (("stroke_rate_", d["stroke_rate_front"]), ("stroke_", d["stroke_front"])):
            if key.startswith(prefix):
                out[key] = std
                break
    out["heave_rate"] = d["heave_rate"]
    for k in ("pitch_rate", "roll_rate"):
        if k in observation_keys(config):
            out[k] = d["pitch_rate"]
    return out


def _sensor_noise(value, config: FamilyConfig) -> tuple:
    """The validated ``sensor_noise``: None (off), "default" or a mapping {observation key: std >= 0}."""
    if value is None:
        return ()
    keys = observation_keys(config)
    if isinstance(value, str):
        if value != "default":
            raise EnvArgumentError(f"sensor_noise must be None, 'default' or a mapping {{key: std}}, got {value!r}")
        value = sensor_noise_default(config)
    if not hasattr(value, "items"):
        raise EnvArgumentError(f"sensor_noise must be None, 'default' or a mapping {{key: std}}, got {value!r}")
    out = []
    for k, v in value.items():
        if k not in keys:
            raise EnvArgumentError(f"sensor_noise: {k!r} is not an observation key; the keys are {keys}")
        out.append((k, _real(f"sensor_noise[{k!r}]", v, 0.0, 1e3, "")))
    return tuple(out)


def observation_keys(config: FamilyConfig) -> list[str]:
    """The observation's entries by key, in order (see the module docstring)."""
    veh = config.vehicle
    names = [c or "corner" for c in corner_names(veh)]
    keys = [f"stroke_{c}" for c in names] + [f"stroke_rate_{c}" for c in names]
    keys += ["heave_rate", "pitch_rate", "roll_rate"][: veh.body_dofs]
    keys += [f"applied_{c}" for c in names] + ["speed"]
    tracks = ("left", "right") if veh.tracks == 2 else ("",)
    keys += [f"preview_{t}_{d:g}m" if t else f"preview_{d:g}m" for t in tracks for d in config.preview]
    return keys


def family_env_config(env) -> FamilyConfig | None:
    """The FamilyConfig of a family environment (single, wrapped or vector), None for another one."""
    for obj in (env, getattr(env, "unwrapped", None)):
        cfg = getattr(obj, "config", None)
        if isinstance(cfg, FamilyConfig):
            return cfg
    return None


class FamilyLayout:
    """Columns of a family environment's observation by key (:func:`observation_keys`), and the
    corners' velocities the semi-active laws read."""

    def __init__(self, config: FamilyConfig):
        self.config = config
        keys = observation_keys(config)
        self.index = {k: i for i, k in enumerate(keys)}
        self.size = len(keys)
        veh = config.vehicle
        names = [c or "corner" for c in corner_names(veh)]
        self._rates = [self.index[f"stroke_rate_{c}"] for c in names]
        self._body = [self.index[k] for k in ("heave_rate", "pitch_rate", "roll_rate")[: veh.body_dofs]]
        self._geometry = np.array([(1.0, c.x, c.y)[: veh.body_dofs] for c in veh.corners])

    def column(self, key: str) -> int:
        """The column of ``key``; KeyError naming the keys of this layout otherwise."""
        try:
            return self.index[key]
        except KeyError:
            raise KeyError(f"{key!r} is not in this observation; its keys are {sorted(self.index)}") from None

    def get(self, obs: np.ndarray, key: str) -> np.ndarray:
        """Column ``key`` of a batch of observations (N, size) as float64."""
        return obs[:, self.column(key)].astype(np.float64)

    def corner_rates(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, C) the body's absolute vertical velocity above each corner and (N, C) the stroke rates [m/s]."""
        body = obs[:, self._body].astype(np.float64)
        return body @ self._geometry.T, obs[:, self._rates].astype(np.float64)


def _bounds(config: FamilyConfig) -> tuple[np.ndarray, np.ndarray]:
    veh, nc = config.vehicle, len(config.vehicle.corners)
    variance = max([config.road.variance] + [RoadParams.iso8608(c).variance for c in
                                             (config.randomize.road_class if config.randomize else ())])
    r = max(1.0, math.sqrt(variance) / math.sqrt(RoadParams.iso8608("D").variance))
    if config.model == "semi-active":
        a_lo, a_hi = [0.0] * nc, [c.damper.current_max for c in veh.corners]
    else:
        a_lo, a_hi = [-config.force_max] * nc, [config.force_max] * nc
    n_prev = len(config.preview) * veh.tracks
    low = [-r] * nc + [-50.0 * r] * nc + [-10.0 * r] * veh.body_dofs + a_lo + [SPEED_LIMITS[0]] + \
        [-ELEVATION_BOUND * r] * n_prev
    high = [r] * nc + [50.0 * r] * nc + [10.0 * r] * veh.body_dofs + a_hi + [SPEED_LIMITS[1]] + \
        [ELEVATION_BOUND * r] * n_prev
    return np.array(low, dtype=np.float32), np.array(high, dtype=np.float32)


@njit(cache=True)
def _observe(rows, state, applied, speeds, params, road, i0, dt, preview, latency, obs):  # pragma: no cover
    """The observations of the cars ``rows`` (see the module docstring) into ``obs``; the preview
    samples are the road ``latency`` [s] ago (``V latency`` behind the sample's point)."""
    for n in rows:
        p = params[n]
        x = state[n]
        nb = int(p[0])
        nc = int(p[1])
        th = x[2] if nb > 1 else 0.0
        om = x[3] if nb > 1 else 0.0
        ph = x[4] if nb > 2 else 0.0
        dph = x[5] if nb > 2 else 0.0
        for j in range(nc):
            o = HEAD + j * CORNER_SIZE
            w = 2 * nb + 2 * j
            obs[n, j] = x[0] + p[o] * th + p[o + 1] * ph - x[w]
            obs[n, nc + j] = x[1] + p[o] * om + p[o + 1] * dph - x[w + 1]
        c = 2 * nc
        for k in range(nb):
            obs[n, c + k] = x[2 * k + 1]
        c += nb
        for j in range(nc):
            obs[n, c + j] = applied[n, j]
        c += nc
        obs[n, c] = speeds[n]
        c += 1
        step = 1.0 / (speeds[n] * dt)
        back = latency * speeds[n]
        for t in range(road.shape[1]):
            for q in range(preview.shape[0]):
                pos = (preview[q] - back) * step
                k = int(math.floor(pos))
                lo = road[n, t, i0 + k]
                obs[n, c] = lo + (pos - k) * (road[n, t, i0 + k + 1] - lo)
                c += 1


@njit(cache=True)
def _comfort(last, nb, wk, we, state, diverged, out):  # pragma: no cover - compiled
    """Each car's ISO 2631-1 channels of the step: its body accelerations at the step's end
    (``last[:, :nb]``: heave, pitch, roll) through the Wk (heave) and We (pitch, roll) filters,
    states carried in ``state`` (N, n_k + (nb - 1) n_e); ``out`` (N, nb) the squared weighted samples."""
    n_k = wk.shape[0] - 1
    n_e = we.shape[0] - 1
    tmp = np.empty(max(n_k, n_e))
    for n in range(last.shape[0]):
        if diverged[n]:
            for q in range(nb):
                out[n, q] = 0.0
            continue
        y = filter_sample(wk, state[n, :n_k], last[n, 0], tmp)
        out[n, 0] = y * y
        for q in range(1, nb):
            o = n_k + (q - 1) * n_e
            y = filter_sample(we, state[n, o:o + n_e], last[n, q], tmp)
            out[n, q] = y * y


@njit(cache=True)
def _score(mean_sq, weights, diverged, penalty, terms, reward, terminated, last, nb, wk, we, cstate,
           comfort):  # pragma: no cover - compiled
    """Each car's reward terms ``weights * mean_sq`` and reward ``-sum`` (``-penalty`` if diverged),
    and its ISO 2631-1 channels (:func:`_comfort`); returns whether a car diverged."""
    _comfort(last, nb, wk, we, cstate, diverged, comfort)
    lost = False
    for n in range(mean_sq.shape[0]):
        terminated[n] = diverged[n]
        lost |= diverged[n]
        s = 0.0
        for q in range(mean_sq.shape[1]):
            terms[n, q] = 0.0 if diverged[n] else weights[q] * mean_sq[n, q]
            s += terms[n, q]
        reward[n] = -penalty if diverged[n] else -s
    return lost


@njit(cache=True)
def _step_outputs(mean_sq, weights, diverged, penalty, terms, reward, terminated, last, nb, wk, we, cstate, comfort,
                  state, applied, speeds, params, road, i0, dt, preview, latency, obs):  # pragma: no cover
    """A step's rewards, comfort channels (:func:`_score`) and observations (:func:`_observe`) in one
    call; a diverged car keeps its last observation.  Returns whether a car diverged."""
    lost = _score(mean_sq, weights, diverged, penalty, terms, reward, terminated, last, nb, wk, we, cstate, comfort)
    rows = np.nonzero(~diverged)[0] if lost else np.arange(diverged.shape[0])
    _observe(rows, state, applied, speeds, params, road, i0, dt, preview, latency, obs)
    return lost


@njit(cache=True)
def _map_actions(a, offset, scale, skip, applied, out, clipped):  # pragma: no cover - compiled
    """Normalised actions (N, C) -> ``offset + scale * clip(a, -1, 1)`` (cars ``skip``: kept as applied);
    False, writing nothing, if an entry is not finite."""
    n, nc = a.shape
    for i in range(n):
        for k in range(nc):
            if not math.isfinite(a[i, k]):
                return False
    for i in range(n):
        clipped[i] = False
        for k in range(nc):
            v = min(max(a[i, k], -1.0), 1.0)
            clipped[i] |= v != a[i, k]
            out[i, k] = applied[i, k] if skip[i] else offset[k] + scale[k] * v
    return True


class _FamilyCore:
    """N cars of one family configuration: episode draws, actions, observations, rewards."""

    def __init__(self, config: FamilyConfig, n: int):
        self.config = config
        veh = config.vehicle
        self.n = n
        self.batch = VehicleBatch(veh, n, model=config.model, road=config.road, tracks=config.tracks,
                                  dt=config.sub_step, substeps=int(round(config.control_period / config.sub_step)),
                                  min_speed=config.speed_low, max_lookahead=max(config.preview, default=0.0),
                                  force_max=config.force_max if config.model == "active" else FORCE_MAX,
                                  end_stops=config.end_stops, unilateral_tyres=config.unilateral_tyres,
                                  events=config.events, random_road=config.random_road,
                                  max_lookbehind=0.0 if config.preview_error is None else
                                  config.preview_error.latency * config.speed_high)
        index = {k: i for i, k in enumerate(observation_keys(config))}
        self._noise_cols = np.array([index[k] for k, _ in config.sensor_noise], dtype=np.intp)
        self._noise_std = np.array([v for _, v in config.sensor_noise])
        self._rngs: list = [None] * n
        self._corner_names = [c or "corner" for c in corner_names(veh)]
        nc = len(veh.corners)
        self._delay = config.computation_delay
        self._max_change = 0.0 if config.action_rate_limit is None else config.action_rate_limit * config.control_period
        self._actuated = self._delay or self._max_change > 0.0
        self._pending, self._command = np.zeros((n, nc)), np.zeros((n, nc))
        #: each car's drawn mismatch of its episode (``randomize``; empty otherwise)
        self.drawn: list[dict] = [{} for _ in range(n)]
        # a step's info values, one row per car: the reward's terms, then the comfort channels (views)
        self.info_values = np.zeros((n, len(metric_names(veh)) + veh.body_dofs))
        # ISO 2631-1 channels: Wk on heave, We on pitch and roll, discretised at the control period
        nb = self._nb = veh.body_dofs
        self.comfort_names = ("heave_acc_wk", "pitch_acc_we", "roll_acc_we")[:nb]
        wk, we = (discretize(w, config.control_period, COMFORT_FILTER_METHOD) for w in ("Wk", "We"))
        self._wk, self._we = wk.packed(), we.packed()
        self._comfort_state = np.zeros((n, wk.A.shape[0] + (nb - 1) * we.A.shape[0]))
        self.comfort = self.info_values[:, len(metric_names(veh)):]
        self.info_names = (*metric_names(veh), *self.comfort_names)
        self.names = metric_names(veh)
        self.weights = np.array(config.weights)
        if config.model == "semi-active":
            imax = np.array([c.damper.current_max for c in veh.corners])
            self._offset, self._scale = 0.5 * imax, 0.5 * imax
        else:
            nc = len(veh.corners)
            self._offset, self._scale = np.zeros(nc), np.full(nc, config.force_max)
        self._preview = np.asarray(config.preview, dtype=np.float64)
        perr = config.preview_error
        self._latency = 0.0 if perr is None else perr.latency
        n_prev = len(config.preview)
        self._preview_cols = np.arange(len(observation_keys(config)) - n_prev * veh.tracks,
                                       len(observation_keys(config)))
        self._out_of_range = np.tile(self._preview > (math.inf if perr is None else perr.range), veh.tracks)
        self._world_obs = bool(config.sensor_noise) or perr is not None
        self._physical = np.zeros((n, len(veh.corners)))
        self._no_skip = np.zeros(n, dtype=bool)
        self._all = np.arange(n)
        self.low, self.high = _bounds(config)
        self.obs = np.zeros((n, len(self.low)), dtype=np.float32)
        self.reward = np.zeros(n)
        self.terms = self.info_values[:, :len(self.names)]
        self.terminated = np.zeros(n, dtype=bool)
        self.clipped = np.zeros(n, dtype=bool)

    def draw(self, rng: np.random.Generator) -> tuple[float, np.random.Generator]:
        """An episode's speed [m/s] and road generator from the car's generator (speed first)."""
        c = self.config
        v = c.speed_low if c.speed_high == c.speed_low else float(rng.uniform(c.speed_low, c.speed_high))
        return v, episode_road_rng(rng)

    def reset(self, rngs, mask: np.ndarray | None = None) -> None:
        rows = np.arange(self.n) if mask is None else np.flatnonzero(mask)
        speeds = self.batch.speeds.copy()
        roads = [None] * self.n
        cars, params = [None] * self.n, [None] * self.n
        rand = self.config.randomize
        for i in rows:
            speeds[i], roads[i] = self.draw(rngs[i])
            if rand is not None:
                cars[i], params[i], self.drawn[i] = draw_vehicle(rand, rngs[i], self.config.vehicle, self.config.road)
        for i in rows:
            self._rngs[i] = rngs[i]
        self._pending[rows] = 0.0
        self._command[rows] = 0.0
        self._comfort_state[rows] = 0.0
        self.comfort[rows] = 0.0
        self.batch.reset(speeds, roads, mask, cars=cars, roads=params)
        self.terminated[rows] = False
        self._observe(rows)

    def step(self, actions: np.ndarray, skip: np.ndarray | None = None) -> None:
        """One control step of every car at the normalised ``actions`` (N, C); the cars ``skip``
        (about to be reset) keep their applied actions."""
        a = np.asarray(actions, dtype=np.float64)
        b = self.batch
        if not _map_actions(a, self._offset, self._scale, self._no_skip if skip is None else skip, b.applied,
                            self._physical, self.clipped):
            raise ValueError("actions must be finite; got NaN or infinite values")
        if self._actuated:
            _actuate(self._physical, self._pending, self._command, self._delay, self._max_change)
        ms = b.step(self._physical)
        road, i0 = b.road_buffer()
        lost = _step_outputs(ms, self.weights, b.diverged, self.config.divergence_penalty, self.terms, self.reward,
                             self.terminated, b.last, self._nb, self._wk, self._we, self._comfort_state, self.comfort,
                             b.state, b.applied, b.speeds, b.car_params, road, i0, b.dt, self._preview, self._latency,
                             self.obs)
        if self._world_obs:                  # a diverged car keeps its last observation
            self._world(np.flatnonzero(~b.diverged) if lost else self._all)

    def _observe(self, rows: np.ndarray) -> None:
        b = self.batch
        road, i0 = b.road_buffer()
        _observe(rows, b.state, b.applied, b.speeds, b.car_params, road, i0, b.dt, self._preview, self._latency,
                 self.obs)
        if self._world_obs:
            self._world(rows)

    def _world(self, rows: np.ndarray) -> None:
        """The sensors as they are on the observations of ``rows``: the noise, the preview's errors."""
        if self._noise_cols.size:            # each car's noise from its own generator, in column order
            for i in rows:
                self.obs[i, self._noise_cols] += (self._noise_std * self._rngs[i].standard_normal(
                    self._noise_cols.size)).astype(np.float32)
        perr = self.config.preview_error
        if perr is not None:                 # the preview sensor as it is (after the sensor noise)
            cols = self._preview_cols
            h = self.obs[np.ix_(rows, cols)].astype(np.float64)
            if perr.resolution > 0:
                h = np.round(h / perr.resolution) * perr.resolution
            if perr.height_noise > 0:
                for r, i in enumerate(rows):
                    h[r] += perr.height_noise * self._rngs[i].standard_normal(cols.size)
            h[:, self._out_of_range] = 0.0
            self.obs[np.ix_(rows, cols)] = h.astype(np.float32)

    def info(self, i: int | None = None) -> dict[str, Any]:
        """Car ``i``'s step info, or (None) every car's as arrays: the applied actions, the flags
        ``action_clipped`` and ``diverged``, each metric's weighted mean-square term of the reward."""
        b = self.batch
        lift = {} if b.lift_off is None else {f"lift_off_{c}": b.lift_off[:, j].copy() if i is None else
                                              float(b.lift_off[i, j]) for j, c in enumerate(self._corner_names)}
        if i is None:
            return {self.config.applied_key: b.applied.copy(), "action_clipped": self.clipped.copy(),
                    "diverged": b.diverged.copy(), **dict(zip(self.names, self.terms.T.copy())),
                    **dict(zip(self.comfort_names, self.comfort.T.copy())), **lift}
        info = dict(zip(self.info_names, self.info_values[i].tolist()))
        info[self.config.applied_key] = b.applied[i].copy()
        info["action_clipped"] = bool(self.clipped[i])
        info["diverged"] = bool(b.diverged[i])
        if lift:
            info.update(lift)
        return info


class VehicleEnv(gym.Env):
    """One vehicle of the family (see the module docstring); ``kind`` "quarter" or "full"."""

    metadata = {"render_modes": [], "render_fps": int(round(1.0 / CONTROL_PERIOD))}
    kind = "quarter"
    model = "semi-active"

    def __init__(self, render_mode: str | None = None, **env_kwargs):
        if render_mode is not None:
            raise EnvArgumentError(f"render_mode must be None (the family environments do not render), "
                                   f"got {render_mode!r}")
        self.render_mode = None
        self.config = family_config(self.kind, self.model, **env_kwargs)
        self._core = _FamilyCore(self.config, 1)
        nc = len(self.config.vehicle.corners)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(nc,), dtype=np.float32)
        self.observation_space = spaces.Box(self._core.low, self._core.high, dtype=np.float32)
        self._action = np.zeros((1, nc))
        #: the metrics of the step info and the reward (:func:`~halfcar_gym.physics.vehicle_simulator.metric_names`)
        self.metric_names = self._core.names
        #: the ISO 2631-1 channels of the step info
        self.comfort_names = self._core.comfort_names
        self.reward_weights = dict(zip(self._core.names, self.config.weights))
        self._done = True

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if options:
            raise ValueError(f"reset takes no options, got {sorted(options)}")
        self._core.reset([self.np_random])
        self._done = False
        info = {self.config.applied_key: self._core.batch.applied[0].copy()}
        if self.config.randomize is not None:
            info["randomized"] = dict(self._core.drawn[0])
        return self._core.obs[0].copy(), info

    def step(self, action):
        if self._done:
            raise gym.error.ResetNeeded("call reset() before step() (the episode is over or not started)")
        if type(action) is np.ndarray and action.shape == self.action_space.shape and action.dtype.kind == "f":
            self._action[0] = action                # the common case, without a temporary array
        else:
            a = np.asarray(action, dtype=np.float64).reshape(1, -1)
            if a.shape[1] != self.action_space.shape[0]:
                raise ValueError(f"action must have shape {self.action_space.shape}, got {np.shape(action)}")
            self._action[0] = a[0]
        core = self._core
        core.step(self._action)
        terminated = bool(core.terminated[0])
        self._done = terminated
        return core.obs[0].copy(), float(core.reward[0]), terminated, False, core.info(0)

    @property
    def batch(self) -> VehicleBatch:
        """The simulator behind the environment (one car)."""
        return self._core.batch


class VehicleVectorEnv(VectorEnv):
    """N vehicles of the family advanced by one kernel call per step (autoreset NEXT_STEP, as
    ``gymnasium.vector.SyncVectorEnv``'s default: the step after a car's episode ended resets it,
    ignores its action and returns its first observation with reward 0)."""

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}
    kind = "quarter"
    model = "semi-active"

    def __init__(self, num_envs: int = 1, max_episode_steps: int | None = MAX_EPISODE_STEPS,
                 render_mode: str | None = None, **env_kwargs):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise EnvArgumentError(f"num_envs must be a positive integer, got {num_envs!r}")
        if render_mode is not None:
            raise EnvArgumentError(f"render_mode must be None, got {render_mode!r}")
        if max_episode_steps is not None and (isinstance(max_episode_steps, bool) or not isinstance(
                max_episode_steps, (int, np.integer)) or max_episode_steps < 1):
            raise EnvArgumentError(f"max_episode_steps must be None or a positive integer, got {max_episode_steps!r}")
        self.config = family_config(self.kind, self.model, **env_kwargs)
        self.num_envs = int(num_envs)
        self.max_episode_steps = max_episode_steps
        self.render_mode = None
        self._core = _FamilyCore(self.config, self.num_envs)
        nc = len(self.config.vehicle.corners)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(nc,), dtype=np.float32)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.single_observation_space = spaces.Box(self._core.low, self._core.high, dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.metric_names = self._core.names
        #: the ISO 2631-1 channels of the step info
        self.comfort_names = self._core.comfort_names
        self._rngs: list[np.random.Generator | None] = [None] * self.num_envs
        self._steps = np.zeros(self.num_envs, dtype=np.int64)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)

    @property
    def batch(self) -> VehicleBatch:
        """The simulator behind the environment (all its cars)."""
        return self._core.batch

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        """Reset every car (or those in ``options["reset_mask"]``); ``seed`` None, an int s (car i
        gets s + i) or one seed per car."""
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if options:
            raise ValueError(f"reset(options=...) takes only 'reset_mask', got {sorted(options)}")
        n = self.num_envs
        if mask is not None:
            mask = np.asarray(mask)
            if mask.shape != (n,) or mask.dtype != np.bool_ or not mask.any():
                raise ValueError(f"options['reset_mask'] must be a bool array of shape ({n},) with at least one True, "
                                 f"got {mask!r}")
            if any(r is None for r in self._rngs):
                raise gym.error.ResetNeeded("reset all cars (without reset_mask) before a partial reset")
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            super().reset(seed=int(seed))
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f"seed must be None, an int or a list of {n} seeds, got length {len(seeds)}")
        rows = np.ones(n, dtype=bool) if mask is None else mask
        for i in np.flatnonzero(rows):
            if seeds[i] is not None or self._rngs[i] is None:
                self._rngs[i], _ = seeding.np_random(seeds[i])
        self._core.reset(self._rngs, mask)
        self._steps[rows] = 0
        self._autoreset[rows] = False
        info = {self.config.applied_key: self._core.batch.applied.copy()}
        if self.config.randomize is not None:
            drawn = [dict(d) if r else None for d, r in zip(self._core.drawn, rows)]
            info["randomized"] = np.array(drawn, dtype=object)
            info["_randomized"] = rows.copy()
        return self._core.obs.copy(), info

    def step(self, actions):
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"actions must have shape {self.action_space.shape}, got {a.shape}")
        core = self._core
        done = self._autoreset
        if done.any():
            a = a.copy()
            a[done] = 0.0
        core.step(a, skip=done if done.any() else None)
        self._steps += 1
        reward = core.reward.copy()
        terminated = core.terminated.copy()
        truncated = self._steps >= self.max_episode_steps if self.max_episode_steps is not None \
            else np.zeros(self.num_envs, dtype=bool)
        if done.any():
            core.reset(self._rngs, done)
            self._steps[done] = 0
            reward[done] = 0.0
            terminated[done] = False
            truncated[done] = False
        info = core.info()
        info["action_clipped"] = info["action_clipped"] & ~done
        self._autoreset = terminated | truncated
        return core.obs.copy(), reward, terminated, truncated, info


_UNITS = {"stroke": "m", "stroke_rate": "m/s", "heave_rate": "m/s", "pitch_rate": "rad/s", "roll_rate": "rad/s",
          "speed": "m/s", "preview": "m"}


def _docstring(kind: str, model: str, name: str) -> str:
    """The environment's documentation in Gymnasium's sections, from its default configuration."""
    cfg = family_config(kind, model)
    veh = cfg.vehicle
    semi = model == "semi-active"
    nc = len(veh.corners)
    corners = ("one corner" if nc == 1 else "corners " + ", ".join(corner_names(veh)))
    actuator = "MR damper current" if semi else "actuator force"
    rows = []
    low, high = _bounds(cfg)
    for i, key in enumerate(observation_keys(cfg)):
        base = "applied" if key.startswith("applied") else "preview" if key.startswith("preview") else \
            "stroke_rate" if key.startswith("stroke_rate") else "stroke" if key.startswith("stroke") else key
        unit = ("A" if semi else "N") if base == "applied" else _UNITS[base]
        rows.append(f"    | {i} | `{key}` | {low[i]:g} | {high[i]:g} | {unit} |")
    tracks = ("The road is one track, the paper's Eq. (1)." if veh.tracks == 1 else
              "The wheels roll on two tracks of the paper's road (Eq. 1), by default isotropic (Dodds and "
              "Robson 1973, :mod:`halfcar_gym.physics.tracks`).")
    extra = (", ``side``" if kind == "quarter" else
             ", ``tracks``, ``track_width``, ``roll_inertia``, ``anti_roll_front``, ``anti_roll_rear``")
    body = ("heave" if veh.body_dofs == 1 else "heave and pitch" if veh.body_dofs == 2 else "heave, pitch and roll")
    return f"""``halfcar_gym/{name}-v0``: the {veh.name} with {'MR dampers' if semi else 'active suspensions'}.

    ## Description
    The {veh.name} of :mod:`halfcar_gym.physics.vehicles` ({body}; {corners}), each corner
    the paper's half car's: its spring, tyre and {'modified Bouc-Wen MR damper (Eqs. 8-13)' if semi else
    'passive damper with an actuator in parallel (Eqs. 21-24)'}, integrated by the compiled kernel of
    :mod:`halfcar_gym.physics.vehicle_kernel` at 10 RK4 sub-steps per 5 ms control period.  {tracks}

    ## Action Space
    ``Box(-1, 1, ({nc},), float32)``: per corner the {actuator}, mapped affinely onto
    {'[0, I_max] A' if semi else '[-F_max, F_max] N'} (clipped; a NaN action raises ValueError).

    ## Observation Space
    ``Box`` of float32 (the road bounds grow with the roughness beyond ISO 8608 class D):

    | Num | Observation | Min | Max | Unit |
    |---|---|---|---|---|
{chr(10).join(rows)}

    ## Rewards
    ``-J`` of the step: Eq. (26) over the step's mean squares of the vehicle's metrics
    (:func:`~halfcar_gym.physics.vehicle_simulator.metric_weights`: the paper's weights, an axle's
    shared by its wheels); ``info`` holds each weighted term by metric name, and the ISO 2631-1
channels (``heave_acc_wk``, ``pitch_acc_we``, ``roll_acc_we`` where the body has them: the squared
Wk / We-weighted body accelerations at the step's end, filtered from the reset, as HalfCarMR-v0's).

    ## Starting State
    At rest on the road under the wheels (the static equilibrium), currents (forces) zero; the
    speed (fixed, or drawn from ``speed_range``) and the road are drawn from the episode's seed.

    ## Episode End
    Truncated after 2000 steps (10 s); terminated, with ``info["diverged"]`` and the divergence
    penalty as reward, if the numerical solution blows up.

    ## Arguments
    See :mod:`halfcar_gym.envs.family`: ``speed`` / ``speed_range``, ``road`` / ``road_class``,
    ``preview_distance``, ``preview_points``, ``vehicle``, {'``damper``' if semi else '``force_max``'},
    ``divergence_penalty``, ``end_stops``, ``unilateral_tyres``, ``sensor_noise``, ``action_rate_limit``,
    ``computation_delay``, ``events``, ``random_road``, ``randomize``, ``preview_error``,
    ``reward_weights``{extra}.
    """


def _model_classes(kind: str, model: str, name: str):
    single = type(f"{name}Env", (VehicleEnv,), {"kind": kind, "model": model, "__doc__": _docstring(kind, model, name),
                                                "__module__": __name__})
    vector = type(f"{name}VectorEnv", (VehicleVectorEnv,), {"kind": kind, "model": model, "__doc__": (
        f"Native vector environment of ``halfcar_gym/{name}-v0``."), "__module__": __name__})
    return single, vector


QuarterCarMREnv, QuarterCarMRVectorEnv = _model_classes("quarter", "semi-active", "QuarterCarMR")
QuarterCarActiveEnv, QuarterCarActiveVectorEnv = _model_classes("quarter", "active", "QuarterCarActive")
FullCarMREnv, FullCarMRVectorEnv = _model_classes("full", "semi-active", "FullCarMR")
FullCarActiveEnv, FullCarActiveVectorEnv = _model_classes("full", "active", "FullCarActive")
