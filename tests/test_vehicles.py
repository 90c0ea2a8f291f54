"""The vehicle family against the half car: equivalences exact to rounding over 10 s of driving.

The half-car kernel (:mod:`halfcar_gym.physics.kernels`) and the vehicle kernel
(:mod:`halfcar_gym.physics.vehicle_kernel`) are two implementations of the body equations; a
vehicle built from the half car's corners must move as the half car, and a half car of dynamic
index 1 (I = M a b) must split into two quarter cars (its body points above the axles decouple).
"""

import numpy as np
import pytest

from halfcar_gym.physics import kernels, vehicles
from halfcar_gym.physics import vehicle_kernel as vk
from halfcar_gym.physics.params import (
    SUB_STEP,
    EndStopParams,
    ParameterError,
    RoadParams,
    VehicleParams,
    static_wheel_loads,
)
from halfcar_gym.physics.road import ou_profile

SPEED = 20.0
STEPS = 1000          # control steps of 10 sub-steps: 10 s
SUB = 10
#: relative agreement demanded of two implementations of the same equations (rounding only)
RTOL = 1e-9


def _road(seed=0, road=None):
    hist = int(np.ceil(VehicleParams().wheelbase / (SPEED * SUB_STEP))) + 2
    row = ou_profile(np.random.default_rng(seed), hist + STEPS * SUB + 4, SPEED * SUB_STEP, road or RoadParams())
    return row, hist


def _action_range(kind, n):
    return (np.zeros(n), np.full(n, 1.5)) if kind == kernels.SEMI_ACTIVE else (np.full(n, -np.inf), np.full(n, np.inf))


def _half_car(row, hist, currents, vehicle=None, kind=kernels.SEMI_ACTIVE, stops=None, uni=False,
              stiff_step=kernels.STIFF_STEP):
    """The half-car kernel: the metrics at the end of each control step (STEPS, 8)."""
    vehicle = vehicle or VehicleParams()
    lag = vehicle.wheelbase / (SPEED * SUB_STEP)
    hc = vehicles.half_car(vehicle)
    x = vehicles.static_state(hc, [row[hist], kernels.rear_road(row, hist, lag)],
                              semi_active=kind == kernels.SEMI_ACTIVE)[None].copy()
    p = kernels.pack_params(vehicle, hc.corners[0].damper, hc.corners[1].damper, stops, uni)[None]
    cur, act, clipped = np.zeros((1, 2)), np.zeros((1, 2)), np.zeros(1, bool)
    ms, last, div = np.zeros((1, 8)), np.zeros((1, 8)), np.zeros(1, bool)
    out = np.empty((STEPS, 8))
    lo, hi = _action_range(kind, 2)
    for k in range(STEPS):
        kernels.advance(x, cur, np.asarray(currents, float)[None], lo, hi, act, clipped, p, kind, row[None],
                        hist + k * SUB, np.array([lag]), SUB, SUB_STEP, np.ones(2), ms, last, div, 100.0,
                        stiff_step, kernels.NO_LIFT_OFF)
        out[k] = last[0]
    assert not div[0]
    return out


def _vehicle(veh, rows, hist, currents, lag=None, kind=kernels.SEMI_ACTIVE, stops=None, uni=False,
             stiff_step=kernels.STIFF_STEP):
    """The vehicle kernel on ``rows`` (one per track): the metrics at the end of each control step."""
    nc = len(veh.corners)
    lag = vehicles.lags(veh, SPEED, SUB_STEP) if lag is None else np.asarray(lag, float)
    heights = [rows[c.track][hist] if g == 0 else kernels.rear_road(rows[c.track], hist, g)
               for c, g in zip(veh.corners, lag)]
    x = vehicles.static_state(veh, heights, semi_active=kind == kernels.SEMI_ACTIVE)[None].copy()
    p = vk.pack(veh, stops, uni)[None]
    nm = vk.n_metrics(veh.body_dofs, nc)
    cur, act, clipped = np.zeros((1, nc)), np.zeros((1, nc)), np.zeros(1, bool)
    ms, last, div = np.zeros((1, nm)), np.zeros((1, nm)), np.zeros(1, bool)
    road = np.ascontiguousarray(np.stack(rows)[None])
    lo, hi = _action_range(kind, nc)
    out = np.empty((STEPS, nm))
    for k in range(STEPS):
        vk.advance(x, cur, np.asarray(currents, float)[None], lo, hi, act, clipped, p, kind, road, hist + k * SUB,
                   lag[None], SUB, SUB_STEP, np.ones(nc), ms, last, div, 100.0, stiff_step, np.zeros((0, nc)))
        out[k] = last[0]
    assert not div[0]
    return out


