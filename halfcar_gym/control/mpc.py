"""Model predictive control of a vehicle with road preview: prediction model, QP, Kalman filter.

The controller chooses the suspension forces u [N], one per corner (the MR damper forces on the
body for ``HalfCarMR-v0``, the actuator forces for ``HalfCarActive-v0``; likewise for the quarter
and the full car) every control period dt [s].  It is written for the half car below; the family's
vehicles (:func:`family_prediction_model`) have the same parts with C corners on one or two
tracks, each wheel reading its own track's preview at its own distance behind the front axle,
and a filter without tyre-deflection measurements (their observation has no accelerations).

* **Prediction model** (:func:`prediction_model`): the active model of
  :func:`halfcar_gym.analysis.linear.active_model` (Eqs. 21-24) at the car's speed, with its passive
  dampers removed when u is the MR damper force (the MR car is then springs + tyres + the
  damper forces u, Eqs. 4-7).  The road heights under the wheels r = (h_f, h_r) are inputs,
  linear in time between samples as in the simulator; u is held over the period.  One Van
  Loan exponential gives the exact discretisation ``x+ = A x + B u + E [r_k; r_k+1]`` and the
  exact mean of the paper's index Eq. (26) over the period, ``[x; u; r_k; r_k+1]' W [...]``
  (the weighted mean squares of heave and pitch accelerations, strokes, tyre deflections and
  forces; the same J the benchmark reports).
* **Road over the horizon**: with preview (``mode="preview"``) the road at distance d ahead
  of the front wheel is known for -(a+b) <= d <= P_D from the preview samples and their
  history (:func:`halfcar_gym.control.sampling.preview_tracks`, linear between points); the rear wheel
  reads the front's road delayed by (a+b)/V, so its road is known P_D + a + b ahead.  Beyond
  P_D the road is predicted by its conditional mean, ``h(P_D) exp(-alpha_r (d - P_D))`` (the
  first-order shaping filter of Eqs. 2-3).  Without preview (``mode="mean"``) both wheels'
  roads are predicted from the Kalman filter's estimates by the same exponential decay.
* **Horizon** (dual mode): the first ``horizon`` steps are the QP's decision variables with
  the force constraints; from then on the cost-to-go is that of a fixed linear law, exact for
  the known road: ``x' P x + 2 s' x`` with s from a backward sweep over the previewed road up to
  the step where the rear wheel passes P_D, then the closed-form tail of the exponentially
  decaying mean.  The law is the unconstrained LQ regulator (P from the discrete Riccati
  equation; ``tail_damping=None``) or a passive damper ``u = -c (stroke rate)`` (P from a
  Lyapunov equation), a tail the MR damper can realise: the LQ tail promises the energy
  injection a semi-active damper cannot deliver, and the plans made on it are worse on the
  MR car.  The prediction covers the whole preview time (P_D + a + b) / V and beyond; without
  constraints and with the LQ tail the controller is the sampled-data LQ regulator with preview.
* **Semi-active constraint**: the MR damper can only deliver forces between its forces at
  0 A and at I_max at its present stroke, stroke rate and internal state (modified Bouc-Wen
  model, Eqs. 8-13).  The non-convex passivity set is handled real-time-iteration style: the
  damper's internal states (y_1 relative to the wheel, z) are observed by integrating the
  damper model along the measured strokes (:func:`damper_advance`); along the strokes and
  stroke rates predicted by the previous solution (shifted by one step) they are propagated
  over the horizon, giving per step a box between the lowest and the highest force over
  currents in [0, I_max] (the forces at 0 A and I_max, or an interior extremum: the force is
  a ratio of a quadratic and a linear function of the current; :func:`force_band`).  The QP
  is then convex (a box), its sparsity fixed; only q, l and u change per step (OSQP
  ``update``, warm started from the shifted solution).
  The first force is clipped to the exact band at the present state and turned into a current
  by the inverse damper model (:func:`current_for_force`, a quadratic in the current).
* **State estimation** (:func:`kalman_filter`): a steady-state Kalman filter on the active
  model with the road states h_f, h_r (Eqs. 2-3, white noise intensity 2 sigma^2 alpha_r V
  each, front and rear treated as independent as in the paper's filter), discretised at dt.
  The measured observation gives the strokes and stroke rates, the body rates, and the tyre
  deflections from the wheel and body accelerations, ``y_w - h = -(m_w a_w + s) / K_t`` with
  the suspension force on the body ``s`` from the body accelerations; with preview the road
  under the wheels from the preview history is measured too.  ``feedback="state"`` measures
  the eight mechanical states instead (full observation).  The input over the last period is
  the mean of the damper forces at its ends (measured as ``s + K stroke``, or, without the
  accelerations, the damper model's force at the observed internal states), or the applied
  actuator force.

Every per-car computation is a fixed-order product (:func:`halfcar_gym.support.reproducible.matmul_rows`)
or a compiled loop over that car, and each car has its own OSQP object with a fixed ADMM
schedule (``adaptive_rho_interval`` set, not timed), so a car's actions depend only on its own
observations, not on the batch it is in.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from numba import njit

from halfcar_gym.analysis.linear import active_model
from halfcar_gym.control.hinf.synthesis import index_matrices
from halfcar_gym.control.sampling import advance_history, interpolation_row, preview_tracks, zero_order_hold
from halfcar_gym.physics import damper
from halfcar_gym.physics.damper import damper_vector
from halfcar_gym.physics.params import MRDamperParams, RoadParams, VehicleParams, check_real
from halfcar_gym.support.reproducible import matmul_rows

__all__ = [
    "PredictionModel",
    "MPCDesign",
    "KalmanFilter",
    "MPCController",
    "prediction_model",
    "family_prediction_model",
    "mpc_design",
    "kalman_filter",
    "damper_vector",
    "damper_force",
    "force_band",
    "current_for_force",
    "force_bands",
    "currents_for_forces",
    "damper_advance",
    "MODES",
    "FEEDBACKS",
]

MODES = ("preview", "mean")
FEEDBACKS = ("filter", "state")
N_X = 8                     # mechanical states (the order of halfcar_gym.analysis.linear.VEHICLE_STATES)
FORCE_SCALE = 1000.0        # QP variables are forces in kN (a well-scaled problem for OSQP)
#: sensor resolutions of the Kalman filter [SI]: strokes, stroke rates, body rates, tyre deflections, road
_SENSOR_SD = {"stroke": 1e-4, "stroke_rate": 1e-3, "body_rate": 1e-3, "tire": 1e-4, "road": 1e-4,
              "position": 1e-5, "velocity": 1e-4}
#: uncertainty of the force over a period (the MR force is not constant within it) [N]
_FORCE_SD = 20.0


# ---------------------------------------------------------------------------- prediction model
@dataclass(frozen=True, eq=False)
class PredictionModel:
    """``x+ = A x + B u + E [r_k; r_k+1]`` and the period's mean cost ``zeta' W zeta`` of a vehicle.

    x: the n_x mechanical states (positions and rates of the body and the wheels) [m, m/s, rad,
    rad/s]; u: one force per corner [N]; r: the road under each wheel [m]; ``zeta = [x; u; r_k;
    r_k+1]``.  W is the mean over the period of ``sum_i rho_i m_i^2`` (Eq. 26).  ``strokes``
    (2C, n_x): the rows of the corners' strokes [m], then of their rates [m/s].  The continuous
    model it comes from: ``F``, ``G`` over the states and the wheels' road states (last, Eqs. 2-3,
    each driven by white noise of intensity ``noise_intensity`` through ``noise_input``), the
    sensor rows ``sensors`` ("stroke", "tire", "body_rate") over those states, and ``prior``, the
    passive car's F (the filter's prior).  Wheel j rolls on track ``tracks[j]``, ``lags[j]`` [m]
    behind the front axle; ``corners`` and ``road_names`` label the corners and road states.
    """

    A: np.ndarray
    B: np.ndarray
    E: np.ndarray
    W: np.ndarray
    strokes: np.ndarray
    dt: float
    damper_input: bool
    speed: float
    pole: float
    lags: np.ndarray
    tracks: np.ndarray
    F: np.ndarray
    G: np.ndarray
    noise_input: np.ndarray
    noise_intensity: float
    sensors: dict
    prior: np.ndarray
    corners: tuple[str, ...]
    road_names: tuple[str, ...]
    state_names: tuple[str, ...]

    @property
    def n_tracks(self) -> int:
        """Number of road tracks the wheels roll on (1 or 2)."""
        return int(self.tracks.max()) + 1

    @property
    def decay(self) -> float:
        """exp(-alpha_r V dt): the road's conditional mean over one period."""
        return math.exp(-self.pole * self.dt)


