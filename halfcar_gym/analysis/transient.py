"""Transient measures of a drive over a road event (a hump, a pothole, a step), as engineers
read them off such a test.

From the response sampled every ``dt`` [s] (the eight metrics of
:mod:`halfcar_gym.physics.metrics`, e.g. the ``last`` values of every control step of
:class:`~halfcar_gym.physics.simulator.HalfCarBatch`):

* ``peak_heave_acc_wk`` [m s^-2] and ``vdv_heave_acc_wk`` [m s^-1.75]: the largest magnitude and
  the vibration dose value (ISO 2631-1 Eq. 8) of the Wk-weighted body acceleration at the centre
  of gravity (:mod:`halfcar_gym.analysis.comfort`);
* ``peak_stroke_front`` / ``_rear`` [m]: largest suspension deflection magnitudes;
* ``peak_tire_load_front`` / ``_rear`` [-]: largest dynamic tyre load ``K_t |y_w - h|`` over the
  static wheel load (1 means the wheel is about to leave the road, or carries twice its load);
* ``lift_off_time_front`` / ``_rear`` [s]: time during which the linear tyre would have to pull
  the wheel down (dynamic tension ``K_t (y_w - h)`` above the static load), i.e. the wheel
  is off the ground in a car with real tyres;
* ``settling_time`` [s]: from the moment the rear wheel leaves the event (``event_end`` [s])
  until the Wk-weighted body acceleration stays below ``settle_fraction`` (5 %) of its peak;
  NaN if it never does within the record.

The static wheel loads are ``m_s g b / (a + b) + m_uf g`` (front) and
``m_s g a / (a + b) + m_ur g`` (rear), with g = 9.80665 m s^-2 (:func:`halfcar_gym.physics.params.static_wheel_loads`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from halfcar_gym.analysis.comfort import filter_signal
from halfcar_gym.physics.metrics import METRIC_NAMES
from halfcar_gym.physics.params import GRAVITY, VehicleParams, static_wheel_loads

__all__ = ["GRAVITY", "TRANSIENT_MEASURES", "static_wheel_loads", "transient_measures"]

#: names of :func:`transient_measures`' results, in order
TRANSIENT_MEASURES: tuple[str, ...] = (
    "peak_heave_acc_wk", "vdv_heave_acc_wk", "peak_stroke_front", "peak_stroke_rear",
    "peak_tire_load_front", "peak_tire_load_rear", "lift_off_time_front", "lift_off_time_rear",
    "settling_time",
)


def transient_measures(series: Mapping[str, np.ndarray], dt: float, vehicle: VehicleParams | None = None, *,
                       event_end: float = 0.0, settle_fraction: float = 0.05) -> dict[str, float]:
    """The measures of this module's docstring from ``series`` (metric name -> samples (T,)
    every ``dt`` [s], starting at the start of the drive)."""
    vehicle = vehicle or VehicleParams()
    missing = set(METRIC_NAMES[:6]) - set(series)
    if missing:
        raise ValueError(f"series is missing {sorted(missing)}")
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive sampling step [s], got {dt!r}")
    if not 0 < settle_fraction < 1:
        raise ValueError(f"settle_fraction must lie in (0, 1), got {settle_fraction!r}")
    s = {k: np.asarray(series[k], dtype=float) for k in METRIC_NAMES[:6]}
    n = s["heave_acc"].size
    if n < 2 or any(x.shape != (n,) for x in s.values()):
        raise ValueError("series must hold one (T,) array per metric, T >= 2, all of one length")
    for k, x in s.items():
        if not np.all(np.isfinite(x)):
            raise ValueError(f"series[{k!r}] must be finite (a diverged drive has no transient measures)")
    acc = filter_signal("Wk", s["heave_acc"], dt)
    mag = np.abs(acc)
    peak = float(mag.max())
    out = {"peak_heave_acc_wk": peak, "vdv_heave_acc_wk": float(np.sum(acc ** 4) * dt) ** 0.25,
           "peak_stroke_front": float(np.abs(s["stroke_front"]).max()),
           "peak_stroke_rear": float(np.abs(s["stroke_rear"]).max())}
    for side, stiff, load in zip(("front", "rear"), (vehicle.tire_front, vehicle.tire_rear),
                                 static_wheel_loads(vehicle)):
        dyn = stiff * s[f"tire_{side}"]                 # > 0: tension, the wheel pulled towards the road
        out[f"peak_tire_load_{side}"] = float(np.abs(dyn).max() / load)
        out[f"lift_off_time_{side}"] = float(np.count_nonzero(dyn > load) * dt)
    t = np.arange(n) * dt
    above = np.flatnonzero((mag > settle_fraction * peak) | (t < event_end))
    last = above[-1] if above.size else -1
    out["settling_time"] = math.nan if last >= n - 1 else max(float(t[last + 1] - event_end), 0.0)
    return {k: out[k] for k in TRANSIENT_MEASURES}
