"""Linear models against the Jacobian of the compiled nonlinear right-hand side."""

from __future__ import annotations

import numpy as np
import pytest

from halfcar_gym.analysis import linear
from halfcar_gym.physics import kernels
from halfcar_gym.physics.metrics import METRIC_NAMES
from halfcar_gym.physics.params import MRDamperParams, VehicleParams

ROAD = (12, 13)          # road columns in the semi-active state vector


def kernel_jacobian(kind, params, cur_f, cur_r, x0=None, h=1e-6):
    """Central differences of kernels.rhs and kernels._metrics.

    Returns d(dx/dt)/d(x, h_f, h_r) (12 x 14), the metrics' Jacobian (8 x 14) and, for the
    active model, the derivatives with respect to the two actuator forces.
    """
    x0 = np.zeros(14) if x0 is None else np.asarray(x0, float)

    def f(z, u):
        dx = np.zeros(12)
        x = z[:12].copy()
        uf, ur = kernels.rhs(x, z[12], z[13], params, kind, u[0], u[1], dx)
        out = np.zeros(8)
        kernels._metrics(x, dx, z[12], z[13], uf, ur, params, out)
        return dx, out

    u0 = np.array([cur_f, cur_r], float)
    jx = np.zeros((12, 14))
    jm = np.zeros((8, 14))
    for i in range(14):
        e = np.zeros(14)
        e[i] = h
        (a, oa), (b, ob) = f(x0 + e, u0), f(x0 - e, u0)
        jx[:, i] = (a - b) / (2 * h)
        jm[:, i] = (oa - ob) / (2 * h)
    ju = np.zeros((12, 2))
    jmu = np.zeros((8, 2))
    if kind == kernels.ACTIVE:
        for i in range(2):
            du = np.zeros(2)
            du[i] = 1.0
            (a, oa), (b, ob) = f(x0, u0 + du), f(x0, u0 - du)
            ju[:, i] = (a - b) / 2
            jmu[:, i] = (oa - ob) / 2
    return jx, jm, ju, jmu


def test_active_model_is_the_kernel_jacobian():
    veh = VehicleParams()
    p = kernels.pack_params(veh, MRDamperParams(), MRDamperParams())
    rng = np.random.default_rng(1)
    x0 = np.zeros(14)
    x0[:8] = rng.normal(size=8) * 0.05
    x0[12:] = rng.normal(size=2) * 0.02
    jx, jm, ju, jmu = kernel_jacobian(kernels.ACTIVE, p, 300.0, -200.0, x0)
    m = linear.active_model(12.0, vehicle=veh)
    cols = list(range(8)) + list(ROAD)
    scale = np.abs(m.F).max()
    np.testing.assert_allclose(m.F[:8], jx[:8][:, cols], atol=1e-9 * scale)
    np.testing.assert_allclose(m.G[:8], ju[:8], atol=1e-12)
    np.testing.assert_allclose(m.C[:8], jm[:, cols], atol=1e-9 * np.abs(m.C).max())
    np.testing.assert_allclose(m.D[:8], jmu, atol=1e-12)
    assert m.output_names[:8] == METRIC_NAMES
    assert m.state_names[:8] == ("y_c", "dy_c", "theta", "dtheta", "y_f", "dy_f", "y_r", "dy_r")


def test_active_road_rows_and_delay():
    veh = VehicleParams()
    m = linear.active_model(8.0)
    pole = 0.45 * 8.0
    np.testing.assert_allclose(m.F[8:, 8:], -pole * np.eye(2))
    assert np.all(m.F[8:, :8] == 0)
    np.testing.assert_array_equal(m.D1, np.eye(10)[8])
    np.testing.assert_array_equal(m.D2, np.eye(10)[9])
    assert m.delay == pytest.approx(veh.wheelbase / 8.0)
    assert m.noise_intensity == pytest.approx(2 * 3e-4 * 0.45 * 8.0)


def test_combined_force_has_the_physical_sign():
    """combined = u - C_f (body velocity - wheel velocity) at the corner."""
    veh = VehicleParams()
    m = linear.active_model(10.0, vehicle=veh)
    rng = np.random.default_rng(2)
    x = rng.normal(size=10)
    u = np.array([120.0, -80.0])
    y = m.C @ x + m.D @ u
    vf = x[1] + veh.a * x[3] - x[5]
    vr = x[1] - veh.b * x[3] - x[7]
    assert y[m.output_index("combined_front")] == pytest.approx(u[0] - veh.damping_front * vf)
    assert y[m.output_index("combined_rear")] == pytest.approx(u[1] - veh.damping_rear * vr)


@pytest.mark.parametrize("currents", [(0.0, 0.0), (1.5, 0.4), (0.9, 1.5)])
def test_semi_active_vehicle_rows_match_nonlinear_model_without_bouc_wen_force(currents):
    """alpha = 0: z no longer feeds back, the vehicle and y_1 rows of the kernel are linear."""
    damper = MRDamperParams(alpha_a=0.0, alpha_b=0.0)
    veh = VehicleParams()
    p = kernels.pack_params(veh, damper, damper)
    rng = np.random.default_rng(3)
    x0 = rng.normal(size=14) * 0.03
    jx, jm, _, _ = kernel_jacobian(kernels.SEMI_ACTIVE, p, *currents, x0)
    coef = linear.BoucWenCoefficients(-40.0, 300.0, -35.0, 250.0)
    m = linear.semi_active_model(10.0, *currents, coef, vehicle=veh, damper_front=damper,
                                 damper_rear=damper)
    rows = list(range(8)) + [8, 10]
    scale = np.abs(m.F[rows]).max()
    np.testing.assert_allclose(m.F[rows], jx[rows], atol=1e-8 * scale)
    np.testing.assert_allclose(m.C, jm, atol=1e-8 * np.abs(m.C).max())
    # z does not enter any vehicle row or output
    assert np.all(m.F[rows][:, [9, 11]] == 0) and np.all(m.C[:, [9, 11]] == 0)


