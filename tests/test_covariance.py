"""Stationary covariance: closed forms, frequency-domain integral (Eq. 41), limits."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import linalg

from halfcar_gym.analysis import covariance as cv
from halfcar_gym.analysis import linear
from halfcar_gym.analysis.linearization import equivalent_linearization
from halfcar_gym.physics.metrics import METRIC_NAMES, performance_index
from halfcar_gym.physics.params import RoadParams, VehicleParams


def scalar_model(a: float, q: float, tau: float) -> linear.LinearModel:
    return linear.LinearModel(F=np.array([[-a]]), G=np.zeros((1, 0)), D1=np.array([1.0]),
                              D2=np.array([1.0]), C=np.eye(1), D=np.zeros((1, 0)),
                              state_names=("x",), input_names=(), output_names=("x",),
                              speed=1.0, delay=tau, noise_intensity=q)


@pytest.mark.parametrize("tau", [0.0, 0.3, 2.0])
def test_scalar_delayed_input_closed_form(tau):
    """x' = -a x + w(t) + w(t - tau): Var x = q (1 + exp(-a tau)) / a (impulse-response integral)."""
    a, q = 1.7, 0.4
    p = cv.delayed_lyapunov(np.array([[-a]]), [1.0], [1.0], q, tau)
    assert p[0, 0] == pytest.approx(q * (1 + math.exp(-a * tau)) / a, rel=1e-12)
    pf = cv.frequency_covariance(scalar_model(a, q, tau), omega_max=1e4)
    assert pf[0, 0] == pytest.approx(q * (1 + math.exp(-a * tau)) / a, rel=1e-6)


def test_single_dof_ground_velocity_closed_form():
    """m x'' = -c (x' - u') - k (x - u), u' = white noise q: E[s^2] = q m / (2c),
    E[x'^2] = q (k / (2c) + c / (2m)) with s = x - u (solved by hand from F P + P F' + q BB' = 0)."""
    m_, c, k, q = 250.0, 1500.0, 16000.0, 0.02
    f = np.array([[0.0, 1.0], [-k / m_, -c / m_]])        # states s, x'
    b = np.array([-1.0, c / m_])
    model = linear.LinearModel(F=f, G=np.zeros((2, 0)), D1=b, D2=np.zeros(2), C=np.eye(2),
                               D=np.zeros((2, 0)), state_names=("s", "v"), input_names=(),
                               output_names=("s", "v"), speed=1.0, delay=0.5, noise_intensity=q)
    p = cv.state_covariance(model)
    assert p[0, 0] == pytest.approx(q * m_ / (2 * c), rel=1e-12)
    assert p[1, 1] == pytest.approx(q * (k / (2 * c) + c / (2 * m_)), rel=1e-12)
    assert p[0, 1] == pytest.approx(-q / 2, rel=1e-12)


@pytest.mark.parametrize("speed", [1.0, 7.0, 30.0])
def test_road_states_have_the_exponential_correlation(speed):
    """E[h_f^2] = sigma^2 and E[h_f h_r] = sigma^2 exp(-alpha_r (a + b)) at every speed."""
    road = RoadParams(alpha_r=0.3, variance=5e-4)
    veh = VehicleParams()
    for model in (linear.active_model(speed, vehicle=veh, road=road),
                  linear.semi_active_model(speed, 0.5, 1.0, linear.BoucWenCoefficients(-38, 300, -38, 300),
                                           road=road)):
        p = cv.state_covariance(model)
        i, j = model.state_index("h_f"), model.state_index("h_r")
        assert p[i, i] == pytest.approx(5e-4, rel=1e-10)
        assert p[j, j] == pytest.approx(5e-4, rel=1e-10)
        assert p[i, j] == pytest.approx(5e-4 * math.exp(-0.3 * veh.wheelbase), rel=1e-9)


def _semi(speed, cf, cr):
    return equivalent_linearization(speed, cf, cr).model