def _close(a, b, rtol=RTOL):
    """Agreement relative to each signal's own scale over the record."""
    scale = np.max(np.abs(b), axis=0)
    assert np.all(np.max(np.abs(a - b), axis=0) <= rtol * scale), np.max(np.abs(a - b), axis=0) / scale


@pytest.mark.parametrize("kind, currents", [(kernels.SEMI_ACTIVE, (0.7, 1.2)), (kernels.ACTIVE, (150.0, -80.0))])
def test_the_half_car_of_corners_is_the_half_car(kind, currents):
    row, hist = _road()
    _close(_vehicle(vehicles.half_car(), [row], hist, currents, kind=kind), _half_car(row, hist, currents, kind=kind))


def test_the_half_car_of_corners_is_the_half_car_with_the_physical_limits():
    row, hist = _road(1, RoadParams.iso8608("E"))
    stops = EndStopParams()
    _close(_vehicle(vehicles.half_car(), [row], hist, (1.5, 0.0), stops=stops, uni=True),
           _half_car(row, hist, (1.5, 0.0), stops=stops, uni=True))


def test_the_full_car_on_identical_tracks_moves_as_the_half_car():
    """Two half cars side by side (twice the mass and pitch inertia) on one track: heave, pitch and
    every stroke as the half car's, the roll stays 0."""
    row, hist = _road(2)
    half = _half_car(row, hist, (0.4, 1.1))
    full = _vehicle(vehicles.full_car(), [row, row], hist, (0.4, 0.4, 1.1, 1.1))
    # full-car metrics: heave, pitch, roll acc; strokes FL FR RL RR; tyres; forces
    _close(full[:, 0:2], half[:, 0:2])
    for k, side in enumerate((0, 0, 1, 1)):
        for block, hb in ((3, 2), (7, 4), (11, 6)):
            _close(full[:, block + k], half[:, hb + side])
    assert np.max(np.abs(full[:, 2])) <= RTOL * np.max(np.abs(half[:, 1]))


def test_a_half_car_of_dynamic_index_one_is_two_quarter_cars():
    """With I = M a b the body points above the axles move independently: the front corner as the
    quarter car of sprung mass M b / (a + b), the rear as the one of M a / (a + b) on the road
    delayed by the wheelbase.  On the fixed-step integrator: the adaptive one splits a sub-step
    where either of the half car's dampers is stiff, each quarter car where its own one is."""
    v0 = VehicleParams()
    veh = v0.replace(pitch_inertia=v0.sprung_mass * v0.a * v0.b)
    row, hist = _road(3)
    half = _half_car(row, hist, (0.9, 0.3), vehicle=veh, stiff_step=0.0)
    lag = veh.wheelbase / (SPEED * SUB_STEP)
    for k, (side, current, g) in enumerate((("front", 0.9, 0.0), ("rear", 0.3, lag))):
        quarter = _vehicle(vehicles.quarter_car(veh, side), [row], hist, (current,), lag=[g], stiff_step=0.0)
        # quarter-car metrics: heave acc, stroke, tyre deflection, force
        for q, hq in ((1, 2 + k), (2, 4 + k), (3, 6 + k)):
            _close(quarter[:, q], half[:, hq])
        body = half[:, 0] + (veh.a if side == "front" else -veh.b) * half[:, 1]
        _close(quarter[:, 0], body, rtol=1e-8)   # a + b theta'' recombined: a few more roundings


def test_static_loads_follow_the_lever_rule_and_carry_the_weight():
    v = VehicleParams()
    assert np.allclose(vehicles.static_loads(vehicles.half_car(v)), static_wheel_loads(v), rtol=1e-12)
    full = vehicles.static_loads(vehicles.full_car(v, anti_roll_front=2e4))
    g = 9.80665
    assert np.isclose(full.sum(), (2 * v.sprung_mass + 2 * v.unsprung_mass_front + 2 * v.unsprung_mass_rear) * g,
                      rtol=1e-12)
    assert np.allclose(full[[0, 2]], full[[1, 3]], rtol=1e-12)      # left as right
    q = vehicles.static_loads(vehicles.quarter_car(v))
    assert np.isclose(q[0], (v.sprung_mass * v.b / v.wheelbase + v.unsprung_mass_front) * g, rtol=1e-12)


