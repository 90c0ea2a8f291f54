"""Stationary analysis of the vehicle family against independent calculations: the half car's own
analysis, the isotropic road's analytic correlation, the independent tracks' analytic limit, and
Monte-Carlo simulation of the nonlinear vehicles."""

import math

import numpy as np
import pytest

from halfcar_gym.analysis import family as fa
from halfcar_gym.analysis.covariance import stationary_response
from halfcar_gym.analysis.linear import active_model
from halfcar_gym.analysis.linearization import equivalent_linearization
from halfcar_gym.analysis.verification import acceptance
from halfcar_gym.physics import vehicles
from halfcar_gym.physics.params import RoadParams, VehicleParams
from halfcar_gym.physics.tracks import isotropic_cross_covariance

RTOL = 1e-9


@pytest.mark.parametrize("speed, currents", [(10.0, (0.5, 1.0)), (20.0, (1.5, 0.0))])
def test_the_family_half_car_is_the_half_car_analysis(speed, currents):
    """Second implementation: the half car of corners, linearized by the family's code, against
    halfcar_gym.analysis.linearization on the half car's own model."""
    ours = fa.equivalent_linearization(vehicles.half_car(), speed, currents)
    ref = equivalent_linearization(speed, *currents)
    for k, v in ours.rms.items():
        assert v == pytest.approx(ref.rms[k], rel=RTOL), k
    assert ours.J == pytest.approx(ref.J, rel=RTOL)


def test_the_family_active_half_car_is_the_half_car_active_model():
    ours = fa.equivalent_linearization(vehicles.half_car(), 15.0, model="active")
    ref = stationary_response(active_model(15.0))
    for k, v in ours.rms.items():
        if not k.startswith("force"):              # zero actuator force: both 0
            assert v == pytest.approx(ref.rms[k], rel=RTOL), k


def test_the_full_car_on_identical_tracks_is_the_half_car():
    full = fa.equivalent_linearization(vehicles.full_car(), 12.0, (0.3, 0.3, 1.2, 1.2), tracks="identical")
    half = equivalent_linearization(12.0, 0.3, 1.2)
    assert full.J == pytest.approx(half.J, rel=RTOL)
    for k in ("heave_acc", "pitch_acc"):
        assert full.rms[k] == pytest.approx(half.rms[k], rel=RTOL)
    for side in ("left", "right"):
        assert full.rms[f"stroke_rear_{side}"] == pytest.approx(half.rms["stroke_rear"], rel=RTOL)
    assert full.rms["roll_acc"] < 1e-9 * full.rms["pitch_acc"]


def test_the_road_states_on_isotropic_tracks_have_the_isotropic_correlation():
    """The covariance's road block (with the cross term by quadrature) against the analytic
    sigma^2 exp(-alpha sqrt(d^2 + B^2)) of Dodds and Robson's road, for every pair of wheels."""
    veh = vehicles.full_car()
    res = fa.equivalent_linearization(veh, 15.0, (0.7,) * 4)
    n = res.state_covariance.shape[0]
    road0 = n - 4
    xs = [c.x for c in veh.corners]
    ys = [c.y for c in veh.corners]
    for i in range(4):
        for j in range(4):
            d = abs(xs[i] - xs[j])
            b = abs(ys[i] - ys[j])
            expected = isotropic_cross_covariance(d, b, RoadParams()) if b > 0 else \
                RoadParams().variance * math.exp(-RoadParams().alpha_r * d)
            assert res.state_covariance[road0 + i, road0 + j] == pytest.approx(float(expected), rel=1e-6)


def test_on_independent_tracks_the_linear_full_car_heaves_as_the_half_car_on_half_the_variance():
    """Analytic limit: the symmetric part (h_L + h_R) / 2 of independent tracks is the paper's road
    with variance sigma^2 / 2 and drives heave and pitch alone (the anti-symmetric part rolls)."""
    road = RoadParams()
    full = fa.equivalent_linearization(vehicles.full_car(), 10.0, model="active", tracks="independent")
    half = stationary_response(active_model(10.0, road=road.replace(variance=road.variance / 2)))
    for k in ("heave_acc", "pitch_acc"):
        assert full.rms[k] == pytest.approx(half.rms[k], rel=RTOL)
    assert full.rms["roll_acc"] > 0.1 * full.rms["pitch_acc"]


