"""Equivalent linearization (Eqs. 14-19, corrected): convergence, the closure itself, limits."""

from __future__ import annotations

import itertools
import math
import warnings

import numpy as np
import pytest
from scipy import linalg

from halfcar_gym.analysis import covariance as cv
from halfcar_gym.analysis import linear
from halfcar_gym.analysis.linearization import (
    LinearizationWarning,
    equivalent_coefficients,
    equivalent_linearization,
    linearization_sweep,
)
from halfcar_gym.physics import kernels
from halfcar_gym.physics.metrics import COMFORT_METRIC_NAMES, METRIC_NAMES, performance_index
from halfcar_gym.physics.params import MRDamperParams, RoadParams, VehicleParams

SPEEDS = np.geomspace(0.5, 30.0, 9)
CURRENTS = (0.0, 0.5, 1.0, 1.5)


def test_converges_within_15_iterations_on_the_whole_grid():
    worst = 0
    with warnings.catch_warnings():
        warnings.simplefilter("error", LinearizationWarning)
        for v, cf, cr in itertools.product(SPEEDS, CURRENTS, CURRENTS):
            r = equivalent_linearization(v, cf, cr)
            assert r.converged and r.residual < 1e-6
            worst = max(worst, r.iterations)
    assert worst <= 15


def test_fixed_point_holds_with_an_independent_covariance():
    """The returned C_h, K_h reproduce themselves from the frequency-domain covariance."""
    r = equivalent_linearization(8.0, 1.2, 0.3)
    fam = linear.semi_active_family(8.0, 1.2, 0.3)
    rows = np.vstack([fam.v_rows[0], np.eye(14)[fam.z_index[0]], fam.v_rows[1], np.eye(14)[fam.z_index[1]]])
    cov = cv.frequency_covariance(r.model, rows, epsrel=1e-8)
    mom = []
    for c in range(2):
        i = 2 * c
        mom.append((math.sqrt(cov[i, i]), math.sqrt(cov[i + 1, i + 1]), cov[i, i + 1]))
    again = equivalent_coefficients(mom, fam.damper_front, fam.damper_rear)
    np.testing.assert_allclose(again, r.coefficients.as_array(), rtol=1e-4)


@pytest.mark.parametrize("sv,sz,rho", [(0.05, 0.01, 0.6), (0.3, 0.05, -0.2), (0.01, 0.002, 0.95)])
def test_closure_is_the_least_squares_fit_of_the_bouc_wen_law(sv, sz, rho):
    """Eqs. (16)-(19) corrected: regress the n = 1 Bouc-Wen rate on (v, z) over Gaussian samples."""
    dp = MRDamperParams()
    rng = np.random.default_rng(5)
    cov = np.array([[sv**2, rho * sv * sz], [rho * sv * sz, sz**2]])
    v, z = rng.multivariate_normal([0, 0], cov, size=400_000).T
    rate = -dp.gamma * np.abs(v) * z - dp.beta * v * np.abs(z) + dp.a_bw * v
    coef, *_ = np.linalg.lstsq(np.column_stack([-v, -z]), rate, rcond=None)     # rate ~ -C v - K z
    mom = [(sv, sz, rho * sv * sz)] * 2
    ch, kh, _, _ = equivalent_coefficients(mom, dp, dp)
    # sampling error of the regression: a few tenths of a percent of the dominant scale
    assert coef[0] == pytest.approx(ch, abs=0.01 * dp.a_bw)
    assert coef[1] == pytest.approx(kh, rel=0.01, abs=0.01 * dp.gamma * sv)


def test_without_bouc_wen_force_the_linearization_is_the_nonlinear_model():
    """alpha = 0: the vehicle is linear and independent of z, so its rms equal the exact
    covariance of the nonlinear kernel's (exact) Jacobian, whatever C_h, K_h converge to."""
    damper = MRDamperParams(alpha_a=0.0, alpha_b=0.0)
    veh = VehicleParams()
    speed = 9.0
    r = equivalent_linearization(speed, 0.8, 0.2, damper_front=damper, damper_rear=damper)
    p = kernels.pack_params(veh, damper, damper)
    jac = np.zeros((14, 14))
    jm = np.zeros((8, 14))
    h = 1e-6
    for i in range(14):
        cols = []
        for s in (1, -1):
            z = np.zeros(14)
            z[i] = s * h
            dx = np.zeros(12)
            uf, ur = kernels.rhs(z[:12].copy(), z[12], z[13], p, kernels.SEMI_ACTIVE, 0.8, 0.2, dx)
            out = np.zeros(8)
            kernels._metrics(z[:12], dx, z[12], z[13], uf, ur, p, out)
            cols.append((dx, out))
        jac[:12, i] = (cols[0][0] - cols[1][0]) / (2 * h)
        jm[:, i] = (cols[0][1] - cols[1][1]) / (2 * h)
    # keep the vehicle and y_1 states (z is decoupled), append the road filter
    keep = [0, 1, 2, 3, 4, 5, 6, 7, 8, 10, 12, 13]
    f = jac[np.ix_(keep, keep)]
    pole = RoadParams().alpha_r * speed
    f[10, 10] = f[11, 11] = -pole
    d1 = np.zeros(12)
    d2 = np.zeros(12)
    d1[10] = d2[11] = 1.0
    q = RoadParams().white_noise_intensity(speed)
    tw = veh.wheelbase / speed
    phi_d1 = linalg.expm(f * tw) @ d1
    rhs = np.outer(d1, d1) + np.outer(d2, d2) + np.outer(phi_d1, d2) + np.outer(d2, phi_d1)
    P = linalg.solve_continuous_lyapunov(f, -q * rhs)
    c = jm[:, keep]
    exact = np.sqrt(np.diag(c @ P @ c.T))
    got = np.array([r.rms[k] for k in METRIC_NAMES])
    np.testing.assert_allclose(got, exact, rtol=1e-7)