def _discretise(f, g, fh, cz, dz, czr, dt):
    """(A, B, E, W) of ``x' = f x + g u + fh r`` with u held and r linear over ``dt`` [s] and the
    cost rows ``z = cz x + dz u + czr r`` (one Van Loan exponential, the module docstring)."""
    nx, nu = g.shape
    nw = fh.shape[1]
    iu, ir, ird = nx, nx + nu, nx + nu + nw
    # xi = [x, u, r, dr/dt] with u and dr/dt constant over the period
    n = ird + nw
    ac = np.zeros((n, n))
    ac[:nx, :nx], ac[:nx, iu:ir], ac[:nx, ir:ird] = f, g, fh
    ac[ir:ird, ird:] = np.eye(nw)
    hz = np.zeros((cz.shape[0], n))
    hz[:, :nx], hz[:, iu:ir], hz[:, ir:ird] = cz, dz, czr
    vl = np.zeros((2 * n, 2 * n))
    vl[:n, :n] = -ac.T
    vl[:n, n:] = hz.T @ hz
    vl[n:, n:] = ac
    ev = sla.expm(vl * dt)
    phi = ev[n:, n:]
    wxi = phi.T @ ev[:n, n:]
    # zeta = [x, u, r0, r1] -> xi(0) = [x, u, r0, (r1 - r0) / dt]
    t = np.zeros((n, n))
    t[:ir, :ir] = np.eye(ir)
    t[ir:ird, ir:ird] = np.eye(nw)
    t[ird:, ir:ird] = -np.eye(nw) / dt
    t[ird:, ird:] = np.eye(nw) / dt
    w = t.T @ wxi @ t / dt
    trans = phi[:nx] @ t
    return trans[:, :nx], trans[:, iu:ir], trans[:, ir:], 0.5 * (w + w.T)


def prediction_model(speed: float, dt: float, *, vehicle: VehicleParams | None = None,
                     road: RoadParams | None = None, weights=None, damper_input: bool = True) -> PredictionModel:
    """The half car's discrete prediction model at speed V [m/s] and period dt [s] (exact, Van Loan).

    damper_input: u is the MR damper force (the vehicle's passive dampers C_f, C_r removed);
    False: u is an actuator force in parallel with C_f, C_r (HalfCarActive-v0).
    """
    dt = check_real("dt", dt, 0.0, 1.0, strict_low=True)
    v0 = vehicle or VehicleParams()
    v = v0.replace(damping_front=0.0, damping_rear=0.0) if damper_input else v0
    cm = active_model(speed, vehicle=v, road=road)
    ix = index_matrices(cm, weights)
    f = cm.F[:N_X, :N_X]
    a, b, e, w = _discretise(f, cm.G[:N_X], cm.F[:N_X, N_X:], ix.Cz[:, :N_X], ix.Dz, ix.Cz[:, N_X:], dt)
    cs = cm.C[[cm.output_index("stroke_front"), cm.output_index("stroke_rear")]]
    sensors = {"stroke": cs, "tire": cm.C[[cm.output_index("tire_front"), cm.output_index("tire_rear")]],
               "body_rate": np.eye(N_X + 2)[[1, 3]]}
    return PredictionModel(A=a, B=b, E=e, W=w, strokes=np.vstack([cs[:, :N_X], cs[:, :N_X] @ f]), dt=dt,
                           damper_input=bool(damper_input), speed=cm.speed, pole=-cm.F[8, 8],
                           lags=np.array([0.0, cm.delay * cm.speed]), tracks=np.zeros(2, dtype=np.intp),
                           F=cm.F, G=cm.G, noise_input=np.column_stack([cm.D1, cm.D2]),
                           noise_intensity=cm.noise_intensity, sensors=sensors,
                           prior=active_model(speed, vehicle=v0, road=road).F, corners=("front", "rear"),
                           road_names=("h_f", "h_r"), state_names=tuple(cm.state_names[:N_X]))


