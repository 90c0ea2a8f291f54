"""The world a suspension is tested in: sensor noise, preview errors and model mismatch.

The environments' options ``sensor_noise``, ``preview_error`` and ``randomize`` (validated by
:func:`halfcar_gym.envs.config.build_config`) are described here: their documented defaults
(:data:`SENSOR_NOISE_DEFAULT`, :data:`PREVIEW_ERROR_DEFAULT`, :data:`RANDOMIZE_DEFAULT`) and
the per-episode draw of the mismatched car (:func:`draw_car`).  Every random number comes from
the car's episode generator (the env's ``np_random``), so a seed reproduces an episode bit for
bit.  The defaults are assumed typical values of automotive sensors and vehicles, not
measurements (docs/world.md).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from halfcar_gym.physics.params import MRDamperParams, RoadParams, VehicleParams

__all__ = ["SENSOR_NOISE_DEFAULT", "PREVIEW_ERROR_DEFAULT", "RANDOMIZE_DEFAULT", "DAMPER_FORCE_FIELDS",
           "PreviewError", "Randomization", "draw_car", "GRAVITY"]

#: Standard gravity [m/s^2] (the static sag of a payload).
GRAVITY = 9.80665

#: ``sensor_noise="default"``: standard deviation per observation key [SI unit of the channel].
#: Assumed typical values: stroke (ride-height) sensors 0.5 mm, stroke rates from them 10 mm/s,
#: body rates 10 mm/s and 0.005 rad/s (MEMS gyro, about 0.3 deg/s), MEMS accelerometers on the
#: body 0.05 m/s^2 (0.05 rad/s^2 in pitch from two of them), wheel-hub accelerometers 0.5 m/s^2.
#: Keys absent from an env's layout (observation="full") are skipped.
SENSOR_NOISE_DEFAULT = {
    "stroke_front": 5e-4, "stroke_rear": 5e-4,
    "stroke_rate_front": 0.01, "stroke_rate_rear": 0.01,
    "heave_rate": 0.01, "pitch_rate": 0.005,
    "heave_acc": 0.05, "pitch_acc": 0.05,
    "wheel_acc_front": 0.5, "wheel_acc_rear": 0.5,
}

#: ``preview_error="default"``: an assumed bumper-mounted laser/camera preview sensor: 2 mm height
#: noise, 4 m range (of the default 5 m preview), 1 mm resolution, 20 ms latency.
PREVIEW_ERROR_DEFAULT = {"height_noise": 0.002, "range": 4.0, "resolution": 0.001, "latency": 0.02}

#: ``randomize="default"``: up to 150 kg payload (two passengers and luggage), tyre stiffness
#: +-10 % (inflation pressure), damper force 0.8 to 1.1 (worn to cold), ISO 8608 classes B to D.
RANDOMIZE_DEFAULT = {"payload": (0.0, 150.0), "tire_scale": (0.9, 1.1), "damper_scale": (0.8, 1.1),
                     "road_class": ("B", "C", "D")}

#: The MR damper parameters ``damper_scale`` multiplies: the current-dependent force coefficients
#: alpha(i), C1(i), C2(i) of Eqs. (10)-(13) (both terms of each, both dampers).
DAMPER_FORCE_FIELDS = ("alpha_a", "alpha_b", "c1_a", "c1_b", "c2_a", "c2_b")


@dataclass(frozen=True)
class PreviewError:
    """The preview sensor as it is: ``height_noise`` [m] std of each sample (per step),
    ``range`` [m] beyond which a sample reads 0 (unavailable), ``resolution`` [m] quantisation
    of the height (0: none), ``latency`` [s] age of the samples (the road seen that long ago,
    i.e. shifted V * latency behind)."""

    height_noise: float = 0.0
    range: float = float("inf")
    resolution: float = 0.0
    latency: float = 0.0


@dataclass(frozen=True)
class Randomization:
    """Per-episode ranges of the mismatched car: ``payload`` [kg] added sprung mass,
    ``tire_scale`` and ``damper_scale`` factors (uniform in (low, high)), ``road_class`` ISO 8608
    classes drawn with equal chances (empty: the env's road).  None: not drawn (nominal)."""

    payload: tuple[float, float] | None = None
    tire_scale: tuple[float, float] | None = None
    damper_scale: tuple[float, float] | None = None
    road_class: tuple[str, ...] = ()


def payload_vehicle(vehicle: VehicleParams, payload: float) -> VehicleParams:
    """The car with ``payload`` [kg] added to the body: distributed like the body (same radius of
    gyration), so the pitch inertia scales with the sprung mass, I' = I (M + m) / M; its centre
    of gravity stays where it is (a and b unchanged)."""
    if payload == 0.0:
        return vehicle
    scale = (vehicle.sprung_mass + payload) / vehicle.sprung_mass
    return dataclasses.replace(vehicle, sprung_mass=vehicle.sprung_mass + payload,
                               pitch_inertia=vehicle.pitch_inertia * scale)


def draw_car(rand: Randomization, rng: np.random.Generator, vehicle: VehicleParams,
             dampers: tuple[MRDamperParams, MRDamperParams], road: RoadParams):
    """One episode's car: ``(vehicle, (front, rear), road, drawn)`` with ``drawn`` the values
    (info["randomized"]).  Draws payload, tyre scale, damper scale, road class in that order,
    each only if given, so the number of draws is fixed by the option."""
    drawn: dict = {}
    if rand.payload is not None:
        drawn["payload"] = float(rng.uniform(*rand.payload))
        vehicle = payload_vehicle(vehicle, drawn["payload"])
    if rand.tire_scale is not None:
        s = drawn["tire_scale"] = float(rng.uniform(*rand.tire_scale))
        vehicle = dataclasses.replace(vehicle, tire_front=vehicle.tire_front * s, tire_rear=vehicle.tire_rear * s)
    if rand.damper_scale is not None:
        s = drawn["damper_scale"] = float(rng.uniform(*rand.damper_scale))
        dampers = tuple(dataclasses.replace(d, **{f: getattr(d, f) * s for f in DAMPER_FORCE_FIELDS})
                        for d in dampers)
    if rand.road_class:
        drawn["road_class"] = rand.road_class[int(rng.integers(len(rand.road_class)))]
        road = RoadParams.iso8608(drawn["road_class"], road.alpha_r)
    return vehicle, dampers, road, drawn
