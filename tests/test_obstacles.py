"""Road events and recorded profiles: shapes against their formulas, placement on the road
(front wheel at its distance, rear a wheelbase later) and the car's quasi-static limit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from halfcar_gym.physics.obstacles import (
    EventRoad,
    Pothole,
    RecordedProfile,
    SineSweep,
    SpeedHump,
    Step,
    make_event,
)
from halfcar_gym.physics.params import ParameterError, VehicleParams
from halfcar_gym.physics.simulator import HalfCarBatch, static_equilibrium


def test_hump_and_pothole_shapes():
    hump = SpeedHump(at=10.0, height=0.08, length=4.0)
    x = np.linspace(0.0, 20.0, 200001)
    h = hump(x)
    assert h.max() == pytest.approx(0.08, rel=1e-9) and x[np.argmax(h)] == pytest.approx(12.0, abs=1e-3)
    assert np.all(h[(x < 10.0) | (x > 14.0)] == 0.0)
    # area of the raised cosine: H L / 2
    assert np.trapezoid(h, x) == pytest.approx(0.08 * 4.0 / 2, rel=1e-6)
    hole = Pothole(at=3.0, depth=0.05, length=0.6)
    assert hole(3.3) == pytest.approx(-0.05) and hole(2.9) == 0.0 and hole(3.7) == 0.0


def test_step_and_sweep():
    step = Step(at=5.0, height=-0.03, length=2.0)
    assert step(4.99) == 0.0 and step(5.0) == -0.03 and step(6.99) == -0.03 and step(7.0) == 0.0
    sweep = SineSweep(at=0.0, amplitude=0.01, length=100.0, n_start=0.1, n_end=1.0)
    x = np.linspace(0.0, 100.0, 1_000_001)
    h = sweep(x)
    assert np.abs(h).max() == pytest.approx(0.01, rel=1e-4)
    # zero crossings: twice the cycles, the integral of the spatial frequency (0.1 + 1.0)/2 * 100 = 55
    crossings = np.count_nonzero(np.diff(np.signbit(h[1:-1])))
    assert abs(crossings - 2 * 55) <= 2


def test_recorded_profile_from_csv_and_errors(tmp_path):
    dist = np.arange(6) * 0.5
    elev = np.array([0.0, 0.01, 0.03, 0.02, 0.0, -0.01])
    f = tmp_path / "p.csv"
    f.write_text("distance,elevation\n" + "".join(f"{d},{e}\n" for d, e in zip(dist, elev)))
    prof = RecordedProfile.from_file(f, at=2.0)
    assert prof.spacing == 0.5 and prof.end == pytest.approx(4.5)
    assert np.allclose(prof(2.0 + dist), elev)
    assert prof(2.25) == pytest.approx(0.005) and prof(1.9) == 0.0 and prof(4.6) == 0.0
    bad = tmp_path / "nan.csv"
    bad.write_text("0.0\n0.01\nnan\n")
    with pytest.raises(ParameterError, match="sample 2"):
        RecordedProfile.from_file(bad, spacing=0.1)
    with pytest.raises(ParameterError, match="spacing"):
        RecordedProfile.from_file(tmp_path / "nan.csv")
    np.save(tmp_path / "p.npy", elev)
    assert np.allclose(RecordedProfile.from_file(tmp_path / "p.npy", spacing=0.5)(dist), elev)


@pytest.mark.parametrize("spec, field", [({"kind": "hump", "height": 0.5}, "hump height"),
                                         ({"kind": "pothole", "depth": -0.01}, "pothole depth"),
                                         ({"kind": "volcano"}, "event kind"),
                                         ({"kind": "hump", "heigth": 0.05}, "hump")])
def test_bad_events_name_the_field(spec, field):
    with pytest.raises(ParameterError, match=field):
        make_event(spec)


def test_event_road_places_sample_origin_at_distance_zero():
    road = EventRoad(None, [SpeedHump(at=1.0, height=0.1, length=2.0)], dx=0.01, origin=50)
    road.start(np.random.default_rng(0))
    h = np.concatenate([road.take(100), road.take(300)])
    x = (np.arange(400) - 50) * 0.01
    assert np.allclose(h, SpeedHump(at=1.0, height=0.1, length=2.0)(x))


def test_wheels_meet_the_hump_at_their_distances():
    """On a flat road with one hump the front wheel's road height is the hump at V t, the
    rear's the hump at V t - (a + b): the delay of Eq. (3)."""
    v = VehicleParams()
    speed, hump = 5.0, SpeedHump(at=2.0, height=0.05, length=3.7)
    car = HalfCarBatch(1, events=[hump], random_road=False)
    car.reset(speed, [np.random.default_rng(0)])
    got, want = [], []
    for _ in range(600):
        car.step(np.zeros((1, 2)))
        t = car.time[0]
        got.append(car.wheel_road(0))
        want.append((hump(speed * t), hump(speed * t - v.wheelbase)))
    got, want = np.array(got), np.array(want, dtype=float)
    assert np.abs(got[:, 0] - want[:, 0]).max() < 1e-15          # the front wheel sits on grid points
    # the rear wheel reads between grid points, linearly: error <= max|h''| dx^2 / 8
    dx = speed * car.dt
    bound = 0.5 * hump.height * (2 * math.pi / hump.length) ** 2 * dx ** 2 / 8
    assert np.abs(got[:, 1] - want[:, 1]).max() <= bound * (1 + 1e-6)
    assert got[:, 1].max() > 0.999 * hump.height