def test_responses_vanish_as_speed_goes_to_zero():
    ref = equivalent_linearization(10.0, 0.5, 0.5).rms
    low = equivalent_linearization(1e-4, 0.5, 0.5)
    assert low.converged
    for k in METRIC_NAMES:
        assert low.rms[k] < 0.02 * ref[k]


def test_warm_started_sweep_agrees_with_cold_solves():
    speeds = np.linspace(1.0, 24.0, 12)
    warm = linearization_sweep(speeds, 1.5, 0.0)
    cold = linearization_sweep(speeds, 1.5, 0.0, warm_start=False)
    for a, b in zip(warm, cold):
        np.testing.assert_allclose(a.coefficients.as_array(), b.coefficients.as_array(), rtol=1e-5)
        assert a.rms["heave_acc"] == pytest.approx(b.rms["heave_acc"], rel=1e-6)
        assert a.iterations <= 15
    assert sum(a.iterations for a in warm) < sum(b.iterations for b in cold)


def test_not_converging_warns():
    with pytest.warns(LinearizationWarning, match="did not converge"):
        r = equivalent_linearization(10.0, 0.5, 0.5, max_iterations=3)
    assert not r.converged and r.iterations == 3 and r.residual > 1e-6


def test_result_fields():
    r = equivalent_linearization(10.0, 1.5, 1.5)
    assert set(r.rms) == set(METRIC_NAMES + COMFORT_METRIC_NAMES)
    assert r.J == pytest.approx(performance_index(r.rms))
    c = r.coefficients
    assert c.kh_front > 0 and c.kh_rear > 0 and c.ch_front < 0 and c.ch_rear < 0
    assert all(s > 0 for s in r.sigma_v + r.sigma_z) and all(-1 < x < 1 for x in r.corr_vz)
    # the MR damper force of the paper's device stays below its yield force plus the viscous part
    assert 0 < r.rms["force_front"] < 5e3


@pytest.mark.parametrize("kwargs,field", [
    ({"speed": 0.0}, "speed"), ({"speed": -2.0}, "speed"),
    ({"current_front": -0.01}, "current_front"), ({"current_rear": 1.51}, "current_rear"),
])
def test_bad_input_names_the_field_and_range(kwargs, field):
    args = {"speed": 10.0, "current_front": 0.5, "current_rear": 0.5, **kwargs}
    with pytest.raises(ValueError, match=rf"{field} must lie in [\[(]0\.0, "):
        equivalent_linearization(args["speed"], args["current_front"], args["current_rear"])


def test_flat_road_gives_zero_response():
    r = equivalent_linearization(10.0, 0.5, 0.5, road=RoadParams(variance=0.0))
    assert r.converged and all(v == 0.0 for v in r.rms.values())


def test_analyze_cli_json(capsys):
    import json

    from halfcar_gym.cli import main

    assert main(["analyze", "--speed", "5", "--speed", "12", "--current-front", "1.5",
                 "--current-rear", "0.5", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [o["speed"] for o in out] == [5.0, 12.0]
    ref = equivalent_linearization(12.0, 1.5, 0.5)
    assert set(out[1]) == {"speed", "rms", "J", "iterations"}
    assert set(out[1]["rms"]) == set(METRIC_NAMES + COMFORT_METRIC_NAMES)
    assert out[1]["J"] == pytest.approx(ref.J, rel=1e-6)
    assert out[1]["rms"]["force_rear"] == pytest.approx(ref.rms["force_rear"], rel=1e-6)
    assert all(1 <= o["iterations"] <= 15 for o in out)


def test_analyze_cli_table_and_bad_input(capsys):
    from halfcar_gym.cli import main

    assert main(["analyze", "--speed", "10"]) == 0
    text = capsys.readouterr().out
    assert all(k in text for k in METRIC_NAMES) and "iterations" in text
    assert main(["analyze", "--speed", "10", "--current-rear", "1.7"]) == 2
    assert "--current-rear must lie in [0, 1.5] A, got 1.7" in capsys.readouterr().err