def family_prediction_model(vehicle, speed: float, dt: float, *, road: RoadParams | None = None,
                            tracks: str = "isotropic", weights=None, damper_input: bool = True) -> PredictionModel:
    """The prediction model of a family vehicle (:class:`~halfcar_gym.physics.vehicles.Vehicle`),
    assembled from its corners by :func:`halfcar_gym.analysis.family.family_model` (active model).

    damper_input: u is each corner's MR damper force (the corners' passive dampers removed);
    False: an actuator force in parallel with them.  weights: one per metric of the vehicle
    (default :func:`~halfcar_gym.physics.vehicle_simulator.metric_weights`).  The wheels' roads
    enter the filter as independent (as the half car's front and rear do).
    """
    from halfcar_gym.analysis.family import family_model
    from halfcar_gym.physics.vehicle_simulator import corner_names, metric_weights

    dt = check_real("dt", dt, 0.0, 1.0, strict_low=True)
    veh = vehicle
    if damper_input:
        veh = dataclasses.replace(vehicle, corners=tuple(dataclasses.replace(c, damping=0.0) for c in vehicle.corners))
    fm = family_model(veh, speed, road=road, tracks=tracks, model="active")
    nc = len(veh.corners)
    nx = fm.F0.shape[0] - nc
    w = np.asarray(metric_weights(vehicle) if weights is None else weights, dtype=float)
    if w.shape != (fm.C.shape[0],) or np.any(w < 0) or not np.all(np.isfinite(w)):
        raise ValueError(f"weights must hold {fm.C.shape[0]} non-negative weights, one per metric "
                         f"{fm.output_names}, got {weights!r}")
    sq = np.sqrt(w)[:, None]
    cz, dz = sq * fm.C, sq * fm.D
    f = fm.F0[:nx, :nx]
    a, b, e, wm = _discretise(f, fm.G[:nx], fm.F0[:nx, nx:], cz[:, :nx], dz, cz[:, nx:], dt)
    nb = veh.body_dofs
    cs = fm.C[nb: nb + nc]
    names = tuple(c or "corner" for c in corner_names(veh))
    dofs = ("heave", "pitch", "roll")[:nb] + tuple(f"wheel_{c}" for c in names)
    sensors = {"stroke": cs, "tire": fm.C[nb + nc: nb + 2 * nc], "body_rate": np.eye(nx + nc)[1: 2 * nb: 2]}
    prior = family_model(vehicle, speed, road=road, tracks=tracks, model="active").F0
    return PredictionModel(A=a, B=b, E=e, W=wm, strokes=np.vstack([cs[:, :nx], cs[:, :nx] @ f]), dt=dt,
                           damper_input=bool(damper_input), speed=fm.speed, pole=-fm.F0[nx, nx],
                           lags=np.asarray(veh.delays, dtype=float), tracks=np.array([c.track for c in veh.corners]),
                           F=fm.F0, G=fm.G, noise_input=np.eye(nx + nc)[:, nx:], noise_intensity=fm.noise_intensity,
                           sensors=sensors, prior=prior, corners=names, road_names=tuple(f"road_{c}" for c in names),
                           state_names=tuple(s for d in dofs for s in (d, f"{d}_rate")))


# ---------------------------------------------------------------------------- the QP
@dataclass(frozen=True, eq=False)
class MPCDesign:
    """The condensed QP at one speed: ``min 1/2 U' H U + q' U``, ``l <= U <= u`` (U in kN).

    ``q = q_map @ p`` and the predicted strokes and stroke rates at steps 0..N-1 (2C per step:
    the C strokes, then the C rates) are ``band_u @ U + band_p @ p`` for the parameter vector
    ``p = [x (n_x); b]``, b the road basis (mode "preview": the road samples of the history
    entries ``road_steps``, ``road_points`` of each track in turn; mode "mean": the estimated
    road under each wheel).  P, K: the tail's cost-to-go matrix and gain (``u = -K x``; the LQ
    regulator's with ``tail_damping=None``); ``lq_map`` the unconstrained optimum's first
    forces, ``u_0 = lq_map @ p`` [N].
    """

    model: PredictionModel
    horizon: int
    mode: str
    preview_distance: float
    tail_damping: float | None
    P: np.ndarray
    K: np.ndarray
    H: np.ndarray
    q_map: np.ndarray
    band_u: np.ndarray
    band_p: np.ndarray
    lq_map: np.ndarray
    road_steps: np.ndarray
    road_points: np.ndarray
    road_distances: np.ndarray
    wheel_road: np.ndarray          # (C, nb): the road under each wheel from b
    tail_steps: int

    @property
    def n_basis(self) -> int:
        """Length of the road basis b."""
        return self.wheel_road.shape[1]

    @property
    def n_inputs(self) -> int:
        """Number of forces C per step."""
        return self.model.B.shape[1]