def test_slow_long_hump_is_quasi_static():
    """A hump 40 m long at 2 m/s (0.05 Hz, twenty times below the body modes) moves the car
    through its static equilibria (``static_equilibrium`` on the wheels' road heights)."""
    v = VehicleParams()
    car = HalfCarBatch(1, events=[SpeedHump(at=1.0, height=0.05, length=40.0)], random_road=False)
    car.reset(2.0, [np.random.default_rng(0)])
    k2 = car.damper_front.k2, car.damper_rear.k2
    worst, peak = 0.0, 0.0
    for _ in range(2200):
        car.step(np.full((1, 2), 1.5))
        hf, hr = car.wheel_road(0)
        q = static_equilibrium(v, k2[0], k2[1], hf, hr)
        worst = max(worst, abs(car.state[0, 0] - q[0]))
        peak = max(peak, abs(q[0]))
    assert peak > 0.045
    assert worst < 0.03 * peak, (worst, peak)


def test_flat_road_without_events_is_refused():
    with pytest.raises(ParameterError, match="random_road=False needs events"):
        HalfCarBatch(1, random_road=False)
    assert math.isfinite(SpeedHump().end)


def test_env_previews_the_event_it_will_meet_and_checks_its_options():
    """The env's preview reads the event on the road ahead (the sensor sees what the wheels will
    meet); the options are checked by name and pass gymnasium's checker."""
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    import halfcar_gym  # noqa: F401
    from halfcar_gym.envs.config import EnvArgumentError

    hump = SpeedHump(at=1.0)            # the documented defaults: 75 mm, 3.7 m
    env = gym.make("halfcar_gym/HalfCarMR-v0", speed=10.0, events=[{"kind": "hump", "at": 1.0}], random_road=False)
    obs, _ = env.reset(seed=3)
    layout = env.unwrapped.layout
    assert np.allclose(obs[layout.preview], hump(layout.preview_points), atol=1e-6)     # float32 observation
    with pytest.raises(EnvArgumentError, match=r"events\[0\]: .*stroke limit"):
        gym.make("halfcar_gym/HalfCarMR-v0", events=[SpeedHump(height=0.12)], stroke_limit=0.1)
    with pytest.raises(EnvArgumentError, match="random_road=False needs events"):
        gym.make("halfcar_gym/HalfCarMR-v0", random_road=False)
    check_env(gym.make("halfcar_gym/HalfCarActive-v0", events=[{"kind": "pothole", "at": 2.0}]).unwrapped)
