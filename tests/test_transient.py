"""Transient measures against signals whose measures are known in closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest

from halfcar_gym.analysis.comfort import weighting
from halfcar_gym.analysis.transient import GRAVITY, static_wheel_loads, transient_measures
from halfcar_gym.physics.metrics import METRIC_NAMES
from halfcar_gym.physics.params import VehicleParams

DT = 1e-3


def _series(n, **given):
    out = {k: np.zeros(n) for k in METRIC_NAMES}
    out.update(given)
    return out


def test_static_wheel_loads_carry_the_car():
    v = VehicleParams()
    front, rear = static_wheel_loads(v)
    assert front + rear == pytest.approx((v.sprung_mass + v.unsprung_mass_front + v.unsprung_mass_rear) * GRAVITY)
    # moments about the centre of gravity balance for the sprung mass
    body_front, body_rear = front - v.unsprung_mass_front * GRAVITY, rear - v.unsprung_mass_rear * GRAVITY
    assert body_front * v.a == pytest.approx(body_rear * v.b)


def test_weighted_sine_peak_and_vdv():
    """A 4 Hz sine faded in over 10 s (so the filter starts without a transient): peak
    A |Wk(4 Hz)|, VDV^4 = (A |Wk|)^4 (3/8) integral of envelope^4 (the mean of sin^4 is 3/8)."""
    f, amp, dur, ramp = 4.0, 1.2, 40.0, 10.0
    t = np.arange(int(dur / DT)) * DT
    env = np.where(t < ramp, 0.5 * (1 - np.cos(np.pi * t / ramp)), 1.0)
    m = transient_measures(_series(t.size, heave_acc=amp * env * np.sin(2 * np.pi * f * t)), DT)
    gain = abs(weighting("Wk", np.array([f]))[0])
    assert m["peak_heave_acc_wk"] == pytest.approx(amp * gain, rel=0.005)
    vdv = amp * gain * (3 / 8 * np.sum(env ** 4) * DT) ** 0.25
    assert m["vdv_heave_acc_wk"] == pytest.approx(vdv, rel=0.005)


def test_tire_load_and_lift_off_time_of_a_triangle_pulse():
    """Tyre extension rising linearly to P and back over W seconds: it exceeds the static
    deflection d = F / K_t for W (1 - d / P) seconds."""
    v = VehicleParams()
    load = static_wheel_loads(v)[0]
    d = load / v.tire_front
    peak, width = 2.0 * d, 0.2
    t = np.arange(int(1.0 / DT)) * DT
    tri = np.clip(peak * (1 - np.abs(t - 0.5) / (width / 2)), 0.0, None)
    m = transient_measures(_series(t.size, tire_front=tri), DT, v)
    assert m["peak_tire_load_front"] == pytest.approx(2.0, rel=1e-3)
    assert m["lift_off_time_front"] == pytest.approx(width * (1 - d / peak), abs=2 * DT)
    assert m["lift_off_time_rear"] == 0.0 and m["peak_tire_load_rear"] == 0.0


def test_settling_time_of_a_decaying_oscillation():
    """exp(-t/tau) sin(2 pi f t) after the event: the envelope falls to 5 % after tau ln 20."""
    tau, f, end = 0.4, 5.0, 1.0
    t = np.arange(int(6.0 / DT)) * DT
    u = np.clip(t - end, 0.0, None)
    acc = np.where(t >= end, np.exp(-u / tau) * np.sin(2 * np.pi * f * u), 0.0)
    m = transient_measures(_series(t.size, heave_acc=acc), DT, event_end=end)
    assert m["settling_time"] == pytest.approx(tau * math.log(20.0), abs=1.0 / f)


def test_bad_series_name_the_problem():
    with pytest.raises(ValueError, match="missing"):
        transient_measures({"heave_acc": np.zeros(10)}, DT)
    with pytest.raises(ValueError, match="finite"):
        transient_measures(_series(10, stroke_rear=np.full(10, np.nan)), DT)