@pytest.mark.parametrize("speed", [2.0, 10.0, 25.0])
@pytest.mark.parametrize("which", ["active", "semi-0A", "semi-1.5A/0A"])
def test_lyapunov_with_delay_equals_frequency_integral(speed, which):
    """Eq. (A.13) corrected vs the integral of the Eq. (41) spectrum: within 0.5 % per metric."""
    if which == "active":
        model = linear.active_model(speed)
    elif which == "semi-0A":
        model = _semi(speed, 0.0, 0.0)
    else:
        model = _semi(speed, 1.5, 0.0)
    rms = cv.output_rms(model)
    cov_f = cv.frequency_covariance(model, epsrel=1e-6)
    for i, name in enumerate(model.output_names):
        if rms[name] == 0.0:        # the open-loop actuator force
            assert cov_f[i, i] == pytest.approx(0.0, abs=1e-30)
            continue
        assert math.sqrt(cov_f[i, i]) == pytest.approx(rms[name], rel=5e-3), name


def test_zero_delay_reduces_to_the_delay_free_lyapunov_equation():
    """t_w = 0: both wheels see w(t), D = D1 + D2, F P + P F' + Q D D' = 0 (scipy directly)."""
    model = _semi(10.0, 0.7, 0.2).replace(delay=0.0)
    p = cv.state_covariance(model)
    d = model.D1 + model.D2
    ref = linalg.solve_continuous_lyapunov(model.F, -model.noise_intensity * np.outer(d, d))
    np.testing.assert_allclose(p, ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())
    # and the frequency integral with the factor exp(-j w 0) = 1 agrees too
    cov_f = cv.frequency_covariance(model, epsrel=1e-6)
    np.testing.assert_allclose(np.diag(cov_f), np.diag(model.C @ ref @ model.C.T), rtol=1e-4)
    # the wheelbase delay does matter at this speed
    p_delay = cv.state_covariance(model.replace(delay=VehicleParams().wheelbase / 10.0))
    assert not np.allclose(p_delay, p, rtol=1e-2)


def test_responses_vanish_as_speed_goes_to_zero():
    """Q = 2 sigma^2 alpha_r V -> 0 and the road becomes quasi-static: every rms -> 0 like sqrt(V)."""
    ref = cv.output_rms(linear.active_model(10.0))
    prev = None
    for v in (1e-1, 1e-2, 1e-3, 1e-4):
        r = cv.output_rms(linear.active_model(v))
        for k in ("heave_acc", "pitch_acc", "stroke_front", "stroke_rear", "tire_front", "tire_rear",
                  "combined_front", "combined_rear"):
            if prev is not None:
                assert r[k] < 0.5 * prev[k]
        prev = r
    for k, val in prev.items():
        assert val <= 1e-2 * ref[k] + 1e-300


def test_unstable_system_raises_a_clear_error():
    m = linear.active_model(10.0)
    bad = m.closed_loop(np.zeros((2, 10)) + np.array([[0, -1e5, 0, 0, 0, 0, 0, 0, 0, 0]] * 2))
    with pytest.raises(ValueError, match="not asymptotically stable"):
        cv.state_covariance(bad)
    with pytest.raises(cv.UnstableSystemError):
        cv.frequency_covariance(bad)
    neg = linear.semi_active_model(10.0, 0.0, 0.0, linear.BoucWenCoefficients(60.0, -300.0, 60.0, -300.0))
    with pytest.raises(cv.UnstableSystemError):
        cv.stationary_response(neg)


def test_psd_integrates_to_the_variance():
    model = _semi(12.0, 0.3, 1.2)
    w = np.concatenate([[0.0], np.geomspace(1e-4, 3e5, 20001)])
    rms = cv.output_rms(model)
    for name in ("heave_acc", "pitch_acc", "stroke_rear", "force_front"):
        g = cv.response_psd(model, name, w)
        assert np.trapezoid(g, w) == pytest.approx(rms[name] ** 2, rel=2e-3), name
    two = cv.response_psd(model, ["heave_acc", "pitch_acc"], w[:50], one_sided=False)
    assert two.shape == (2, 50)
    np.testing.assert_allclose(2 * two[0], cv.response_psd(model, "heave_acc", w[:50]))