@pytest.mark.parametrize("kind", ["quarter", "full"])
@pytest.mark.parametrize("speed", [10.0, 20.0])
@pytest.mark.parametrize("current", [0.0, 1.5])
def test_linearization_against_monte_carlo(kind, speed, current):
    """EL against the nonlinear vehicle on 8 roads of 20 s (fixed seeds), within the half car's
    bands (:func:`~halfcar_gym.analysis.verification.acceptance`) plus the 95 % interval; the full
    car on isotropic tracks (both tracks' correlation)."""
    veh = vehicles.quarter_car() if kind == "quarter" else vehicles.full_car()
    cur = (current,) * len(veh.corners)
    lin = fa.equivalent_linearization(veh, speed, cur)
    assert lin.converged
    mc = fa.monte_carlo(veh, speed, cur, realizations=8, duration=20.0, transient=5.0, seed=1)
    for k, v in lin.rms.items():
        assert abs(v / mc.rms[k] - 1) < acceptance(k) + mc.ci95[k] / mc.rms[k], (k, v, mc.rms[k])


def test_bad_family_arguments_are_refused_by_name():
    with pytest.raises(ValueError, match="currents"):
        fa.family_model(vehicles.full_car(), 10.0, (0.5, 0.5))
    with pytest.raises(ValueError, match="tracks"):
        fa.family_model(vehicles.full_car(), 10.0, tracks="mirrored")
    with pytest.raises(ValueError, match="speed"):
        fa.family_model(vehicles.quarter_car(VehicleParams()), -1.0)
    with pytest.raises(ValueError, match=r"currents\[0\]"):
        fa.family_model(vehicles.quarter_car(), 10.0, (2.0,))


def test_the_family_comfort_of_the_half_car_is_the_half_car_comfort():
    ours = fa.comfort_rms(fa.equivalent_linearization(vehicles.half_car(), 14.0, (0.8, 0.2)))
    ref = equivalent_linearization(14.0, 0.8, 0.2).rms
    assert ours["heave_acc_wk"] == pytest.approx(ref["heave_acc_wk"], rel=RTOL)
    assert ours["pitch_acc_we"] == pytest.approx(ref["pitch_acc_we"], rel=RTOL)


def test_the_weighted_roll_is_the_integral_of_its_weighted_spectrum():
    """Second method for the roll channel: on independent tracks (the active car, exactly linear)
    the We-weighted roll variance is int |W_e|^2 sum_tracks |C_roll (j w - F)^-1 (D_0 + D_tw e^(-j w t_w))|^2
    Q / (2 pi) over all frequencies, summed on a dense grid; seat_total follows from ISO 2631-1's factors."""
    from halfcar_gym.analysis.comfort import weighting

    res = fa.equivalent_linearization(vehicles.full_car(), 15.0, model="active", tracks="independent")
    m = res.model
    row = m.C[m.output_names.index("roll_acc")]
    w = np.concatenate([np.linspace(0.0, 50.0, 20001)[1:], np.geomspace(50.0, 2e5, 20000)[1:]])   # [rad/s]
    tracks = fa._per_track(m)
    eye = np.eye(m.F0.shape[0])
    spectrum = np.zeros(w.size)
    for i, wi in enumerate(w):
        h = np.linalg.solve(1j * wi * eye - m.F0, np.column_stack([d0 + d1 * np.exp(-1j * wi * m.delay)
                                                                  for d0, d1 in tracks.values()]))
        spectrum[i] = np.sum(np.abs(row @ h) ** 2)
    gain = np.abs(weighting("We", w / (2 * np.pi))) ** 2
    var = 2 * np.trapezoid(gain * spectrum * m.noise_intensity / (2 * np.pi), w)
    comfort = fa.comfort_rms(res)
    assert comfort["roll_acc_we"] == pytest.approx(math.sqrt(var), rel=1e-3)
    k = fa.SEAT_FACTORS
    assert comfort["seat_total"] == pytest.approx(math.sqrt(comfort["heave_acc_wk"] ** 2 + (k["pitch"] * comfort[
        "pitch_acc_we"]) ** 2 + (k["roll"] * comfort["roll_acc_we"]) ** 2), rel=1e-12)