def test_the_anti_roll_bar_stiffens_roll_only():
    """A bar K (a spring on the axle's stroke difference) adds K w^2 per axle to the roll stiffness
    (w the track width) and nothing to heave or pitch."""
    v = VehicleParams()
    soft = vehicles.stiffness_matrix(vehicles.full_car(v))
    stiff = vehicles.stiffness_matrix(vehicles.full_car(v, anti_roll_front=2e4, anti_roll_rear=1e4))
    diff = stiff - soft
    w = vehicles.TRACK_WIDTH
    assert np.isclose(diff[2, 2], (2e4 + 1e4) * w ** 2, rtol=1e-12)
    assert np.allclose(diff[:2, :2], 0.0)


def test_the_rear_quarter_car_is_scored_with_the_rear_weights():
    from halfcar_gym.physics.metrics import PAPER_WEIGHTS
    from halfcar_gym.physics.vehicle_simulator import metric_weights

    for side in ("front", "rear"):
        w = dict(zip(("heave_acc", "stroke", "tire", "force"), metric_weights(vehicles.quarter_car(side=side))))
        assert [w[k] for k in ("stroke", "tire", "force")] == [PAPER_WEIGHTS[f"{k}_{side}"] for k in
                                                              ("stroke", "tire", "force")]


def _corner(**kw):
    return vehicles.Corner(**{"x": 0.0, "y": 0.0, "unsprung_mass": 40.0, "spring": 1e4, "damping": 0.0, "tire": 1e5,
                              **kw})


@pytest.mark.parametrize("build, match", [
    (lambda: vehicles.Vehicle("x", 3, 100.0, (_corner(x=1.0, y=0.5, anti_roll=1e4, partner=1),
                                              _corner(x=1.0, y=-0.5, track=1, anti_roll=2e4, partner=0)),
                              pitch_inertia=50.0, roll_inertia=20.0), "same stiffness"),
    (lambda: _corner(anti_roll=1e4), "partner"),
    (lambda: vehicles.Vehicle("x", 2, 100.0, (_corner(x=1.0), _corner(x=0.0), _corner(x=-1.0)),
                              pitch_inertia=50.0), "two axle positions"),
    (lambda: vehicles.Vehicle("x", 3, 100.0, (_corner(y=0.5, track=1),), pitch_inertia=5.0, roll_inertia=5.0),
     "tracks"),
    (lambda: vehicles.Vehicle("x", 4, 1.0, ()), "body_dofs"),
    (lambda: vehicles.full_car(track_width=0.0), "track_width"),
    (lambda: vehicles.full_car(anti_roll_rear=-1.0), "anti_roll_rear"),
    (lambda: vehicles.quarter_car(side="left"), "side"),
    (lambda: vehicles.Vehicle("x", 1, 100.0, (vehicles.Corner(0.5, 0, 40, 1e4, 0, 1e5),)), r"corners\[0\]\.x"),
    (lambda: vehicles.Corner(0, 0, -1.0, 1e4, 0, 1e5), "unsprung_mass"),
])
def test_bad_vehicles_are_refused_by_name(build, match):
    with pytest.raises(ParameterError, match=match):
        build()


@pytest.mark.parametrize("build", [lambda: vehicles.quarter_car(),
                                   lambda: vehicles.full_car(anti_roll_front=2e4, anti_roll_rear=1e4)])
def test_the_kernels_equations_of_motion_are_the_analysis_models(build):
    """Second method: the compiled right-hand side of the active vehicle against the linear model
    the analysis assembles from the same corners (halfcar_gym.analysis.family.family_model), at
    random states, road heights and actuator forces (the active model is linear, so they agree
    to rounding)."""
    from halfcar_gym.analysis.family import family_model

    veh = build()
    fm = family_model(veh, 10.0, model="active")
    nc, nx = len(veh.corners), 2 * (veh.body_dofs + len(veh.corners))
    p = vk.pack(veh)
    rng = np.random.default_rng(4)
    for _ in range(5):
        x = np.zeros(veh.n_states)
        x[:nx] = rng.normal(0.0, 0.02, nx)
        h, u = rng.normal(0.0, 0.01, nc), rng.normal(0.0, 300.0, nc)
        dx = np.zeros(veh.n_states)
        vk.rhs(x, h, p, kernels.ACTIVE, u, dx)
        lin = fm.F0[:nx] @ np.r_[x[:nx], h] + fm.G[:nx] @ u
        np.testing.assert_allclose(dx[:nx], lin, rtol=1e-10, atol=1e-10 * np.abs(lin).max())