def test_stationary_response_and_index():
    model = _semi(10.0, 0.5, 0.5)
    res = cv.stationary_response(model)
    assert set(res.rms) == set(METRIC_NAMES)
    assert res.J == pytest.approx(performance_index(res.rms))
    act = cv.stationary_response(linear.active_model(10.0))
    assert math.isfinite(act.J) and "combined_front" in act.rms


@pytest.mark.parametrize("speed", [0.5, 6.0, 30.0])
def test_modal_and_bartels_stewart_solutions_agree(speed):
    """The eigendecomposition route and scipy's Schur solver with expm give the same P."""
    for model in (linear.active_model(speed), _semi(speed, 1.5, 0.5)):
        args = (model.F, model.D1, model.D2, model.noise_intensity, model.delay)
        a = cv.delayed_lyapunov(*args, method="modal")
        b = cv.delayed_lyapunov(*args, method="schur")
        np.testing.assert_allclose(a, b, rtol=1e-8, atol=1e-10 * np.abs(b).max())
        rows = model.C[:3]
        for method in ("modal", "schur"):
            proj = cv.delayed_lyapunov(*args, method=method, rows=rows)
            np.testing.assert_allclose(proj, rows @ b @ rows.T, rtol=1e-8)
    with pytest.raises(ValueError, match="method"):
        cv.delayed_lyapunov(*args, method="magic")


def _quarter_car_rms(ms, mu, k, c, kt, speed, road):
    """A 2-DOF quarter car on the OU road, written down directly from Newton's law."""
    p = road.alpha_r * speed
    f = np.zeros((5, 5))           # xs, vs, xu, vu, h
    f[0, 1] = f[2, 3] = 1.0
    f[1] = np.array([-k, -c, k, c, 0.0]) / ms
    f[3] = np.array([k, c, -k - kt, -c, kt]) / mu
    f[4, 4] = -p
    d = np.eye(5)[4]
    P = linalg.solve_continuous_lyapunov(f, -road.white_noise_intensity(speed) * np.outer(d, d))
    rows = {"stroke": [1, 0, -1, 0, 0], "tire": [0, 0, 1, 0, -1], "combined": [0, -c, 0, c, 0]}
    return {key: math.sqrt(np.array(r) @ P @ np.array(r)) for key, r in rows.items()}


@pytest.mark.parametrize("speed", [3.0, 15.0])
def test_half_car_with_unit_dynamic_index_splits_into_two_quarter_cars(speed):
    """With I = M a b the body's front and rear points move independently (no inertial
    coupling): each end is a quarter car of sprung mass M b / L (front) or M a / L (rear), and the
    wheelbase delay cannot matter for either end's own statistics."""
    base = VehicleParams()
    veh = base.replace(pitch_inertia=base.sprung_mass * base.a * base.b)
    road = RoadParams()
    r = cv.output_rms(linear.active_model(speed, vehicle=veh, road=road))
    length = veh.wheelbase
    front = _quarter_car_rms(veh.sprung_mass * veh.b / length, veh.unsprung_mass_front, veh.spring_front,
                             veh.damping_front, veh.tire_front, speed, road)
    rear = _quarter_car_rms(veh.sprung_mass * veh.a / length, veh.unsprung_mass_rear, veh.spring_rear,
                            veh.damping_rear, veh.tire_rear, speed, road)
    for key, name in (("stroke", "stroke_"), ("tire", "tire_"), ("combined", "combined_")):
        assert r[name + "front"] == pytest.approx(front[key], rel=1e-9)
        assert r[name + "rear"] == pytest.approx(rear[key], rel=1e-9)
    # the paper's car (I != M a b) is coupled: its front stroke differs from the quarter car's
    coupled = cv.output_rms(linear.active_model(speed, vehicle=base, road=road))
    assert abs(coupled["stroke_front"] / front["stroke"] - 1) > 1e-3
