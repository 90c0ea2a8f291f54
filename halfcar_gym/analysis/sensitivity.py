"""Gradient of the benchmark's J with respect to the whole current history: a discrete adjoint.

The forward pass repeats the integrator of :mod:`halfcar_gym.physics.vehicle_kernel` for one
vehicle of the family (the half car, the quarter car, the full car: :mod:`halfcar_gym.physics.vehicles`)
on known road tracks: RK4 sub-steps of ``dt`` (0.5 ms by default), the currents held over each
control period of ``substeps`` sub-steps (no current lag), the right-hand side of Eqs. (4)-(13)
per corner with the modified Bouc-Wen dampers (n = 1), linear tyres, no end stops.  J is Eq. (26)
over the vehicle's metrics over the recorded window, each metric sampled at the start of every
sub-step as the kernel samples it: ``J = sum_q rho_q mean_j m_q(x_j)^2`` over the sub-steps j of
the last ``n_record`` control periods.

The right-hand side is the kernel's (:func:`halfcar_gym.physics.vehicle_kernel._rhs`, with the
dampers of :func:`halfcar_gym.physics.damper.mr_damper`); the backward pass is the exact adjoint of
those arithmetic steps (reverse-mode, hand-derived vector-Jacobian products of the right-hand side),
so the gradient is that of the discrete J, not of a continuous-time approximation.  The Bouc-Wen law
has |v| and |z|, which have no derivative at 0; here (and only here, for the optimiser) they are
smoothed as ``sqrt(v^2 + eps_v^2)`` and ``sqrt(z^2 + eps_z^2)``; with ``eps_v = eps_z = 0`` the
forward pass is the model itself.  The half car's kernel (:mod:`halfcar_gym.physics.kernels`) has
the same arithmetic, so :meth:`RoadProblem.half_car` is the half car's problem.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from halfcar_gym.physics import vehicle_kernel, vehicles
from halfcar_gym.physics.kernels import SEMI_ACTIVE
from halfcar_gym.physics.params import MRDamperParams, ParameterError, VehicleParams

__all__ = ["RoadProblem", "DEFAULT_EPS_V", "DEFAULT_EPS_Z"]

#: Smoothing of |v| in the optimiser [m s^-1]: far below the damper's typical internal rates (0.1 m/s).
DEFAULT_EPS_V = 1e-3
#: Smoothing of |z| in the optimiser [m]: far below z's saturation A / (beta + gamma) = 0.063 m.
DEFAULT_EPS_Z = 1e-5

_FAST = {"contract", "arcp", "nsz"}


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FAST)
def _damper_vjp(yb, vb, yw, vw, y1, z, k1, k2, alpha, c1, c2, ic, beta, gamma, a_bw, eps_v, eps_z,
                g_force, g_dy1, g_dz, g):
    """Pull the gradients of :func:`halfcar_gym.physics.damper.mr_damper`'s (force, dy1, dz)
    (n = 1, smoothed by eps_v, eps_z > 0) back to the inputs: its derivative, by hand.

    Returns (g_yb, g_vb, g_yw, g_vw, g_y1, g_z); adds those of alpha, C1, C2 to g[0:3].
    """
    num = k1 * (yw - y1) + c1 * vw + c2 * vb - alpha * z
    dy1 = num * ic
    v = dy1 - vw
    av = math.sqrt(v * v + eps_v * eps_v)
    az = math.sqrt(z * z + eps_z * eps_z)
    dav = v / av if av > 0.0 else 0.0
    daz = z / az if az > 0.0 else 0.0
    # force = k2 (yw - yb) + c2 (dy1 - vb)
    g_yw = k2 * g_force
    g_yb = -k2 * g_force
    g[2] += (dy1 - vb) * g_force
    g_dy1 = g_dy1 + c2 * g_force
    g_vb = -c2 * g_force
    # dz = -gamma av z - beta v az + a_bw v
    g_v = g_dz * (-gamma * dav * z - beta * az + a_bw)
    g_z = g_dz * (-gamma * av - beta * v * daz)
    g_dy1 += g_v
    g_vw = -g_v
    # dy1 = num ic, ic = 1 / (c1 + c2)
    g_num = g_dy1 * ic
    g_ic = g_dy1 * num
    g_yw += k1 * g_num
    g_y1 = -k1 * g_num
    g_vw += c1 * g_num
    g_vb += c2 * g_num
    g_z -= alpha * g_num
    g[0] -= z * g_num
    g[1] += vw * g_num - ic * ic * g_ic
    g[2] += vb * g_num - ic * ic * g_ic
    return g_yb, g_vb, g_yw, g_vw, g_y1, g_z


_VH, _VCS, _VDA = vehicle_kernel.HEAD, vehicle_kernel.CORNER_SIZE, vehicle_kernel.DAMPER_AT


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FAST)
def _rhs_vjp(x, p, cof, eps_v, eps_z, gdx, g_u, gx, gcof):
    """Add ``(d dx/dx)' gdx`` (plus the corners' force outputs' gradients g_u) to gx for the
    semi-active vehicle of :func:`halfcar_gym.physics.vehicle_kernel._rhs` (linear tyres, no end
    stops), and the gradients of each corner's (alpha, C1, C2) to gcof[3 j: 3 j + 3]."""
    nb = int(p[0])
    nc = int(p[1])
    ow = 2 * nb
    od = ow + 2 * nc
    th = x[2] if nb > 1 else 0.0
    om = x[3] if nb > 1 else 0.0
    ph = x[4] if nb > 2 else 0.0
    dph = x[5] if nb > 2 else 0.0
    g_fz = gdx[1] * p[2]
    g_mth = gdx[3] * p[3] if nb > 1 else 0.0
    g_mph = gdx[5] * p[4] if nb > 2 else 0.0
    for k in range(nb):
        gx[2 * k + 1] += gdx[2 * k]
    for j in range(nc):
        o = _VH + j * _VCS
        cx = p[o]
        cy = p[o + 1]
        imw = p[o + 2]
        zb = x[0] + cx * th + cy * ph
        vb = x[1] + cx * om + cy * dph
        yw = x[ow + 2 * j]
        vw = x[ow + 2 * j + 1]
        g_s = g_fz + cx * g_mth + cy * g_mph - imw * gdx[ow + 2 * j + 1]
        gx[ow + 2 * j + 1] += gdx[ow + 2 * j]
        gx[ow + 2 * j] += -p[o + 5] * imw * gdx[ow + 2 * j + 1]          # the tyre -K_t (y_w - h)
        arb = p[o + 7]
        g_e = -(p[o + 3] + arb) * g_s                                      # s = -K e + f - K_arb (e - e_q)
        g_zb = g_e
        g_yw = -g_e
        q = int(p[o + 8])
        if q >= 0:
            oq = _VH + q * _VCS
            g_eq = arb * g_s
            gx[0] += g_eq
            if nb > 1:
                gx[2] += p[oq] * g_eq
            if nb > 2:
                gx[4] += p[oq + 1] * g_eq
            gx[ow + 2 * q] -= g_eq
        d = o + _VDA
        c = 4 * j
        gb, gvb, gw, gvw, gy1, gz = _damper_vjp(zb, vb, yw, vw, x[od + 2 * j], x[od + 2 * j + 1], p[d], p[d + 1],
                                                cof[c], cof[c + 1], cof[c + 2], cof[c + 3], p[d + 8], p[d + 9],
                                                p[d + 10], eps_v, eps_z, g_s + g_u[j], gdx[od + 2 * j],
                                                gdx[od + 2 * j + 1], gcof[3 * j: 3 * j + 3])
        g_zb += gb
        g_yw += gw
        gx[ow + 2 * j] += g_yw
        gx[ow + 2 * j + 1] += gvw
        gx[od + 2 * j] += gy1
        gx[od + 2 * j + 1] += gz
        gx[0] += g_zb
        gx[1] += gvb
        if nb > 1:
            gx[2] += cx * g_zb
            gx[3] += cx * gvb
        if nb > 2:
            gx[4] += cy * g_zb
            gx[5] += cy * gvb


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def _objective(currents, x0, p, road, i0, lag, substeps, dt, n_transient, w, eps_v, eps_z, states, grad,
               want_grad):
    """J of a vehicle over the recorded window and, if ``want_grad``, its gradient (T, C) in ``grad``.

    currents (T, C) [A]; road (tracks, M); lag (C,) grid units; states (T * substeps, S).
    """
    n_steps, nc = currents.shape
    ns = x0.shape[0]
    nb = int(p[0])
    ow = 2 * nb
    n_tot = n_steps * substeps
    j_rec = n_transient * substeps
    scale = 1.0 / ((n_tot - j_rec) * 1.0)
    nm = nb + 3 * nc
    nl = np.empty(nc, dtype=np.int64)
    fr = np.empty(nc)
    trk = np.empty(nc, dtype=np.int64)
    for j in range(nc):
        trk[j] = int(p[_VH + j * _VCS + 9])
        if lag[j] == 0.0:
            nl[j] = -1
            fr[j] = 0.0
        else:
            nl[j] = int(math.floor(lag[j]))
            fr[j] = lag[j] - nl[j]
    half = 0.5 * dt
    sixth = dt / 6.0
    x = x0.copy()
    k1, k2, k3, k4, xs = np.empty(ns), np.empty(ns), np.empty(ns), np.empty(ns), np.empty(ns)
    h0, hm, h1, u, met = np.empty(nc), np.empty(nc), np.empty(nc), np.empty(nc), np.empty(nm)
    cof = np.zeros(4 * nc)
    total = 0.0
    for t in range(n_steps):
        vehicle_kernel._coefficients(p, SEMI_ACTIVE, currents[t], cof)
        for s in range(substeps):
            j = t * substeps + s
            for q in range(ns):
                states[j, q] = x[q]
            vehicle_kernel._heights(road, trk, nc, i0 + j, nl, fr, h0)
            vehicle_kernel._heights(road, trk, nc, i0 + j + 1, nl, fr, h1)
            for c in range(nc):
                hm[c] = 0.5 * (h0[c] + h1[c])
            vehicle_kernel._rhs(x, h0, p, SEMI_ACTIVE, cof, k1, u, eps_v, eps_z)
            if j >= j_rec:
                vehicle_kernel._metrics(x, k1, h0, u, p, met)
                for q in range(nm):
                    total += w[q] * met[q] * met[q]
            for q in range(ns):
                xs[q] = x[q] + half * k1[q]
            vehicle_kernel._rhs(xs, hm, p, SEMI_ACTIVE, cof, k2, u, eps_v, eps_z)
            for q in range(ns):
                xs[q] = x[q] + half * k2[q]
            vehicle_kernel._rhs(xs, hm, p, SEMI_ACTIVE, cof, k3, u, eps_v, eps_z)
            for q in range(ns):
                xs[q] = x[q] + dt * k3[q]
            vehicle_kernel._rhs(xs, h1, p, SEMI_ACTIVE, cof, k4, u, eps_v, eps_z)
            for q in range(ns):
                x[q] += sixth * (k1[q] + 2.0 * (k2[q] + k3[q]) + k4[q])
        for q in range(ns):
            if not abs(x[q]) < 100.0:
                return np.nan
    J = total * scale
    if not want_grad:
        return J
    lam = np.zeros(ns)
    gx, g1, g2, g3, g4, gx2 = np.empty(ns), np.empty(ns), np.empty(ns), np.empty(ns), np.empty(ns), np.empty(ns)
    x2, x3, x4 = np.empty(ns), np.empty(ns), np.empty(ns)
    gu, zero = np.zeros(nc), np.zeros(nc)
    gcof = np.zeros(3 * nc)
    for t in range(n_steps - 1, -1, -1):
        vehicle_kernel._coefficients(p, SEMI_ACTIVE, currents[t], cof)
        gcof[:] = 0.0
        for s in range(substeps - 1, -1, -1):
            j = t * substeps + s
            xj = states[j]
            vehicle_kernel._heights(road, trk, nc, i0 + j, nl, fr, h0)
            vehicle_kernel._heights(road, trk, nc, i0 + j + 1, nl, fr, h1)
            for c in range(nc):
                hm[c] = 0.5 * (h0[c] + h1[c])
            vehicle_kernel._rhs(xj, h0, p, SEMI_ACTIVE, cof, k1, u, eps_v, eps_z)
            for q in range(ns):
                x2[q] = xj[q] + half * k1[q]
            vehicle_kernel._rhs(x2, hm, p, SEMI_ACTIVE, cof, k2, met[:nc], eps_v, eps_z)
            for q in range(ns):
                x3[q] = xj[q] + half * k2[q]
            vehicle_kernel._rhs(x3, hm, p, SEMI_ACTIVE, cof, k3, met[:nc], eps_v, eps_z)
            for q in range(ns):
                x4[q] = xj[q] + dt * k3[q]
            for q in range(ns):
                gx[q] = lam[q]
                g4[q] = sixth * lam[q]
                g3[q] = 2.0 * sixth * lam[q]
                g2[q] = 2.0 * sixth * lam[q]
                g1[q] = sixth * lam[q]
            gx2[:] = 0.0
            _rhs_vjp(x4, p, cof, eps_v, eps_z, g4, zero, gx2, gcof)      # k4 = f(x + dt k3)
            for q in range(ns):
                gx[q] += gx2[q]
                g3[q] += dt * gx2[q]
            gx2[:] = 0.0
            _rhs_vjp(x3, p, cof, eps_v, eps_z, g3, zero, gx2, gcof)      # k3 = f(x + dt/2 k2)
            for q in range(ns):
                gx[q] += gx2[q]
                g2[q] += half * gx2[q]
            gx2[:] = 0.0
            _rhs_vjp(x2, p, cof, eps_v, eps_z, g2, zero, gx2, gcof)      # k2 = f(x + dt/2 k1)
            for q in range(ns):
                gx[q] += gx2[q]
                g1[q] += half * gx2[q]
            gu[:] = 0.0
            if j >= j_rec:                                                      # the running cost at x_j
                c2 = 2.0 * scale
                th = xj[2] if nb > 1 else 0.0
                ph = xj[4] if nb > 2 else 0.0
                for k in range(nb):
                    g1[2 * k + 1] += c2 * w[k] * k1[2 * k + 1]
                for c in range(nc):
                    o = _VH + c * _VCS
                    yw = xj[ow + 2 * c]
                    g_e = c2 * w[nb + c] * (xj[0] + p[o] * th + p[o + 1] * ph - yw)
                    g_t = c2 * w[nb + nc + c] * (yw - h0[c])
                    gx[0] += g_e
                    if nb > 1:
                        gx[2] += p[o] * g_e
                    if nb > 2:
                        gx[4] += p[o + 1] * g_e
                    gx[ow + 2 * c] += g_t - g_e
                    gu[c] = c2 * w[nb + 2 * nc + c] * u[c]
            _rhs_vjp(xj, p, cof, eps_v, eps_z, g1, gu, gx, gcof)         # k1 = f(x)
            for q in range(ns):
                lam[q] = gx[q]
        for c in range(nc):                          # alpha, C1, C2 are linear in the current (section 4.3)
            d = _VH + c * _VCS + _VDA
            grad[t, c] = p[d + 3] * gcof[3 * c] + p[d + 5] * gcof[3 * c + 1] + p[d + 7] * gcof[3 * c + 2]
    return J


