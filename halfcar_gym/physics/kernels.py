"""Compiled kernels: the nonlinear half car's right-hand side and its RK4 integrator.

The integrator is classical RK4 with a sub-step split, per car and sub-step, into as many
micro-steps as the stiffness of the MR dampers' Bouc-Wen elements at the sub-step's start
requires (their rate grows like gamma |v| with the stroke rate v); see :func:`advance`.

One implementation serves a single vehicle (N = 1), a batch of N vehicles (vector env,
Monte-Carlo) and both models of the paper:

* ``SEMI_ACTIVE``: Eqs. (4)-(13), two modified Bouc-Wen MR dampers, actions are currents [A];
* ``ACTIVE``: Eqs. (21)-(24), passive dampers C_f, C_r plus actuators, actions are forces [N].

State vector (12 entries, SI units; the last four are the MR dampers' internal states and stay
zero in the active model)::

    0 y_c  [m]      1 dy_c   [m/s]     2 theta [rad]   3 dtheta [rad/s]
    4 y_f  [m]      5 dy_f   [m/s]     6 y_r   [m]     7 dy_r   [m/s]
    8 y_1f [m]      9 z_1f   [m]      10 y_1r  [m]    11 z_1r   [m]

The road is a per-vehicle grid ``road[n, i]`` of elevations spaced ``V dt`` apart, so that the
front wheel is at grid point ``i0 + j`` at the start of sub-step ``j``.  Between grid points the
profile is linear; the rear wheel reads the same profile ``lag = (a + b) / (V dt)`` grid units
behind, so it sees the front's input delayed by exactly ``t_w = (a + b) / V``.

Compilation time is set by the numba IR each kernel holds: helpers marked ``inline="always"``
are copied into every caller before type inference, so only the right-hand side's arithmetic,
whose inlining pays in speed, is copied; the damper (:func:`halfcar_gym.physics.damper.mr_damper`,
the model's one definition) and :func:`_limited_rhs` are called (LLVM inlines the small damper
where it pays), which halved the first step's compilation with the same bits and speed
(``benchmarks/bench_cold_start.py``).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import njit

from halfcar_gym.physics import damper
from halfcar_gym.physics.damper import mr_damper
from halfcar_gym.physics.params import EndStopParams, MRDamperParams, VehicleParams, static_wheel_loads

# IEEE-safe fast-math subset: fused multiply-add and reciprocal, NaN/inf semantics kept
# (the divergence check relies on NaN comparisons).
_FAST = {"contract", "arcp", "nsz"}

SEMI_ACTIVE = 0
ACTIVE = 1
N_STATES = 12
N_METRICS = 8

# Layout of the packed parameter vector.
_VEHICLE_FIELDS = ("sprung_mass", "pitch_inertia", "unsprung_mass_front", "unsprung_mass_rear",
                   "spring_front", "spring_rear", "damping_front", "damping_rear",
                   "tire_front", "tire_rear", "a", "b")
_DF = len(_VEHICLE_FIELDS)          # offset of the front damper block (damper.FIELDS)
_DR = _DF + damper.SIZE             # offset of the rear damper block
_INV = _DR + damper.SIZE            # offset of 1/M, 1/I, 1/m_f, 1/m_r
# The physical limits (options outside the paper): p[_LIM] = 1 if any is on, p[_LIM + 1] end
# stops on, p[_LIM + 2] unilateral tyres on, then the EndStopParams fields and the static wheel loads.
_LIM = _INV + 4
_STOP_FIELDS = ("bump_clearance", "bump_stiffness", "bump_cubic",
                "rebound_clearance", "rebound_stiffness", "rebound_cubic")
_STOP = _LIM + 3
_LOAD = _STOP + len(_STOP_FIELDS)   # static wheel loads W_f, W_r [N]
N_PARAMS = _LOAD + 2
#: the ``lift_off`` argument of :func:`advance` that tracks nothing (tyres that never leave the road)
NO_LIFT_OFF = np.zeros((0, 2))


def pack_params(vehicle: VehicleParams, front: MRDamperParams, rear: MRDamperParams,
                end_stops: EndStopParams | None = None, unilateral_tyres: bool = False) -> np.ndarray:
    """The parameters as the float64 vector the kernels read.

    ``end_stops`` (None: off) and ``unilateral_tyres`` switch on the physical limits of
    :func:`_limited_forces`; with both off the kernels run the paper's model exactly.
    """
    vals = [getattr(vehicle, f) for f in _VEHICLE_FIELDS]
    vals += [getattr(front, f) for f in damper.FIELDS]
    vals += [getattr(rear, f) for f in damper.FIELDS]
    vals += [1.0 / vehicle.sprung_mass, 1.0 / vehicle.pitch_inertia,
             1.0 / vehicle.unsprung_mass_front, 1.0 / vehicle.unsprung_mass_rear]
    stops = end_stops is not None
    uni = bool(unilateral_tyres)
    vals += [float(stops or uni), float(stops), float(uni)]
    vals += [getattr(end_stops, f) if stops else 0.0 for f in _STOP_FIELDS]
    vals += list(static_wheel_loads(vehicle))
    return np.asarray(vals, dtype=np.float64)


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FAST)
def end_stop_force(s, c_b, k_b, k3_b, c_r, k_r, k3_r):
    """Force of the end stops on the body [N] (positive upward; the wheel gets the opposite) at
    stroke s [m] (positive in extension): ``k d + k3 d^3`` with d the penetration beyond the bump
    clearance c_b (compression) or the rebound clearance c_r (extension); see EndStopParams."""
    d = -s - c_b
    if d > 0.0:
        return k_b * d + k3_b * d * d * d
    d = s - c_r
    if d > 0.0:
        return -(k_r * d + k3_r * d * d * d)
    return 0.0


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FAST)
def tyre_force(y_w, h, k_t, load, unilateral):
    """Tyre force on a wheel [N] as a deviation from its static load ``load`` [N].

    Linear (the paper): ``-K_t (y_w - h)``, pulling the wheel down when it rises above the road by
    more than the static deflection; unilateral: the total force ``load + K_t (h - y_w)`` is cut
    at 0 (no tension), i.e. ``max(-load, -K_t (y_w - h))``.
    """
    f = -k_t * (y_w - h)
    if unilateral != 0.0 and f < -load:
        return -load
    return f


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FAST)
def off_ground(y_w, h, k_t, load):
    """Whether a wheel at y_w over road h [m] is off the ground: dynamic tension K_t (y_w - h) above the static load."""
    return k_t * (y_w - h) > load


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FAST)
def _rhs(x, hf, hr, p, kind, cof, dx, eps_v, eps_z):
    """dx/dt of the half car; returns the control forces (front, rear) on the body [N].

    ``cof`` holds the current-dependent damper coefficients (semi-active: alpha, C1, C2 for
    front then rear, then 1/(C1 + C2) front and rear) or the actuator forces (active: cof[0],
    cof[3]).  ``eps_v``, ``eps_z``: the dampers' smoothing (:func:`~halfcar_gym.physics.damper.mr_damper`;
    0 for the model, positive for the adjoint of :mod:`halfcar_gym.analysis.sensitivity`).
    """
    im, iinertia, imf, imr = p[_INV], p[_INV + 1], p[_INV + 2], p[_INV + 3]
    kf, kr, cf, cr, ktf, ktr, a, b = p[4], p[5], p[6], p[7], p[8], p[9], p[10], p[11]
    yc, vc, th, om, yf, vf, yr, vr = x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7]
    ybf = yc + a * th
    vbf = vc + a * om
    ybr = yc - b * th
    vbr = vc - b * om
    if kind == SEMI_ACTIVE:
        uf, dy1f, dzf = mr_damper(ybf, vbf, yf, vf, x[8], x[9], p[_DF], p[_DF + 1], cof[0], cof[1],
                                  cof[2], cof[6], p[_DF + 8], p[_DF + 9], p[_DF + 10], p[_DF + 11], eps_v, eps_z)
        ur, dy1r, dzr = mr_damper(ybr, vbr, yr, vr, x[10], x[11], p[_DR], p[_DR + 1], cof[3], cof[4],
                                  cof[5], cof[7], p[_DR + 8], p[_DR + 9], p[_DR + 10], p[_DR + 11], eps_v, eps_z)
        sf = -kf * (ybf - yf) + uf
        sr = -kr * (ybr - yr) + ur
    else:
        uf = cof[0]
        ur = cof[3]
        dy1f = 0.0
        dzf = 0.0
        dy1r = 0.0
        dzr = 0.0
        sf = -kf * (ybf - yf) - cf * (vbf - vf) + uf                       # Eqs. (21)-(24)
        sr = -kr * (ybr - yr) - cr * (vbr - vr) + ur
    if p[_LIM] == 0.0:       # the paper's model
        dx[0] = vc
        dx[1] = (sf + sr) * im                                             # Eqs. (4), (21)
        dx[2] = om
        dx[3] = (a * sf - b * sr) * iinertia                               # Eqs. (5), (22)
        dx[4] = vf
        dx[5] = (-ktf * (yf - hf) - sf) * imf                              # Eqs. (6), (23)
        dx[6] = vr
        dx[7] = (-ktr * (yr - hr) - sr) * imr                              # Eqs. (7), (24)
    else:                    # end stops and / or unilateral tyres
        _limited_rhs(x, hf, hr, p, sf, sr, dx)
    dx[8] = dy1f
    dx[9] = dzf
    dx[10] = dy1r
    dx[11] = dzr
    return uf, ur


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def _limited_rhs(x, hf, hr, p, sf, sr, dx):
    """dx/dt of the half car's mechanical states (0-7) with the physical limits switched on.

    ``sf``, ``sr`` are the suspension forces on the body (springs, dampers, actuators) of
    :func:`_rhs`; the end stops add :func:`end_stop_force` at each stroke, and the tyres are
    :func:`tyre_force` (unilateral if asked).  Kept apart so that the paper's path runs unchanged.
    """
    im, iinertia, imf, imr = p[_INV], p[_INV + 1], p[_INV + 2], p[_INV + 3]
    ktf, ktr, a, b = p[8], p[9], p[10], p[11]
    if p[_LIM + 1] != 0.0:
        s_f, s_r = strokes(x, a, b)
        c_b, k_b, k3_b, c_r, k_r, k3_r = (p[_STOP], p[_STOP + 1], p[_STOP + 2], p[_STOP + 3],
                                          p[_STOP + 4], p[_STOP + 5])
        sf += end_stop_force(s_f, c_b, k_b, k3_b, c_r, k_r, k3_r)
        sr += end_stop_force(s_r, c_b, k_b, k3_b, c_r, k_r, k3_r)
    uni = p[_LIM + 2]
    tf = tyre_force(x[4], hf, ktf, p[_LOAD], uni)
    tr = tyre_force(x[6], hr, ktr, p[_LOAD + 1], uni)
    dx[0] = x[1]
    dx[1] = (sf + sr) * im
    dx[2] = x[3]
    dx[3] = (a * sf - b * sr) * iinertia
    dx[4] = x[5]
    dx[5] = (tf - sf) * imf
    dx[6] = x[7]
    dx[7] = (tr - sr) * imr


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FAST)
def strokes(x, a, b):
    """(front, rear) suspension strokes y_c + a theta - y_f, y_c - b theta - y_r [m] of a state x.

    x is indexed by the state vector's entries (x[0] = y_c, ...): one state, or (8, N) states
    (then the strokes are (N,) arrays).  Positive in extension.
    """
    return x[0] + a * x[2] - x[4], x[0] - b * x[2] - x[6]


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FAST)
def stroke_rates(x, a, b):
    """(front, rear) stroke rates dy_c + a dtheta - dy_f, dy_c - b dtheta - dy_r [m/s], as :func:`strokes`."""
    return x[1] + a * x[3] - x[5], x[1] - b * x[3] - x[7]


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FAST)
def _metrics(x, dx, hf, hr, uf, ur, p, out):
    """The eight METRIC_NAMES values of a state (see metrics.py)."""
    a, b = p[10], p[11]
    out[0] = dx[1]
    out[1] = dx[3]
    out[2], out[3] = strokes(x, a, b)
    out[4] = x[4] - hf
    out[5] = x[6] - hr
    out[6] = uf
    out[7] = ur


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FAST)
def _coefficients(p, kind, cur_f, cur_r, cof):
    """Damper coefficients at the effective currents, or the actuator forces."""
    if kind == SEMI_ACTIVE:
        cof[0], cof[1], cof[2], cof[6] = damper.coefficients(p, _DF, cur_f)
        cof[3], cof[4], cof[5], cof[7] = damper.coefficients(p, _DR, cur_r)
    else:
        cof[0] = cur_f
        cof[3] = cur_r


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FAST)
def _road_at(row, i, frac):
    """Profile at grid position i + frac (0 <= frac < 1), linear between points."""
    return row[i] + frac * (row[i + 1] - row[i])


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FAST)
def rear_road(row, i, lag):
    """The rear wheel's road when the front wheel is at grid point i: the profile ``lag`` grid
    units behind it, linear between points [m].

    The one reading of the rear wheel's input (kernel, simulator, environments): the fraction
    comes from ``lag`` alone, so the result does not depend on where i lies in the buffer.
    """
    nl = int(math.floor(lag))
    return _rear_road_at(row, i, nl, lag - nl)


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FAST)
def _rear_road_at(row, i, nl, fr):
    """:func:`rear_road` with ``lag = nl + fr`` split once (nl = floor(lag)), for loops over i."""
    return _road_at(row, i - nl - 1, 1.0 - fr)


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FAST)
def _damper_rate(v, z, alpha, inv_c12, k1, beta, gamma, a_bw, n):
    """Bound on the largest eigenvalue magnitude [s^-1] of one damper's (y1, z) dynamics.

    With the wheel and body held, Eqs. (10)-(13) give dy1/dt = (K1 (y_w - y1) + ... - alpha z) /
    (C1 + C2) and dz/dt = g(v, z), v = dy1/dt - v_w.  Their Jacobian has trace
    -K1/(C1+C2) + dg/dz - alpha/(C1+C2) dg/dv and a determinant of order K1/(C1+C2) dg/dz, so
    the fast eigenvalue is bounded by |dg/dz| + alpha/(C1+C2) |dg/dv| + K1/(C1+C2) with
    |dg/dz| <= n (gamma + beta) |v| |z|^(n-1) and |dg/dv| <= A + (gamma + beta) |z|^n.  The
    first term, the Bouc-Wen element's rate of approach to its yield surface, dominates at
    large stroke rates.  (For n < 1 the rate is unbounded as z -> 0, where the term vanishes
    with |z|^n; it is taken as 0 at z = 0.)
    """
    gb = gamma + beta
    az = abs(z)
    if n == 1.0:
        dgdz = gb * abs(v)
        dgdv = a_bw + gb * az
    else:
        azn = az ** n
        dgdz = n * gb * abs(v) * azn / az if az > 0.0 else 0.0
        dgdv = a_bw + gb * azn
    return dgdz + (alpha * dgdv + k1) * inv_c12


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FAST)
def _stiff_rate(x, dx, p, kind, cof):
    """Largest eigenvalue magnitude of the MR dampers' internal dynamics at state x [s^-1].

    ``dx`` is dx/dt at x (the relative velocity across each Bouc-Wen element is
    dy1/dt - dy_wheel/dt); 0 for the active model, whose passive dampers are not stiff.
    """
    if kind != SEMI_ACTIVE:
        return 0.0
    rf = _damper_rate(dx[8] - x[5], x[9], cof[0], cof[6], p[_DF], p[_DF + 8], p[_DF + 9], p[_DF + 10],
                      p[_DF + 11])
    rr = _damper_rate(dx[10] - x[7], x[11], cof[3], cof[7], p[_DR], p[_DR + 8], p[_DR + 9], p[_DR + 10],
                      p[_DR + 11])
    return max(rf, rr)


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FAST)
def _rk4_step(xn, k1, h, hf0, hfm, hf1, hr0, hrm, hr1, p, kind, cof, ks, xs):
    """One classical RK4 step of length h [s] from xn (in place), k1 = dx/dt at xn given.

    The road heights are those at the step's start, middle and end (front hf*, rear hr*); ``ks``
    (3, 12) receives k2, k3, k4 and ``xs`` (12,) is scratch.  Inlined: :func:`advance` calls it
    from one place only, so that the kernel holds four copies of the right-hand side (each adds
    seconds to its compilation).
    """
    half = 0.5 * h
    sixth = h / 6.0
    k2, k3, k4 = ks[0], ks[1], ks[2]
    for q in range(N_STATES):
        xs[q] = xn[q] + half * k1[q]
    _rhs(xs, hfm, hrm, p, kind, cof, k2, 0.0, 0.0)
    for q in range(N_STATES):
        xs[q] = xn[q] + half * k2[q]
    _rhs(xs, hfm, hrm, p, kind, cof, k3, 0.0, 0.0)
    for q in range(N_STATES):
        xs[q] = xn[q] + h * k3[q]
    _rhs(xs, hf1, hr1, p, kind, cof, k4, 0.0, 0.0)
    for q in range(N_STATES):
        xn[q] += sixth * (k1[q] + 2.0 * (k2[q] + k3[q]) + k4[q])


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def _rhs_call(x, hf, hr, p, kind, cof, dx):
    """:func:`_rhs` as a called function (not inlined): for the places of :func:`advance` that
    run once per control step or micro-step, and for :func:`rhs`: each inlined copy of the
    right-hand side adds seconds to a compilation."""
    return _rhs(x, hf, hr, p, kind, cof, dx, 0.0, 0.0)


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FAST)
def _road_from(row, i, frac):
    """Profile at grid position i + frac for 0 <= frac < 2 (linear between points)."""
    if frac >= 1.0:
        return _road_at(row, i + 1, frac - 1.0)
    return _road_at(row, i, frac)


#: Default bound on |lambda| h of an RK4 step of the MR model (adaptive subdivision): a factor
#: 2.8 below RK4's real-axis stability limit |lambda h| < 2.785, for the growth of the rate
#: within a step and for accuracy (RK4's amplification at lambda h = -1 is 0.375, exp(-1) = 0.368).
STIFF_STEP = 1.0
#: Most micro-steps a sub-step is split into (beyond it the step is left to the divergence check).
MAX_SPLIT = 1024


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FAST)
def _clip_actions(act_in, act_low, act_high, act, clipped):
    """``act_in`` clipped into ``act`` (``clipped`` flags the changed rows); False, and nothing
    written, if an action is not finite."""
    n_veh = act_in.shape[0]
    for n in range(n_veh):
        for k in range(2):
            if not math.isfinite(act_in[n, k]):
                return False
    for n in range(n_veh):
        clipped[n] = False
        for k in range(2):
            a = act_in[n, k]
            c = min(max(a, act_low[k]), act_high[k])
            act[n, k] = c
            if c != a:
                clipped[n] = True
    return True


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FAST)
def _advance_car(n, x, cur, act, params, kind, road, i0, lag, n_sub, dt, lag_coef, sumsq, last, diverged,
                 state_bound, split_per_rate, lift_off, k1, ks, xs, cof, met):
    """Car ``n`` of :func:`advance` over its ``n_sub`` sub-steps; ``k1`` ... ``met`` are scratch
    arrays, whose contents do not reach the results (a car's bits do not depend on the others)."""
    if diverged[n]:
        return
    p = params[n]
    row = road[n]
    lg = lag[n]
    nl = int(math.floor(lg))
    fr = lg - nl
    xn = x[n]
    track_lift_off = lift_off.shape[0] > 0
    for j in range(n_sub):
        cur[n, 0] += lag_coef[0] * (act[n, 0] - cur[n, 0])
        cur[n, 1] += lag_coef[1] * (act[n, 1] - cur[n, 1])
        _coefficients(p, kind, cur[n, 0], cur[n, 1], cof)
        i = i0 + j
        # rear position i - lg lies between grid points i - nl - 1 and i - nl
        ir = i - nl - 1
        hf0 = row[i]
        hr0 = _rear_road_at(row, i, nl, fr)
        uf, ur = _rhs(xn, hf0, hr0, p, kind, cof, k1, 0.0, 0.0)
        _metrics(xn, k1, hf0, hr0, uf, ur, p, met)
        for q in range(N_METRICS):
            sumsq[n, q] += met[q] * met[q]
        if track_lift_off:
            if off_ground(xn[4], hf0, p[8], p[_LOAD]):
                lift_off[n, 0] += dt
            if off_ground(xn[6], hr0, p[9], p[_LOAD + 1]):
                lift_off[n, 1] += dt
        r = _stiff_rate(xn, k1, p, kind, cof) * split_per_rate
        whole = not r > 1.0        # also NaN: the divergence check takes over
        m = 1 if whole else (MAX_SPLIT if r >= MAX_SPLIT else int(math.ceil(r)))
        h = dt if whole else dt / m
        df = row[i + 1] - hf0
        for s in range(m):         # one RK4 call site: the kernel holds one copy of it
            if whole:
                hf1 = row[i + 1]
                hr1 = _rear_road_at(row, i + 1, nl, fr)
                hfm = 0.5 * (hf0 + hf1)
                hrm = 0.5 * (hr0 + hr1)
            else:
                t0 = s / m
                tm = (s + 0.5) / m
                t1 = (s + 1.0) / m
                if s > 0:
                    hf0 = row[i] + t0 * df
                    hr0 = _road_from(row, ir, 1.0 - fr + t0)
                    _rhs_call(xn, hf0, hr0, p, kind, cof, k1)
                hfm = row[i] + tm * df
                hf1 = row[i] + t1 * df
                hrm = _road_from(row, ir, 1.0 - fr + tm)
                hr1 = _road_from(row, ir, 1.0 - fr + t1)
            _rk4_step(xn, k1, h, hf0, hfm, hf1, hr0, hrm, hr1, p, kind, cof, ks, xs)
    inv = 1.0 / n_sub
    for q in range(N_METRICS):
        sumsq[n, q] *= inv
    for q in range(N_STATES):
        if not abs(xn[q]) < state_bound:   # also catches NaN
            diverged[n] = True
            for q2 in range(N_METRICS):
                last[n, q2] = np.nan
            return
    i = i0 + n_sub
    hf = row[i]
    hr = _rear_road_at(row, i, nl, fr)
    uf, ur = _rhs_call(xn, hf, hr, p, kind, cof, k1)
    _metrics(xn, k1, hf, hr, uf, ur, p, last[n])


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def advance(x, cur, act_in, act_low, act_high, act, clipped, params, kind, road, i0, lag, n_sub, dt,
            lag_coef, mean_sq, last, diverged, state_bound, stiff_step, lift_off):
    """Integrate N vehicles over ``n_sub`` sub-steps of ``dt`` seconds, in place.

    ``act_in`` (N, 2) commanded currents [A] (or forces [N]) are checked and clipped to
    [act_low, act_high] into ``act``, with ``clipped`` (N,) flagging the changed rows; if any
    is non-finite nothing is integrated and False is returned.  x (N, 12) states; cur (N, 2)
    effective currents, relaxed toward ``act`` by ``cur += lag_coef * (act - cur)`` at each
    sub-step (lag_coef = 1: no lag; for the active model cur is the applied force); ``params``
    (N, P) each car's packed parameters (:func:`pack_params`); road (N, M)
    profile grids, front wheel at grid point i0 + j at sub-step j; lag (N,) rear offset in grid
    units.  ``mean_sq`` (N, 8) receives the mean over the sub-step starts of each squared
    metric; ``last`` (N, 8) the metrics of the final state.  A vehicle whose state leaves
    |x| < state_bound or turns non-finite is flagged in ``diverged`` and no longer integrated.

    Each sub-step is one RK4 step, or, when ``stiff_step`` > 0 and the dampers' internal
    dynamics are stiff at its start (rate lambda of :func:`_stiff_rate`), m = ceil(lambda dt /
    stiff_step) RK4 micro-steps of dt / m (at most MAX_SPLIT) on the same linear road and
    currents.  The choice depends on the car's own state only, so a car's bits do not depend
    on its batch.  ``stiff_step`` = 0 keeps the fixed step.  A whole sub-step takes the rear
    wheel's height at its middle as the mean of the heights at its ends (exact unless the rear
    straddles a grid point); micro-steps read the linear profile at their own instants.

    ``lift_off`` (N, 2) is increased by ``dt`` [s] for each sub-step at whose start the front /
    rear wheel is off the ground (:func:`off_ground`, from the car's static loads); an empty
    (0, 2) array tracks nothing.  (Every argument is always an array of the same kind, so the
    kernel compiles once; ``stiff_step`` is :data:`STIFF_STEP` for the adaptive integrator.)
    """
    if not _clip_actions(act_in, act_low, act_high, act, clipped):
        return False
    mean_sq[:] = 0.0
    split_per_rate = dt / stiff_step if stiff_step > 0.0 else 0.0
    k1, ks, xs, cof, met = np.empty(N_STATES), np.empty((3, N_STATES)), np.empty(N_STATES), np.zeros(8), \
        np.empty(N_METRICS)
    for n in range(x.shape[0]):
        _advance_car(n, x, cur, act, params, kind, road, i0, lag, n_sub, dt, lag_coef, mean_sq, last, diverged,
                     state_bound, split_per_rate, lift_off, k1, ks, xs, cof, met)
    return True


#: cars per chunk of :func:`advance_threads`: small enough that the chunks balance the threads
#: (cars differ in cost by their micro-steps), large enough that a chunk's scratch arrays cost little
CARS_PER_CHUNK = 8


@njit(cache=True, error_model="numpy", fastmath=_FAST, parallel=True)
def advance_threads(x, cur, act_in, act_low, act_high, act, clipped, params, kind, road, i0, lag, n_sub, dt,
                    lag_coef, mean_sq, last, diverged, state_bound, stiff_step, lift_off):
    """:func:`advance` with the cars split over numba's threads (``numba.set_num_threads``), in
    chunks of :data:`CARS_PER_CHUNK` with scratch arrays of their own: every car runs the same
    arithmetic as in :func:`advance`, so its bits do not depend on the number of threads."""
    if not _clip_actions(act_in, act_low, act_high, act, clipped):
        return False
    mean_sq[:] = 0.0
    split_per_rate = dt / stiff_step if stiff_step > 0.0 else 0.0
    n_veh = x.shape[0]
    for c in numba.prange((n_veh + CARS_PER_CHUNK - 1) // CARS_PER_CHUNK):
        k1, ks, xs, cof, met = np.empty(N_STATES), np.empty((3, N_STATES)), np.empty(N_STATES), np.zeros(8), \
            np.empty(N_METRICS)
        for n in range(c * CARS_PER_CHUNK, min(n_veh, (c + 1) * CARS_PER_CHUNK)):
            _advance_car(n, x, cur, act, params, kind, road, i0, lag, n_sub, dt, lag_coef, mean_sq, last, diverged,
                         state_bound, split_per_rate, lift_off, k1, ks, xs, cof, met)
    return True


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def rhs(x, hf, hr, p, kind, cur_f, cur_r, dx):
    """dx/dt of one vehicle at fixed road heights and currents (or forces) (the environments' observer, tests)."""
    cof = np.zeros(8)
    _coefficients(p, kind, cur_f, cur_r, cof)
    return _rhs_call(x, hf, hr, p, kind, cof, dx)


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def damper_response(elong, vel, dt, current, p, side):
    """Force of one MR damper driven by an imposed elongation history, RK4.

    ``elong`` (T,) damper elongation (body end minus wheel end) [m] sampled every ``dt`` [s],
    linear in between (the RK4 stages use each interval's rate); ``vel`` (T,) the elongation
    rate at the samples [m/s], used for the force reported there; ``side`` 0 = front damper
    block, 1 = rear.  The wheel end is held fixed and the damper starts at rest.  Returns the
    force resisting elongation (tension positive) [N] at each sample.
    """
    o = _DF if side == 0 else _DR
    k1, k2, beta, gamma, a_bw, n = p[o], p[o + 1], p[o + 8], p[o + 9], p[o + 10], p[o + 11]
    alpha, c1, c2, ic = damper.coefficients(p, o, current)
    nt = elong.shape[0]
    force = np.empty(nt)
    y1 = 0.0
    z = 0.0
    for k in range(nt):
        e0 = elong[k]
        e1 = elong[k + 1] if k + 1 < nt else 2.0 * elong[k] - elong[k - 1]
        ve = (e1 - e0) / dt          # elongation rate, constant over the interval
        em = 0.5 * (e0 + e1)
        f, _, _ = mr_damper(e0, vel[k], 0.0, 0.0, y1, z, k1, k2, alpha, c1, c2, ic, beta, gamma, a_bw, n, 0.0, 0.0)
        force[k] = -f
        _, d1, dz1 = mr_damper(e0, ve, 0.0, 0.0, y1, z, k1, k2, alpha, c1, c2, ic, beta, gamma, a_bw, n, 0.0, 0.0)
        _, d2, dz2 = mr_damper(em, ve, 0.0, 0.0, y1 + 0.5 * dt * d1, z + 0.5 * dt * dz1,
                               k1, k2, alpha, c1, c2, ic, beta, gamma, a_bw, n, 0.0, 0.0)
        _, d3, dz3 = mr_damper(em, ve, 0.0, 0.0, y1 + 0.5 * dt * d2, z + 0.5 * dt * dz2,
                               k1, k2, alpha, c1, c2, ic, beta, gamma, a_bw, n, 0.0, 0.0)
        _, d4, dz4 = mr_damper(e1, ve, 0.0, 0.0, y1 + dt * d3, z + dt * dz3,
                               k1, k2, alpha, c1, c2, ic, beta, gamma, a_bw, n, 0.0, 0.0)
        y1 += dt / 6.0 * (d1 + 2.0 * (d2 + d3) + d4)
        z += dt / 6.0 * (dz1 + 2.0 * (dz2 + dz3) + dz4)
    return force