def mpc_design(model: PredictionModel, horizon: int = 10, *, mode: str = "preview", preview_points=(),
               preview_distance: float = 0.0, tail_damping: float | None = None) -> MPCDesign:
    """Assemble the QP of ``horizon`` constrained steps for ``model`` (see the module docstring).

    mode "preview": the road known from behind the rear wheels up to P_D ahead of the front
    axle from the history of the samples at ``preview_points`` [m] on each track; "mean": the
    road's conditional mean from the estimates of the road under each wheel.  tail_damping:
    None, the cost-to-go after the horizon is the optimal (LQ) one; a damping c [N s/m]: that
    of the passive law ``u = -c (stroke rate)`` (a realisable tail).
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or not 1 <= horizon <= 1000:
        raise ValueError(f"horizon must be an integer in [1, 1000] (control periods), got {horizon!r}")
    n_h = int(horizon)
    a, b, e, w = model.A, model.B, model.E, model.W
    nx, nu = b.shape
    nw = model.lags.size
    iu, ir = nx, nx + nu
    speed, dt = model.speed, model.dt
    lags = model.lags
    wb = float(lags.max())
    alpha = model.pole / speed
    rho = model.decay
    wxx, wxu, wuu = w[:nx, :nx], w[:nx, iu:ir], w[iu:ir, iu:ir]
    wxr, wur = w[:nx, ir:], w[iu:ir, ir:]
    if tail_damping is None:
        p_ric = sla.solve_discrete_are(a, b, wxx, wuu, s=wxu)
        p_ric = 0.5 * (p_ric + p_ric.T)
        rbar = wuu + b.T @ p_ric @ b
        k_lq = np.linalg.solve(rbar, wxu.T + b.T @ p_ric @ a)
        acl = a - b @ k_lq
    else:
        c = check_real("tail_damping", tail_damping, 0.0)
        k_lq = c * model.strokes[nu:]
        acl = a - b @ k_lq
        ik = np.vstack([np.eye(nx), -k_lq])
        p_ric = sla.solve_discrete_lyapunov(acl.T, ik.T @ w[:ir, :ir] @ ik)
        p_ric = 0.5 * (p_ric + p_ric.T)
    # tail's linear term: s_k = Acl' s_k+1 + M [r_k; r_k+1] under u = -K x
    m_rho = wxr - k_lq.T @ wur + acl.T @ p_ric @ e
    t_inf = np.linalg.solve(np.eye(nx) - rho * acl.T, m_rho @ np.vstack([np.eye(nw), rho * np.eye(nw)]))

    if mode == "preview":
        pd = check_real("preview_distance", preview_distance, 0.0, strict_low=True)
        dist, steps, points = preview_tracks(preview_points, speed * dt, wb, pd)
        n1 = dist.size
        nb = n1 * model.n_tracks
        far = interpolation_row(dist, pd)

        def road_at(d: float) -> np.ndarray:
            return interpolation_row(dist, d) if d <= pd else far * math.exp(-alpha * (d - pd))

        def rows(k: int) -> np.ndarray:
            s = speed * dt * k
            out = np.zeros((nw, nb))
            for j in range(nw):
                t = int(model.tracks[j])
                out[j, t * n1: (t + 1) * n1] = road_at(s - lags[j])
            return out
        k_end = max(n_h, int(math.ceil((pd + wb) / (speed * dt) - 1e-9)))
    else:
        pd = 0.0
        dist = np.zeros(0)
        steps = points = np.zeros(0, dtype=np.intp)
        nb = nw

        def rows(k: int) -> np.ndarray:
            return rho ** k * np.eye(nw)
        k_end = n_h
    ls = t_inf @ rows(k_end)
    for k in range(k_end - 1, n_h - 1, -1):
        ls = acl.T @ ls + m_rho @ np.vstack([rows(k), rows(k + 1)])

    # v = [x0 (n_x), U (C N), R (C (N+1)), s (n_x)]
    iu, ir = nx, nx + nu * n_h
    isv = ir + nw * (n_h + 1)
    nv = isv + nx
    lx = np.zeros((nx, nv))
    lx[:, :nx] = np.eye(nx)
    hess = np.zeros((nv, nv))
    band = np.zeros((2 * nu * n_h, nv))
    for k in range(n_h):
        zk = np.zeros((nx + nu + 2 * nw, nv))
        zk[:nx] = lx
        zk[nx: nx + nu, iu + nu * k: iu + nu * (k + 1)] = np.eye(nu)
        zk[nx + nu:, ir + nw * k: ir + nw * (k + 2)] = np.eye(2 * nw)
        hess += zk.T @ w @ zk
        band[2 * nu * k: 2 * nu * (k + 1)] = model.strokes @ lx
        lx = a @ lx + b @ zk[nx: nx + nu] + e @ zk[nx + nu:]
    es = np.zeros((nx, nv))
    es[:, isv:] = np.eye(nx)
    hess += lx.T @ p_ric @ lx + lx.T @ es + es.T @ lx
    hess = 0.5 * (hess + hess.T)
    # parameters p = [x0, b] -> [x0, R, s]
    tp = np.zeros((nv - nu * n_h, nx + nb))
    tp[:nx, :nx] = np.eye(nx)
    tp[nx: nx + nw * (n_h + 1), nx:] = np.vstack([rows(k) for k in range(n_h + 1)])
    tp[nx + nw * (n_h + 1):, nx:] = ls
    rest = np.r_[0:iu, ir:nv]
    uu = np.r_[iu:ir]
    h_uu = hess[np.ix_(uu, uu)]
    scale = FORCE_SCALE
    h_qp = 2.0 * h_uu * scale ** 2
    q_map = 2.0 * hess[np.ix_(uu, rest)] @ tp * scale
    norm = 1.0 / np.mean(np.diag(h_qp))
    u_opt = -np.linalg.solve(h_qp, q_map)[:nu] * scale
    return MPCDesign(model=model, horizon=n_h, mode=mode, preview_distance=pd, tail_damping=tail_damping,
                     P=p_ric, K=k_lq,
                     H=h_qp * norm, q_map=q_map * norm, band_u=band[:, uu] * scale, band_p=band[:, rest] @ tp,
                     lq_map=u_opt, road_steps=np.asarray(steps, dtype=np.intp),
                     road_points=np.asarray(points, dtype=np.intp), road_distances=dist,
                     wheel_road=rows(0), tail_steps=k_end)


# ---------------------------------------------------------------------------- Kalman filter
@dataclass(frozen=True, eq=False)
class KalmanFilter:
    """Steady-state Kalman filter ``x^ = x- + L (y - C x-)``, ``x-+ = A x^ + B u``.

    States: the n_x mechanical ones and the road under each wheel [m]; ``init`` maps a first
    measurement to the stationary-prior estimate (Bayes with the passive car's covariance).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    L: np.ndarray
    init: np.ndarray
    measurements: tuple[str, ...]


def _van_loan_noise(f: np.ndarray, qc: np.ndarray, dt: float) -> np.ndarray:
    n = f.shape[0]
    m = np.zeros((2 * n, 2 * n))
    m[:n, :n] = -f
    m[:n, n:] = qc
    m[n:, n:] = f.T
    ev = sla.expm(m * dt)
    q = ev[n:, n:].T @ ev[:n, n:]
    return 0.5 * (q + q.T)


def kalman_filter(model: PredictionModel, *, feedback: str = "filter", road_measured: bool = False,
                  tire_measured: bool = True) -> KalmanFilter:
    """The steady-state filter of the prediction model's car at its speed and period.

    feedback "filter": the strokes, stroke rates, body rates and (``tire_measured``, from the
    accelerations) tyre deflections are measured; "state": the mechanical states.
    road_measured: the road under every wheel too.  The prior covariance is the passive car's.
    """
    if feedback not in FEEDBACKS:
        raise ValueError(f"feedback must be one of {FEEDBACKS}, got {feedback!r}")
    f, g, dt = model.F, model.G, model.dt
    nx, nc = model.A.shape[0], len(model.corners)
    eye = np.eye(f.shape[0])
    nd = model.noise_input
    q_road = model.noise_intensity
    ad, bd = zero_order_hold(f, g, dt)
    qd = _van_loan_noise(f, q_road * nd @ nd.T, dt) + _FORCE_SD ** 2 * bd @ bd.T
    rows, sd, names = [], [], []
    if feedback == "filter":
        st, body = model.sensors["stroke"], model.sensors["body_rate"]
        rows += [st, st @ f, body]
        sd += [_SENSOR_SD["stroke"]] * nc + [_SENSOR_SD["stroke_rate"]] * nc + [_SENSOR_SD["body_rate"]] * len(body)
        names += [f"stroke_{c}" for c in model.corners] + [f"stroke_rate_{c}" for c in model.corners] + \
            list(("heave_rate", "pitch_rate", "roll_rate")[: len(body)])
        if tire_measured:
            rows.append(model.sensors["tire"])
            sd += [_SENSOR_SD["tire"]] * nc
            names += [f"tire_{c}" for c in model.corners]
    else:
        rows.append(eye[:nx])
        sd += [_SENSOR_SD["position"], _SENSOR_SD["velocity"]] * (nx // 2)
        names += list(model.state_names)
    if road_measured:
        rows.append(eye[nx:])
        sd += [_SENSOR_SD["road"]] * nc
        names += list(model.road_names)
    c = np.vstack(rows)
    r = np.diag(np.square(sd))
    pp = sla.solve_discrete_are(ad.T, c.T, qd, r)
    gain = pp @ c.T @ np.linalg.inv(c @ pp @ c.T + r)
    sig = sla.solve_continuous_lyapunov(model.prior, -q_road * nd @ nd.T)
    init = sig @ c.T @ np.linalg.inv(c @ sig @ c.T + r)
    return KalmanFilter(A=ad, B=bd, C=c, L=gain, init=init, measurements=tuple(names))


# ---------------------------------------------------------------------------- MR damper
# The damper model is halfcar_gym.physics.damper's: a damper's vector ``d`` is its damper_vector
# (the kernels' block, then the largest current at index damper.SIZE).
_IMAX = damper.SIZE


@njit(cache=True)
def damper_force(e, de, y1, z, cur, d):
    """:func:`halfcar_gym.physics.damper.stroke_force` for scalars (for tests and tools)."""
    return damper.stroke_force(e, de, y1, z, cur, d)


@njit(cache=True, inline="always")
def _stationary(e, de, y1, z, d, out):
    """Currents in (0, I_max) where the force is stationary (g = N / D, N quadratic, D linear
    in the current); writes them to ``out`` and returns their number (0-2)."""
    imax = d[_IMAX]
    n0, n1, n2, d0, d1 = damper.rational_form(de, y1, z, d)
    qa, qb, qc = n2 * d1, 2.0 * n2 * d0, n1 * d0 - n0 * d1
    k = 0
    if qa != 0.0:
        disc = qb * qb - 4.0 * qa * qc
        if disc >= 0.0:
            sq = math.sqrt(disc)
            for r in ((-qb - sq) / (2.0 * qa), (-qb + sq) / (2.0 * qa)):
                if 0.0 < r < imax:
                    out[k] = r
                    k += 1
    return k


@njit(cache=True, inline="always")
def _band(e, de, y1, z, d):
    """(lowest, highest) force over currents in [0, I_max] at one state."""
    f0 = damper.stroke_force(e, de, y1, z, 0.0, d)
    f1 = damper.stroke_force(e, de, y1, z, d[_IMAX], d)
    lo, hi = min(f0, f1), max(f0, f1)
    st = np.empty(2)
    for k in range(_stationary(e, de, y1, z, d, st)):
        fr = damper.stroke_force(e, de, y1, z, st[k], d)
        lo, hi = min(lo, fr), max(hi, fr)
    return lo, hi


@njit(cache=True)
def force_band(e, de, y1, z, d):
    """The realisable force band (lowest, highest) [N] of one damper at one state."""
    return _band(e, de, y1, z, d)


@njit(cache=True, inline="always")
def _current(force, e, de, y1, z, d):
    """The current in [0, I_max] whose force is closest to ``force`` (the smallest on ties)."""
    imax = d[_IMAX]
    t = -d[1] * e - force               # g(I) = t
    n0, n1, n2, d0, d1 = damper.rational_form(de, y1, z, d)
    qa, qb, qc = n2, n1 - t * d1, n0 - t * d0
    cands = np.empty(5)
    cands[0] = imax
    nc = 1 + _stationary(e, de, y1, z, d, cands[1:])
    if qa != 0.0:
        disc = qb * qb - 4.0 * qa * qc
        if disc >= 0.0:
            sq = math.sqrt(disc)
            cands[nc] = (-qb - sq) / (2.0 * qa)
            cands[nc + 1] = (-qb + sq) / (2.0 * qa)
            nc += 2
    elif qb != 0.0:
        cands[nc] = -qc / qb
        nc += 1
    best = 0.0
    err = abs(damper.stroke_force(e, de, y1, z, 0.0, d) - force)
    for k in range(nc):
        c = cands[k]
        if 0.0 < c <= imax:
            er = abs(damper.stroke_force(e, de, y1, z, c, d) - force)
            if er < err or (er == err and c < best):
                best, err = c, er
    return best


@njit(cache=True)
def current_for_force(force, e, de, y1, z, d):
    """Inverse damper model: the current [A] in [0, I_max] that delivers ``force`` [N] (or the
    nearest realisable force) at stroke e, rate de and internal states y1, z."""
    return _current(force, e, de, y1, z, d)


@njit(cache=True)
def force_bands(strokes, state, dparams, out):
    """Force bands of N cars' C dampers into ``out`` (N, 2C) [N]: each corner's lowest and highest
    force, at strokes and rates (N, 2C) (the C strokes, then the C rates) and damper states
    (N, C, 2) (:func:`damper_advance`)."""
    nc = dparams.shape[0]
    for n in range(strokes.shape[0]):
        for c in range(nc):
            out[n, 2 * c], out[n, 2 * c + 1] = _band(strokes[n, c], strokes[n, nc + c], state[n, c, 0],
                                                     state[n, c, 1], dparams[c])


@njit(cache=True)
def currents_for_forces(force, strokes, state, dparams, out):
    """:func:`current_for_force` of N cars' C dampers into ``out`` (N, C) [A], for forces (N, C)
    [N] at strokes and rates (N, 2C) and damper states (N, C, 2)."""
    nc = dparams.shape[0]
    for n in range(force.shape[0]):
        for c in range(nc):
            out[n, c] = _current(force[n, c], strokes[n, c], strokes[n, nc + c], state[n, c, 0], state[n, c, 1],
                                 dparams[c])


@njit(cache=True, inline="always")
def _advance_one(y1, z, e0, de0, e1, de1, cur, d, dt, n_sub):
    """Damper internal states after dt along the cubic Hermite stroke through the end values."""
    k1, k2, beta, gamma, a_bw, nexp = d[0], d[1], d[8], d[9], d[10], d[11]
    al, c1, c2, ic = damper.coefficients(d, 0, cur)
    h = dt / n_sub
    for j in range(n_sub):
        y1k = y1
        zk = z
        ry = np.empty(4)
        rz = np.empty(4)
        for stage in range(4):
            if stage == 0:
                tau, ys, zs = j / n_sub, y1k, zk
            elif stage == 1:
                tau, ys, zs = (j + 0.5) / n_sub, y1k + 0.5 * h * ry[0], zk + 0.5 * h * rz[0]
            elif stage == 2:
                tau, ys, zs = (j + 0.5) / n_sub, y1k + 0.5 * h * ry[1], zk + 0.5 * h * rz[1]
            else:
                tau, ys, zs = (j + 1.0) / n_sub, y1k + h * ry[2], zk + h * rz[2]
            t2 = tau * tau
            t3 = t2 * tau
            e = (2 * t3 - 3 * t2 + 1) * e0 + (t3 - 2 * t2 + tau) * dt * de0 + (-2 * t3 + 3 * t2) * e1 \
                + (t3 - t2) * dt * de1
            de = ((6 * t2 - 6 * tau) * e0 + (3 * t2 - 4 * tau + 1) * dt * de0 + (-6 * t2 + 6 * tau) * e1
                  + (3 * t2 - 2 * tau) * dt * de1) / dt
            _, dy1, dz = damper.mr_damper(e, de, 0.0, 0.0, ys, zs, k1, k2, al, c1, c2, ic, beta, gamma,
                                          a_bw, nexp, 0.0, 0.0)
            ry[stage] = dy1
            rz[stage] = dz
        y1 = y1k + h / 6.0 * (ry[0] + 2.0 * (ry[1] + ry[2]) + ry[3])
        z = zk + h / 6.0 * (rz[0] + 2.0 * (rz[1] + rz[2]) + rz[3])
    return y1, z


@njit(cache=True)
def damper_advance(state, e0, de0, e1, de1, cur, dparams, dt, n_sub):
    """Advance the internal states (N, C, 2) = (y_1 - y_w, z) of the C dampers of N cars by dt [s].

    The stroke runs along the cubic Hermite curve through (e0, de0) and (e1, de1) (N, C) [m, m/s];
    ``cur`` (N, C) the currents [A] over the period; RK4 with ``n_sub`` sub-steps.
    """
    for n in range(state.shape[0]):
        for c in range(state.shape[1]):
            state[n, c, 0], state[n, c, 1] = _advance_one(state[n, c, 0], state[n, c, 1], e0[n, c], de0[n, c],
                                                          e1[n, c], de1[n, c], cur[n, c], dparams[c], dt, n_sub)


@njit(cache=True)
def _horizon_bands(state, pred, cur, dparams, dt, n_sub, lo, hi):
    """Force bands (N_h, C) of one car along predicted strokes/rates ``pred`` (N_h, 2C)."""
    n_h, nc = lo.shape
    for c in range(nc):
        y1, z = state[c, 0], state[c, 1]
        for k in range(n_h):
            e, de = pred[k, c], pred[k, nc + c]
            lo[k, c], hi[k, c] = _band(e, de, y1, z, dparams[c])
            if k + 1 < n_h:
                y1, z = _advance_one(y1, z, e, de, pred[k + 1, c], pred[k + 1, nc + c], cur[c], dparams[c], dt,
                                     n_sub)


@njit(cache=True)
def _filter_step(xh, u_prev, y, fresh, a, b, c, gain, init):
    """Kalman filter update of N cars in place (every product summed in index order, per row)."""
    n, nx = xh.shape
    ny = y.shape[1]
    xp = np.empty(nx)
    inn = np.empty(ny)
    for i in range(n):
        if fresh[i]:
            for j in range(nx):
                acc = 0.0
                for k in range(ny):
                    acc += init[j, k] * y[i, k]
                xh[i, j] = acc
            continue
        for j in range(nx):
            acc = 0.0
            for k in range(nx):
                acc += a[j, k] * xh[i, k]
            for k in range(b.shape[1]):
                acc += b[j, k] * u_prev[i, k]
            xp[j] = acc
        for j in range(ny):
            acc = 0.0
            for k in range(nx):
                acc += c[j, k] * xp[k]
            inn[j] = y[i, j] - acc
        for j in range(nx):
            acc = 0.0
            for k in range(ny):
                acc += gain[j, k] * inn[k]
            xh[i, j] = xp[j] + acc


@njit(cache=True)
def _qp_data(par, guess, q_map, band_u, band_p, strokes, dstate, cur, dparams, dt, n_sub, semi, q, lo, hi):
    """q = q_map par and, for the MR car, the force bands along the predicted strokes (one car)."""
    for j in range(q.shape[0]):
        acc = 0.0
        for k in range(par.shape[0]):
            acc += q_map[j, k] * par[k]
        q[j] = acc
    if not semi:
        return
    n_h, nc = lo.shape
    m = 2 * nc
    pred = np.empty((n_h, m))
    for j in range(m * n_h):
        acc = 0.0
        for k in range(guess.shape[0]):
            acc += band_u[j, k] * guess[k]
        for k in range(par.shape[0]):
            acc += band_p[j, k] * par[k]
        pred[j // m, j % m] = acc
    for k in range(m):
        pred[0, k] = strokes[k]
    _horizon_bands(dstate, pred, cur, dparams, dt, n_sub, lo, hi)
    for j in range(n_h):
        for c in range(nc):
            lo[j, c] /= FORCE_SCALE
            hi[j, c] /= FORCE_SCALE


# ---------------------------------------------------------------------------- runtime
class MPCController:
    """The MPC of N cars at one speed: filter, damper observer, one warm-started OSQP per car.

    ``dampers`` (one per corner) make the constraint the MR damper's band and the output currents
    [A]; without them the output is the force [N], boxed to +-``force_max``.
    """

    def __init__(self, design: MPCDesign, kf: KalmanFilter, n: int, *,
                 dampers: tuple[MRDamperParams, ...] | None = None, force_max: float = math.inf,
                 preview_points: int = 0, damper_substeps: int = 10, osqp_settings: dict | None = None):
        import osqp

        self.design, self.kf, self.n = design, kf, int(n)
        nc = self.n_inputs = design.n_inputs
        self.semi_active = dampers is not None
        if dampers is not None and len(dampers) != nc:
            raise ValueError(f"dampers must hold one MRDamperParams per corner ({nc}), got {len(dampers)}")
        self.dparams = np.stack([damper_vector(d) for d in dampers]) if dampers else np.zeros((nc, damper.SIZE + 1))
        self.force_max = float(force_max)
        self.damper_substeps = int(damper_substeps)
        self.n_points = int(preview_points)
        nh = design.horizon
        self.history = int(design.road_steps.max()) + 1 if design.mode == "preview" else 1
        n_tracks = design.model.n_tracks
        width = n_tracks * max(self.n_points, 1)      # one history row: the samples of each track in turn
        self._flat = np.concatenate([design.road_steps * width + t * max(self.n_points, 1) + design.road_points
                                     for t in range(n_tracks)])
        self._settings = dict(verbose=False, warm_starting=True, polishing=False, eps_abs=1e-4, eps_rel=1e-4,
                              max_iter=400, adaptive_rho=1, adaptive_rho_interval=25, check_termination=10)
        self._settings.update(osqp_settings or {})
        self._p = sp.csc_matrix(np.triu(design.H))
        self._a = sp.identity(nc * nh, format="csc")
        self._osqp = osqp
        self._solvers: list = [None] * self.n
        self._xhat = np.zeros((self.n, kf.A.shape[0]))
        self._f_prev = np.zeros((self.n, nc))
        self._plan = np.zeros((self.n, nc * nh))
        self._dstate = np.zeros((self.n, nc, 2))
        self._strokes = np.zeros((self.n, 2 * nc))
        self._hist = np.zeros((self.n, self.history, width))
        self._fresh = np.ones(self.n, dtype=bool)
        self.status = np.zeros(self.n, dtype=np.int64)   # OSQP status value of each car's last solve
        self.force = np.zeros((self.n, nc))                # each car's last force demand [N], in its band

    def reset(self, mask=None) -> None:
        """Forget the estimates, damper states, road history and plans of all cars (or ``mask``)."""
        rows = slice(None) if mask is None else np.asarray(mask, dtype=bool)
        self._fresh[rows] = True

    def _solver(self, i: int, q, lo, hi):
        s = self._osqp.OSQP()
        s.setup(P=self._p, q=q, A=self._a, l=lo, u=hi, **self._settings)
        self._solvers[i] = s
        return s

    def __call__(self, rows, y, strokes, f_now=None, preview=None, applied=None) -> np.ndarray:
        """Currents [A] (semi-active) or forces [N] (R, C) of the cars ``rows``.

        y (R, m): the filter's measurements (:attr:`KalmanFilter.measurements` without the road
        ones, which come from the preview history); strokes (R, 2C): the corners' strokes [m],
        then their stroke rates [m/s], now; f_now (R, C): the damper forces measured now [N]
        (None: the damper model's forces at the observed internal states); preview (R, T P): the
        preview samples [m] of each track in turn; applied (R, C): the currents [A] or forces [N]
        of the last period.
        """
        idx, fresh, strokes, applied, par, _ = self._estimate(rows, y, strokes, f_now, preview, applied)
        return self._solve(idx, fresh, strokes, applied, par)

    def unconstrained(self, rows, y, strokes, f_now=None, preview=None, applied=None):
        """The unconstrained optimum's first forces ``lq_map @ p`` [N] (R, C) of the cars ``rows``
        (the LQ regulator with preview for a design with the LQ tail) and the damper forces now
        [N] (R, C) (semi-active: measured or from the observer); arguments as for calling."""
        idx, fresh, _, _, par, f_now = self._estimate(rows, y, strokes, f_now, preview, applied)
        self._fresh[idx] = False
        return matmul_rows(par, self.design.lq_map), f_now

    def _estimate(self, rows, y, strokes, f_now, preview, applied):
        """The observer and filter update of the cars ``rows``: (indices, fresh, strokes, applied,
        the QP's parameters p, the damper forces now)."""
        d, kf = self.design, self.kf
        nc = self.n_inputs
        idx = np.asarray(rows)
        r = idx.size
        fresh = self._fresh[idx]
        strokes = np.asarray(strokes, dtype=float).reshape(r, 2 * nc)
        applied = np.asarray(applied, dtype=float).reshape(r, nc)
        # damper observer along the measured strokes
        if self.semi_active:
            ds = self._dstate[idx]
            old = self._strokes[idx]
            damper_advance(ds, old[:, :nc], old[:, nc:], strokes[:, :nc], strokes[:, nc:], applied, self.dparams,
                           d.model.dt, self.damper_substeps)
            ds[fresh] = 0.0
            self._dstate[idx] = ds
            if f_now is None:
                f_now = np.array([[damper_force(strokes[t, c], strokes[t, nc + c], ds[t, c, 0], ds[t, c, 1],
                                                applied[t, c], self.dparams[c]) for c in range(nc)]
                                  for t in range(r)]).reshape(r, nc)
            u_prev = 0.5 * (self._f_prev[idx] + f_now)
            self._f_prev[idx] = f_now
        else:
            u_prev = applied
        self._strokes[idx] = strokes
        if d.mode == "preview":
            h = np.asarray(preview, dtype=float).reshape(r, self._hist.shape[2])
            basis = advance_history(self._hist, idx, h, fresh)[:, self._flat]
            y = np.hstack([y, matmul_rows(basis, d.wheel_road)])
        # filter: predict with the mean force over the last period, then correct
        xh = self._xhat[idx]
        _filter_step(xh, np.ascontiguousarray(u_prev), np.ascontiguousarray(y), fresh, kf.A, kf.B, kf.C, kf.L,
                     kf.init)
        self._xhat[idx] = xh
        nx = d.model.A.shape[0]
        if d.mode == "mean":
            basis = xh[:, nx:]
        par = np.ascontiguousarray(np.hstack([xh[:, :nx], basis]))
        return idx, fresh, strokes, applied, par, f_now

    def _solve(self, idx, fresh, strokes, applied, par) -> np.ndarray:
        """The QPs of the cars ``idx`` at their parameters ``par``: the first currents or forces."""
        d = self.design
        nc = self.n_inputs
        r = idx.size
        nh = d.horizon
        out = np.empty((r, nc))
        q = np.empty(nc * nh)
        lo = np.empty((nh, nc))
        hi = np.empty((nh, nc))
        box = np.full(nc * nh, self.force_max / FORCE_SCALE)
        for t, i in enumerate(idx):
            plan = self._plan[i]
            guess = np.zeros(nc * nh) if fresh[t] else np.r_[plan[nc:], plan[-nc:]]
            _qp_data(par[t], guess, d.q_map, d.band_u, d.band_p, strokes[t], self._dstate[i], applied[t],
                     self.dparams, d.model.dt, self.damper_substeps, self.semi_active, q, lo, hi)
            lo_s, hi_s = (lo.ravel(), hi.ravel()) if self.semi_active else (-box, box)
            s = self._solvers[i]
            if s is None:
                s = self._solver(i, q, lo_s, hi_s)
            else:
                s.update(q=q, l=lo_s, u=hi_s)
            s.warm_start(x=np.clip(guess, lo_s, hi_s))
            res = s.solve(raise_error=False)
            self.status[i] = res.info.status_val
            sol = res.x if np.all(np.isfinite(res.x)) else guess
            sol = np.clip(sol, lo_s, hi_s)
            self._plan[i] = sol
            u0 = sol[:nc] * FORCE_SCALE
            self.force[i] = u0
            if self.semi_active:
                for c in range(nc):
                    out[t, c] = current_for_force(u0[c], strokes[t, c], strokes[t, nc + c], self._dstate[i, c, 0],
                                                  self._dstate[i, c, 1], self.dparams[c])
            else:
                out[t] = u0
        self._fresh[idx] = False
        return out