@dataclass
class RoadProblem:
    """J of one vehicle (:class:`~halfcar_gym.physics.vehicles.Vehicle`, MR dampers) on known road
    tracks as a function of its corners' current histories, with the gradient.

    ``road`` (tracks, M) is the profile grid (spacing V dt [m]) with the foremost wheels at grid
    point ``i0 + j`` at sub-step j and wheel k ``lag[k]`` grid points behind (as
    :func:`halfcar_gym.physics.vehicle_kernel.advance` reads it); ``x0`` the state at the start
    (the vehicle kernel's order); ``n_steps`` control periods of ``substeps`` sub-steps of ``dt``
    [s], the first ``n_transient`` of them not counted in J; ``weights`` one per metric
    (:func:`~halfcar_gym.physics.vehicle_simulator.metric_weights` by default).
    """

    vehicle: vehicles.Vehicle
    road: np.ndarray
    i0: int
    lag: np.ndarray
    x0: np.ndarray
    n_steps: int
    n_transient: int
    substeps: int = 10
    dt: float = 5e-4
    weights: tuple[float, ...] | None = None
    eps_v: float = DEFAULT_EPS_V
    eps_z: float = DEFAULT_EPS_Z

    def __post_init__(self):
        from halfcar_gym.physics.vehicle_simulator import metric_weights

        for j, c in enumerate(self.vehicle.corners):
            d = c.damper
            if d.n != 1.0:
                raise ParameterError(f"corners[{j}].damper.n must be 1 for the adjoint (Eqs. 12-13 with n = 1), "
                                     f"got {d.n}")
            if d.current_time_constant != 0.0:
                raise ParameterError(f"corners[{j}].damper.current_time_constant must be 0 (no current lag) for "
                                     f"the adjoint, got {d.current_time_constant}")
        if not 0 <= self.n_transient < self.n_steps:
            raise ParameterError(f"n_transient must lie in [0, n_steps) = [0, {self.n_steps}), "
                                 f"got {self.n_transient}")
        self.n_corners = len(self.vehicle.corners)
        self.current_max = np.array([c.damper.current_max for c in self.vehicle.corners])
        self.params = vehicle_kernel.pack(self.vehicle)
        self.road = np.ascontiguousarray(np.atleast_2d(self.road), dtype=np.float64)
        self.lag = np.ascontiguousarray(self.lag, dtype=np.float64)
        if self.lag.shape != (self.n_corners,) or self.road.shape[0] != self.vehicle.tracks:
            raise ParameterError(f"lag must hold one entry per corner ({self.n_corners}) and road one row per "
                                 f"track ({self.vehicle.tracks}), got {self.lag.shape} and {self.road.shape}")
        need = self.i0 + self.n_steps * self.substeps + 1
        back = self.i0 - math.floor(float(self.lag.max())) - 1
        if self.road.shape[1] < need or back < 0:
            raise ParameterError(f"road must cover grid points {back} to {need - 1}, got {self.road.shape[1]} points")
        self.x0 = np.ascontiguousarray(self.x0, dtype=np.float64)
        if self.x0.shape != (self.vehicle.n_states,):
            raise ParameterError(f"x0 must hold the vehicle's {self.vehicle.n_states} states, got {self.x0.shape}")
        w = metric_weights(self.vehicle) if self.weights is None else self.weights
        self._w = np.asarray(w, dtype=np.float64)
        self._states = np.empty((self.n_steps * self.substeps, self.vehicle.n_states))

    @classmethod
    def half_car(cls, road, i0: int, lag: float, x0, n_steps: int, n_transient: int, *,
                 vehicle: VehicleParams | None = None, damper_front: MRDamperParams | None = None,
                 damper_rear: MRDamperParams | None = None, **kwargs) -> RoadProblem:
        """The paper's half car (:func:`halfcar_gym.physics.vehicles.half_car`) on one road grid
        ``road`` (M,), the rear wheel ``lag`` grid points behind the front, as the half-car kernel
        (:func:`halfcar_gym.physics.kernels.advance`) reads it; ``x0`` in that kernel's order
        (the same as the vehicle kernel's)."""
        veh = vehicles.half_car(vehicle, damper_front, damper_rear)
        return cls(vehicle=veh, road=np.asarray(road, dtype=np.float64)[None, :], i0=i0,
                   lag=np.array([0.0, float(lag)]), x0=x0, n_steps=n_steps, n_transient=n_transient, **kwargs)

    @property
    def n_inputs(self) -> int:
        """Currents per control period: one per corner."""
        return self.n_corners

    def _check(self, currents) -> np.ndarray:
        c = np.ascontiguousarray(np.reshape(np.asarray(currents, dtype=np.float64), (self.n_steps, self.n_inputs)))
        if not np.all(np.isfinite(c)):
            raise ValueError("currents must be finite")
        return c

    def _run(self, c, eps_v, eps_z, grad, want_grad) -> float:
        return _objective(c, self.x0, self.params, self.road, self.i0, self.lag, self.substeps, self.dt,
                          self.n_transient, self._w, eps_v, eps_z, self._states, grad, want_grad)

    def J(self, currents, *, smooth: bool = True) -> float:
        """J (Eq. 26 over the vehicle's metrics) over the recorded window for currents (n_steps, C)
        [A] (NaN if it blew up); ``smooth=False``: with the exact |v|, |z| of the model."""
        c = self._check(currents)
        ev, ez = (self.eps_v, self.eps_z) if smooth else (0.0, 0.0)
        return float(self._run(c, ev, ez, np.empty((0, self.n_inputs)), False))

    def J_and_gradient(self, currents) -> tuple[float, np.ndarray]:
        """Smoothed J and dJ/d currents (n_steps, C) [1/A]."""
        c = self._check(currents)
        grad = np.zeros((self.n_steps, self.n_inputs))
        return float(self._run(c, self.eps_v, self.eps_z, grad, True)), grad
