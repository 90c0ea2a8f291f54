"""Compiled kernel of the vehicle family (:mod:`halfcar_gym.physics.vehicles`): any body on 1-4 corners.

The same integrator as the half car's :func:`halfcar_gym.physics.kernels.advance` (classical RK4
with the adaptive split where the MR dampers are stiff, the road linear between grid points), with
the body and the corners of :mod:`~halfcar_gym.physics.vehicles` in place of the half car's two:
the damper is :func:`halfcar_gym.physics.damper.mr_damper`, the tyre, end stops, lift-off and the
stiffness bound are the half-car kernel's own functions.

State vector of a vehicle with B body DOFs and C corners (SI units; ``B, C`` = 1, 1 quarter car;
2, 2 half car, the order of :mod:`~halfcar_gym.physics.kernels`; 3, 4 full car)::

    y_c, dy_c, [theta, dtheta, [phi, dphi]],  (y_w, dy_w) per corner,  (y_1, z) per corner

Metrics (B + 3 C, the mean squares the environments score): the body accelerations (heave
[m/s^2], pitch, roll [rad/s^2]), then per corner the stroke [m], the tyre deflection
``y_w - h`` [m] and the damper (or actuator) force on the body [N].

Roads: ``road[n, t, i]`` is car n's track t at grid point i (spacing V dt); the foremost wheels
are at point ``i0 + j`` at the start of sub-step j and wheel k reads its track ``lag[n, k]`` grid
units behind (0 for the front axle), so it meets the road its delay later.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from halfcar_gym.physics import damper, vehicles
from halfcar_gym.physics.damper import mr_damper
from halfcar_gym.physics.kernels import (
    MAX_SPLIT,
    SEMI_ACTIVE,
    _damper_rate,
    _rear_road_at,
    _road_from,
    end_stop_force,
    off_ground,
    tyre_force,
)
from halfcar_gym.physics.params import EndStopParams

__all__ = ["advance", "rhs", "pack", "n_metrics", "MAX_CORNERS", "HEAD", "CORNER_FIELDS", "CORNER_SIZE"]

_FAST = {"contract", "arcp", "nsz"}
MAX_CORNERS = 4

# The packed layout lives beside the compiled code that reads it: numba's cache is keyed on this
# file, so a layout change here recompiles the kernel.
#: header of the packed vector: body DOFs, corners, 1/M, 1/I_theta, 1/I_phi, the physical limits'
#: switches (any, end stops, unilateral tyres) and the EndStopParams fields
_STOP_FIELDS = ("bump_clearance", "bump_stiffness", "bump_cubic", "rebound_clearance", "rebound_stiffness",
                "rebound_cubic")
HEAD = 8 + len(_STOP_FIELDS)
#: a corner's block: x, y, 1/m_w, K, C, K_t, static load, K_arb, partner, track, then the damper block
CORNER_FIELDS = ("x", "y", "inv_unsprung_mass", "spring", "damping", "tire", "static_load", "anti_roll", "partner",
                 "track")
DAMPER_AT = len(CORNER_FIELDS)
CORNER_SIZE = DAMPER_AT + damper.SIZE


def pack(veh: vehicles.Vehicle, end_stops: EndStopParams | None = None, unilateral_tyres: bool = False) -> np.ndarray:
    """The vehicle as the float64 vector the kernel reads (layout :data:`HEAD`, :data:`CORNER_FIELDS`)."""
    stops = end_stops is not None
    uni = bool(unilateral_tyres)
    inv = [1.0 / veh.sprung_mass, 1.0 / veh.pitch_inertia if veh.body_dofs >= 2 else 0.0,
           1.0 / veh.roll_inertia if veh.body_dofs == 3 else 0.0]
    vals = [float(veh.body_dofs), float(len(veh.corners)), *inv, float(stops or uni), float(stops), float(uni)]
    vals += [getattr(end_stops, f) if stops else 0.0 for f in _STOP_FIELDS]
    loads = vehicles.static_loads(veh)
    for c, load in zip(veh.corners, loads):
        vals += [c.x, c.y, 1.0 / c.unsprung_mass, c.spring, c.damping, c.tire, float(load), c.anti_roll,
                 float(c.partner), float(c.track)]
        vals += [float(getattr(c.damper, f)) for f in damper.FIELDS]
    return np.asarray(vals, dtype=np.float64)


_X, _Y, _IMW, _K, _C, _KT, _LOAD, _ARB, _PARTNER, _TRACK = range(len(CORNER_FIELDS))


def n_metrics(body_dofs: int, corners: int) -> int:
    """Number of metrics of a vehicle: body accelerations, then stroke, tyre deflection, force per corner."""
    return body_dofs + 3 * corners


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FAST)
def _rhs(x, h, p, kind, cof, dx, u, eps_v, eps_z):
    """dx/dt of the vehicle at road heights ``h`` (one per corner); ``u`` receives each corner's
    damper (or actuator) force on the body [N].  ``cof`` holds per corner alpha, C1, C2,
    1/(C1 + C2) (semi-active) or the actuator force first (active); ``eps_v``, ``eps_z`` the
    damper's smoothing (0: the model)."""
    nb = int(p[0])
    nc = int(p[1])
    yc = x[0]
    vc = x[1]
    th = 0.0
    om = 0.0
    ph = 0.0
    dph = 0.0
    if nb > 1:
        th = x[2]
        om = x[3]
    if nb > 2:
        ph = x[4]
        dph = x[5]
    ow = 2 * nb
    od = ow + 2 * nc
    fz = 0.0
    mth = 0.0
    mph = 0.0
    for j in range(nc):
        o = HEAD + j * CORNER_SIZE
        cx = p[o + _X]
        cy = p[o + _Y]
        zb = yc + cx * th + cy * ph
        vb = vc + cx * om + cy * dph
        yw = x[ow + 2 * j]
        vw = x[ow + 2 * j + 1]
        e = zb - yw
        if kind == SEMI_ACTIVE:
            d = o + DAMPER_AT
            c = 4 * j
            f, dy1, dz = mr_damper(zb, vb, yw, vw, x[od + 2 * j], x[od + 2 * j + 1], p[d], p[d + 1], cof[c],
                                   cof[c + 1], cof[c + 2], cof[c + 3], p[d + 8], p[d + 9], p[d + 10], p[d + 11],
                                   eps_v, eps_z)
            s = -p[o + _K] * e + f
        else:
            f = cof[4 * j]
            dy1 = 0.0
            dz = 0.0
            s = -p[o + _K] * e - p[o + _C] * (vb - vw) + f
        q = int(p[o + _PARTNER])
        if q >= 0:                       # anti-roll bar: a spring on the difference of the strokes
            oq = HEAD + q * CORNER_SIZE
            s -= p[o + _ARB] * (e - (yc + p[oq + _X] * th + p[oq + _Y] * ph - x[ow + 2 * q]))
        if p[5] == 0.0:                  # the paper's linear tyre
            t = -p[o + _KT] * (yw - h[j])
        else:                            # end stops and / or unilateral tyres
            if p[6] != 0.0:
                s += end_stop_force(e, p[8], p[9], p[10], p[11], p[12], p[13])
            t = tyre_force(yw, h[j], p[o + _KT], p[o + _LOAD], p[7])
        fz += s
        mth += cx * s
        mph += cy * s
        dx[ow + 2 * j] = vw
        dx[ow + 2 * j + 1] = (t - s) * p[o + _IMW]
        dx[od + 2 * j] = dy1
        dx[od + 2 * j + 1] = dz
        u[j] = f
    dx[0] = vc
    dx[1] = fz * p[2]
    if nb > 1:
        dx[2] = om
        dx[3] = mth * p[3]
    if nb > 2:
        dx[4] = dph
        dx[5] = mph * p[4]


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def _rhs_call(x, h, p, kind, cof, dx, u):
    """:func:`_rhs` as a called function (the places run once per sub-step or micro-step)."""
    _rhs(x, h, p, kind, cof, dx, u, 0.0, 0.0)


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FAST)
def _metrics(x, dx, h, u, p, out):
    nb = int(p[0])
    nc = int(p[1])
    for k in range(nb):
        out[k] = dx[2 * k + 1]
    th = x[2] if nb > 1 else 0.0
    ph = x[4] if nb > 2 else 0.0
    for j in range(nc):
        o = HEAD + j * CORNER_SIZE
        yw = x[2 * nb + 2 * j]
        out[nb + j] = x[0] + p[o + _X] * th + p[o + _Y] * ph - yw
        out[nb + nc + j] = yw - h[j]
        out[nb + 2 * nc + j] = u[j]


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FAST)
def _coefficients(p, kind, cur, cof):
    """Each corner's damper coefficients at its effective current, or its actuator force."""
    for j in range(int(p[1])):
        if kind == SEMI_ACTIVE:
            cof[4 * j], cof[4 * j + 1], cof[4 * j + 2], cof[4 * j + 3] = damper.coefficients(
                p, HEAD + j * CORNER_SIZE + DAMPER_AT, cur[j])
        else:
            cof[4 * j] = cur[j]


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FAST)
def _stiff_rate(x, dx, p, kind, cof):
    """Largest eigenvalue magnitude of the MR dampers' internal dynamics [s^-1] (0: active model)."""
    if kind != SEMI_ACTIVE:
        return 0.0
    nb = int(p[0])
    nc = int(p[1])
    ow = 2 * nb
    od = ow + 2 * nc
    r = 0.0
    for j in range(nc):
        d = HEAD + j * CORNER_SIZE + DAMPER_AT
        r = max(r, _damper_rate(dx[od + 2 * j] - x[ow + 2 * j + 1], x[od + 2 * j + 1], cof[4 * j], cof[4 * j + 3],
                                p[d], p[d + 8], p[d + 9], p[d + 10], p[d + 11]))
    return r


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FAST)
def _rk4_step(xn, k1, h, h0, hm, h1, p, kind, cof, ks, xs, u):
    """One RK4 step of length h [s] from xn (in place), k1 = dx/dt at xn given; road heights at the
    step's start, middle and end per corner."""
    ns = xn.shape[0]
    half = 0.5 * h
    sixth = h / 6.0
    k2, k3, k4 = ks[0], ks[1], ks[2]
    for q in range(ns):
        xs[q] = xn[q] + half * k1[q]
    _rhs(xs, hm, p, kind, cof, k2, u, 0.0, 0.0)
    for q in range(ns):
        xs[q] = xn[q] + half * k2[q]
    _rhs(xs, hm, p, kind, cof, k3, u, 0.0, 0.0)
    for q in range(ns):
        xs[q] = xn[q] + h * k3[q]
    _rhs(xs, h1, p, kind, cof, k4, u, 0.0, 0.0)
    for q in range(ns):
        xn[q] += sixth * (k1[q] + 2.0 * (k2[q] + k3[q]) + k4[q])


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FAST)
def _heights(rd, trk, nc, i, nl, fr, out):
    """Each corner's road height with the foremost wheels at grid point i (as the half-car kernel
    reads them); ``rd`` (T, M) the car's tracks, ``trk`` each corner's track."""
    for j in range(nc):
        if nl[j] < 0:
            out[j] = rd[trk[j], i]
        else:
            out[j] = _rear_road_at(rd[trk[j]], i, nl[j], fr[j])


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def _advance_car(n, x, cur, act, params, kind, road, i0, lag, n_sub, dt, lag_coef, sumsq, last, diverged,
                 state_bound, split_per_rate, lift_off, k1, ks, xs, cof, met, u, h0, hm, h1, nl, fr, trk):
    """Car ``n`` of :func:`advance` over its ``n_sub`` sub-steps (the arrays after ``lift_off`` are scratch)."""
    if diverged[n]:
        return
    p = params[n]
    nc = int(p[1])
    nm = sumsq.shape[1]
    xn = x[n]
    rd = road[n]
    for j in range(nc):
        trk[j] = int(p[HEAD + j * CORNER_SIZE + _TRACK])
        if lag[n, j] == 0.0:
            nl[j] = -1                   # a front wheel: reads the grid point itself
            fr[j] = 0.0
        else:
            nl[j] = int(math.floor(lag[n, j]))
            fr[j] = lag[n, j] - nl[j]
    track_lift_off = lift_off.shape[0] > 0
    for s_ in range(n_sub):
        for j in range(nc):
            cur[n, j] += lag_coef[j] * (act[n, j] - cur[n, j])
        _coefficients(p, kind, cur[n], cof)
        i = i0 + s_
        _heights(rd, trk, nc, i, nl, fr, h0)
        _rhs(xn, h0, p, kind, cof, k1, u, 0.0, 0.0)
        _metrics(xn, k1, h0, u, p, met)
        for q in range(nm):
            sumsq[n, q] += met[q] * met[q]
        if track_lift_off:
            for j in range(nc):
                o = HEAD + j * CORNER_SIZE
                if off_ground(xn[2 * int(p[0]) + 2 * j], h0[j], p[o + _KT], p[o + _LOAD]):
                    lift_off[n, j] += dt
        r = _stiff_rate(xn, k1, p, kind, cof) * split_per_rate
        whole = not r > 1.0        # also NaN: the divergence check takes over
        m = 1 if whole else (MAX_SPLIT if r >= MAX_SPLIT else int(math.ceil(r)))
        h = dt if whole else dt / m
        for s in range(m):
            if whole:
                _heights(rd, trk, nc, i + 1, nl, fr, h1)
                for j in range(nc):
                    hm[j] = 0.5 * (h0[j] + h1[j])
            else:
                t0 = s / m
                tm = (s + 0.5) / m
                t1 = (s + 1.0) / m
                for j in range(nc):
                    row = rd[trk[j]]
                    if nl[j] < 0:
                        df = row[i + 1] - row[i]
                        if s > 0:
                            h0[j] = row[i] + t0 * df
                        hm[j] = row[i] + tm * df
                        h1[j] = row[i] + t1 * df
                    else:
                        ir = i - nl[j] - 1
                        if s > 0:
                            h0[j] = _road_from(row, ir, 1.0 - fr[j] + t0)
                        hm[j] = _road_from(row, ir, 1.0 - fr[j] + tm)
                        h1[j] = _road_from(row, ir, 1.0 - fr[j] + t1)
                if s > 0:
                    _rhs_call(xn, h0, p, kind, cof, k1, u)
            _rk4_step(xn, k1, h, h0, hm, h1, p, kind, cof, ks, xs, u)
    inv = 1.0 / n_sub
    for q in range(nm):
        sumsq[n, q] *= inv
    for q in range(xn.shape[0]):
        if not abs(xn[q]) < state_bound:   # also catches NaN
            diverged[n] = True
            for q2 in range(nm):
                last[n, q2] = np.nan
            return
    _heights(rd, trk, nc, i0 + n_sub, nl, fr, h0)
    _rhs_call(xn, h0, p, kind, cof, k1, u)
    _metrics(xn, k1, h0, u, p, last[n])


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def advance(x, cur, act_in, act_low, act_high, act, clipped, params, kind, road, i0, lag, n_sub, dt,
            lag_coef, mean_sq, last, diverged, state_bound, stiff_step, lift_off):
    """Integrate N vehicles of one layout over ``n_sub`` sub-steps of ``dt`` seconds, in place.

    As :func:`halfcar_gym.physics.kernels.advance`, with one action, current, lag coefficient,
    road lag (``lag`` (N, C) grid units) and lift-off time per corner (C of them): ``act_in``
    (N, C) commanded currents [A] or forces [N], clipped into ``act``; x (N, S) states;
    ``params`` (N, P) each car's :func:`halfcar_gym.physics.vehicles.pack`; ``road`` (N, T, M);
    ``mean_sq`` / ``last`` (N, B + 3 C).  Returns False, integrating nothing, on a non-finite action.
    """
    n_veh, nc = act_in.shape
    for n in range(n_veh):
        for k in range(nc):
            if not math.isfinite(act_in[n, k]):
                return False
    for n in range(n_veh):
        clipped[n] = False
        for k in range(nc):
            a = act_in[n, k]
            c = min(max(a, act_low[k]), act_high[k])
            act[n, k] = c
            if c != a:
                clipped[n] = True
    mean_sq[:] = 0.0
    split_per_rate = dt / stiff_step if stiff_step > 0.0 else 0.0
    ns = x.shape[1]
    k1, ks, xs, cof = np.empty(ns), np.empty((3, ns)), np.empty(ns), np.zeros(4 * MAX_CORNERS)
    met, u = np.empty(mean_sq.shape[1]), np.empty(MAX_CORNERS)
    h0, hm, h1 = np.empty(MAX_CORNERS), np.empty(MAX_CORNERS), np.empty(MAX_CORNERS)
    nl, fr, trk = np.empty(MAX_CORNERS, dtype=np.int64), np.empty(MAX_CORNERS), np.empty(MAX_CORNERS, dtype=np.int64)
    for n in range(n_veh):
        _advance_car(n, x, cur, act, params, kind, road, i0, lag, n_sub, dt, lag_coef, mean_sq, last, diverged,
                     state_bound, split_per_rate, lift_off, k1, ks, xs, cof, met, u, h0, hm, h1, nl, fr, trk)
    return True


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def rhs(x, h, p, kind, cur, dx):
    """dx/dt of one vehicle at fixed road heights ``h`` and currents (or forces) ``cur`` per corner;
    returns the corners' damper (or actuator) forces [N]."""
    cof = np.zeros(4 * MAX_CORNERS)
    u = np.empty(int(p[1]))
    _coefficients(p, kind, cur, cof)
    _rhs(x, h, p, kind, cof, dx, u, 0.0, 0.0)
    return u