def test_semi_active_model_is_the_kernel_tangent_at_rest():
    """With alpha > 0, at x = 0 the Bouc-Wen law is dz/dt = A v: C_h = -A, K_h = 0."""
    damper = MRDamperParams()
    p = kernels.pack_params(VehicleParams(), damper, damper)
    jx, jm, _, _ = kernel_jacobian(kernels.SEMI_ACTIVE, p, 0.6, 1.1, h=1e-9)
    m = linear.semi_active_model(10.0, 0.6, 1.1)        # small-motion coefficients
    np.testing.assert_allclose(m.F[:12], jx, atol=1e-5 * np.abs(m.F).max())
    np.testing.assert_allclose(m.C, jm, atol=1e-6 * np.abs(m.C).max())


def test_semi_active_z_rows_follow_eq_14():
    coef = linear.BoucWenCoefficients(-40.0, 300.0, -35.0, 250.0)
    fam = linear.semi_active_family(10.0, 0.5, 1.0)
    m = fam.model(coef)
    for c, (ch, kh) in enumerate([(coef.ch_front, coef.kh_front), (coef.ch_rear, coef.kh_rear)]):
        iz = fam.z_index[c]
        expect = -ch * fam.v_rows[c]
        expect[iz] -= kh
        np.testing.assert_allclose(m.F[iz], expect)
        # v = dy_1 - dy_wheel: the y_1 row minus the wheel velocity
        wheel_vel = (5, 7)[c]
        np.testing.assert_allclose(fam.v_rows[c], m.F[(8, 10)[c]] - np.eye(14)[wheel_vel])


def test_statespace_export_matches_transfer_function():
    m = linear.active_model(15.0)
    ss = m.to_statespace()
    assert ss.nstates == 10 and ss.ninputs == 4 and ss.noutputs == len(m.output_names)
    w = 7.3
    resp = ss(1j * w)                                   # (outputs, inputs)
    h = np.linalg.solve(1j * w * np.eye(10) - m.F, np.column_stack([m.D1, m.D2, m.G]))
    direct = m.C @ h + np.column_stack([np.zeros((m.C.shape[0], 2)), m.D])
    np.testing.assert_allclose(resp, direct, rtol=1e-10, atol=1e-14)
    semi = linear.semi_active_model(15.0, 0.5, 0.5).to_statespace()
    assert semi.nstates == 14 and semi.ninputs == 2


def test_closed_loop_feedback():
    m = linear.active_model(10.0)
    k = np.random.default_rng(4).normal(size=(2, 10)) * 100
    cl = m.closed_loop(k)
    np.testing.assert_allclose(cl.F, m.F - m.G @ k)
    np.testing.assert_allclose(cl.C, m.C - m.D @ k)
    assert cl.G.shape == (10, 0) and cl.kind == "closed-loop"
    with pytest.raises(ValueError, match="gain must have shape"):
        m.closed_loop(np.zeros((2, 3)))


def test_static_stiffness_matches_static_equilibrium_formula():
    """Steady state of the active model under a constant road lift equals K^-1 f of the springs."""
    veh = VehicleParams()
    m = linear.active_model(10.0, vehicle=veh)
    # static: F_vehicle x + (road coupling) h = 0 with velocities 0
    h = np.array([0.01, -0.004])
    a = m.F[:8, :8]
    b = m.F[:8, 8:]
    x = np.linalg.solve(a, -b @ h)
    tf = np.array([1.0, veh.a, -1.0, 0.0])
    tr = np.array([1.0, -veh.b, 0.0, -1.0])
    k = veh.spring_front * np.outer(tf, tf) + veh.spring_rear * np.outer(tr, tr)
    k[2, 2] += veh.tire_front
    k[3, 3] += veh.tire_rear
    q = np.linalg.solve(k, [0.0, 0.0, veh.tire_front * h[0], veh.tire_rear * h[1]])
    np.testing.assert_allclose(x[[0, 2, 4, 6]], q, rtol=1e-10)
    np.testing.assert_allclose(x[[1, 3, 5, 7]], 0.0, atol=1e-14)


@pytest.mark.parametrize("speed", [0.0, -3.0, float("nan")])
def test_bad_speed_is_rejected(speed):
    with pytest.raises(ValueError, match="speed"):
        linear.active_model(speed)
    with pytest.raises(ValueError, match="speed"):
        linear.semi_active_model(speed, 0.0, 0.0)


@pytest.mark.parametrize("field,value", [("current_front", -0.1), ("current_rear", 1.6)])
def test_bad_current_is_rejected(field, value):
    kw = {"current_front": 0.5, "current_rear": 0.5, field: value}
    with pytest.raises(ValueError, match=rf"{field} must lie in \[0.0, 1.5\]"):
        linear.semi_active_model(10.0, kw["current_front"], kw["current_rear"])


def test_coefficients_roundtrip():
    c = linear.BoucWenCoefficients(-1.0, 2.0, -3.0, 4.0)
    assert linear.BoucWenCoefficients.from_array(c.as_array()) == c
    with pytest.raises(ValueError):
        linear.BoucWenCoefficients.from_array([1, 2, 3])
