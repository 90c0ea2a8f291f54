"""Stationary analysis of the vehicle family: linear models, covariances on two tracks, equivalent
linearization and Monte-Carlo, for any :class:`~halfcar_gym.physics.vehicles.Vehicle`.

The linear model is assembled from the corners as the half car's is (:mod:`halfcar_gym.analysis.linear`):
generalised coordinates q = [body DOFs, wheels], mass matrix diag(M, I_theta, I_phi, m_j), the
stroke of corner j the linear form ``t_j . q`` of its body point above the wheel minus the wheel;
the MR damper's Bouc-Wen law replaced by ``dz/dt = -C_h v - K_h z`` (Eqs. 14-15) with per-corner
coefficients.  Each wheel j has its road state, ``dh_j/dt = -alpha_r V h_j + w_track(t - tau_j)``
(Eqs. 2-3), with the delay tau_j behind the front axle.

The stationary covariance (:func:`covariance`) depends on how the tracks' white noises relate:

* one track, or ``"identical"`` tracks: one noise, at delays 0 and t_w: the half car's delayed
  Lyapunov equation (:func:`halfcar_gym.analysis.covariance.delayed_lyapunov`);
* ``"independent"``: the sum of that solution for each track;
* ``"isotropic"`` (:mod:`halfcar_gym.physics.tracks`): the independent solution plus the tracks'
  cross term ``2 Re int_0^inf Q/(2 pi) gamma(omega / V) [X_L X_R^H + X_R X_L^H] d omega`` with
  ``X_t = (j omega - F)^-1 (D_t,0 + D_t,tw e^{-j omega t_w})``, integrated by adaptive quadrature
  up to where the coherence ``gamma`` has fallen below 1e-12 (it falls exponentially).

:func:`equivalent_linearization` solves the Bouc-Wen coefficients' fixed point (Eqs. 16-19) for
every corner as the half car's does; :func:`monte_carlo` simulates the nonlinear vehicles
(:class:`~halfcar_gym.physics.vehicle_simulator.VehicleBatch`).  SI units throughout.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import integrate
from scipy.special import k1e

from halfcar_gym.analysis.covariance import check_stable, delayed_lyapunov
from halfcar_gym.analysis.linearization import _MIX, _S2P, anderson
from halfcar_gym.physics import vehicles
from halfcar_gym.physics.params import SUB_STEP, RoadParams, check_real
from halfcar_gym.physics.road import road_generators
from halfcar_gym.physics.tracks import TRACKS
from halfcar_gym.physics.vehicle_simulator import VehicleBatch, metric_names, metric_weights

__all__ = ["FamilyModel", "family_model", "covariance", "FamilyResult", "equivalent_linearization", "monte_carlo",
           "MonteCarloResult", "comfort_rms", "SEAT_FACTORS"]

_K_STIFF = 1e4          # K_h of the starting evaluation [s^-1], as for the half car
#: the isotropic cross term is integrated up to where x K1(x) < 1e-12 (x = B sqrt(alpha^2 + kappa^2))
_X_MAX = 32.0


@dataclass(frozen=True, eq=False)
class FamilyModel:
    """``dx/dt = F x + G u + sum_k D_k w_track_k(t - tau_k)``, ``y = C x + D u`` of a vehicle.

    ``F0``, ``E``: F = F0 + sum_i theta_i E[i] with theta the Bouc-Wen coefficients [C_h, K_h] per
    corner (semi-active; E empty for the active model).  ``inputs``: per (track, delay) the input
    vector D over the states.  ``v_rows`` (C, n) the Bouc-Wen relative velocities, ``z_index``
    the z states; outputs ``C`` (rows named ``output_names``, the vehicle's metrics), ``D``.
    """

    vehicle: vehicles.Vehicle
    speed: float
    road: RoadParams
    tracks: str
    F0: np.ndarray
    E: np.ndarray
    G: np.ndarray
    C: np.ndarray
    D: np.ndarray
    inputs: dict[tuple[int, float], np.ndarray]
    v_rows: np.ndarray
    z_index: tuple[int, ...]
    output_names: tuple[str, ...]
    currents: tuple[float, ...] = ()

    @property
    def delay(self) -> float:
        """The wheelbase delay t_w [s] (0 for the quarter car)."""
        return max(tau for _, tau in self.inputs)

    @property
    def noise_intensity(self) -> float:
        """Q = 2 sigma^2 alpha_r V of each track's white noise [m^2/s]."""
        return self.road.white_noise_intensity(self.speed)

    def system_matrix(self, theta=None) -> np.ndarray:
        """F at the coefficients theta (semi-active) or the active model's F."""
        return self.F0 if theta is None or self.E.size == 0 else self.F0 + np.tensordot(theta, self.E, axes=1)


def family_model(veh: vehicles.Vehicle, speed: float, currents=None, *, road: RoadParams | None = None,
                 tracks: str = "isotropic", model: str = "semi-active") -> FamilyModel:
    """The (equivalent-)linear model of ``veh`` at ``speed`` [m/s]: ``model`` "semi-active" at the
    corners' ``currents`` [A] (Eqs. 4-15 per corner) or "active" (passive dampers C_j plus an
    actuator force u_j per corner, inputs G)."""
    v = check_real("speed", speed, 0.0, 1000.0, strict_low=True, unit="m/s")
    rd = road or RoadParams()
    if tracks not in TRACKS:
        raise ValueError(f"tracks must be one of {TRACKS}, got {tracks!r}")
    if model not in ("semi-active", "active"):
        raise ValueError(f"model must be 'semi-active' or 'active', got {model!r}")
    nb, nc = veh.body_dofs, len(veh.corners)
    semi = model == "semi-active"
    cur = tuple(0.0 for _ in range(nc)) if currents is None else tuple(
        check_real(f"currents[{j}]", c, 0.0, veh.corners[j].damper.current_max, unit="A")
        for j, c in enumerate(currents))
    if len(cur) != nc:
        raise ValueError(f"currents must hold one current per corner ({nc}), got {len(cur)}")
    nq = nb + nc
    nv = veh.n_states if semi else 2 * nq
    n = nv + nc                                     # the road state of each wheel last
    road0 = nv
    pos = np.zeros((nq, n))                         # q = pos @ x, dq/dt = vel @ x
    vel = np.zeros((nq, n))
    for i in range(nq):
        pos[i, 2 * i] = 1.0
        vel[i, 2 * i + 1] = 1.0
    mass = np.array([veh.sprung_mass, veh.pitch_inertia, veh.roll_inertia][:nb] +
                    [c.unsprung_mass for c in veh.corners])
    gen = np.zeros((nq, n))
    gen_u = np.zeros((nq, nc))
    fm = np.zeros((n, n))
    e = np.zeros((2 * nc if semi else 0, n, n))
    force_rows, v_rows, z_index = [], np.zeros((nc, n)), []
    corner_t = []
    for j, c in enumerate(veh.corners):
        body = np.zeros(nq)
        body[:nb] = (1.0, c.x, c.y)[:nb]
        wheel = np.zeros(nq)
        wheel[nb + j] = 1.0
        t = body - wheel
        corner_t.append(t)
        h = np.zeros(n)
        h[road0 + j] = 1.0
        if semi:
            d = c.damper
            c1, c2, alpha = d.c1(cur[j]), d.c2(cur[j]), d.alpha(cur[j])
            iy1, iz = nv - 2 * nc + 2 * j, nv - 2 * nc + 2 * j + 1
            y1 = np.zeros(n)
            y1[iy1] = 1.0
            z = np.zeros(n)
            z[iz] = 1.0
            dy1 = (d.k1 * (wheel @ pos - y1) + c1 * (wheel @ vel) + c2 * (body @ vel) - alpha * z) / (c1 + c2)
            u = -d.k2 * (t @ pos) + c2 * (dy1 - body @ vel)               # Eqs. (8)-(9)
            f_body = -c.spring * (t @ pos) + u
            fm[iy1] = dy1
            v_rows[j] = dy1 - wheel @ vel
            e[2 * j, iz] = -v_rows[j]                                    # -C_h v
            e[2 * j + 1, iz] = -z                                        # -K_h z
            z_index.append(iz)
        else:
            u = np.zeros(n)                                              # the actuator force: input j
            f_body = -c.spring * (t @ pos) - c.damping * (t @ vel)
            gen_u[:, j] += t
        force_rows.append(u)
        gen += np.outer(t, f_body)
        gen += np.outer(wheel, -c.tire * (wheel @ pos - h))
    for j, c in enumerate(veh.corners):                                  # anti-roll bars, once per pair
        if c.partner > j:
            dt_ = corner_t[j] - corner_t[c.partner]
            gen -= c.anti_roll * np.outer(dt_, dt_ @ pos)
    acc = gen / mass[:, None]
    acc_u = gen_u / mass[:, None]
    gm = np.zeros((n, nc if not semi else 0))
    for i in range(nq):
        fm[2 * i] = vel[i]
        fm[2 * i + 1] = acc[i]
        if not semi:
            gm[2 * i + 1] = acc_u[i]
    pole = rd.pole_rate(v)
    inputs: dict[tuple[int, float], np.ndarray] = {}
    delays = veh.delays / v
    for j, c in enumerate(veh.corners):
        fm[road0 + j, road0 + j] = -pole
        track = 0 if tracks == "identical" else c.track
        key = (track, float(delays[j]))
        inputs.setdefault(key, np.zeros(n))[road0 + j] = 1.0
    names = metric_names(veh)
    cm = np.zeros((len(names), n))
    dm = np.zeros((len(names), gm.shape[1]))
    cm[:nb] = acc[:nb]
    if not semi:
        dm[:nb] = acc_u[:nb]
    for j in range(nc):
        cm[nb + j] = corner_t[j] @ pos
        cm[nb + nc + j] = pos[nb + j] - np.eye(n)[road0 + j]
        cm[nb + 2 * nc + j] = force_rows[j]
        if not semi:
            dm[nb + 2 * nc + j, j] = 1.0
    return FamilyModel(vehicle=veh, speed=v, road=rd, tracks="identical" if veh.tracks == 1 else tracks,
                       F0=fm, E=e, G=gm, C=cm, D=dm, inputs=inputs, v_rows=v_rows, z_index=tuple(z_index),
                       output_names=names, currents=cur if semi else ())


def _per_track(model: FamilyModel) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Each track's input vectors at delay 0 and at the wheelbase delay."""
    n = model.F0.shape[0]
    tw = model.delay
    out: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    for (track, tau), d in model.inputs.items():
        d0, d1 = out.setdefault(track, (np.zeros(n), np.zeros(n)))
        (d0 if tau == 0.0 else d1)[:] += d
    if tw == 0.0:
        out = {k: (d0 + d1, np.zeros(n)) for k, (d0, d1) in out.items()}
    return out


def covariance(model: FamilyModel, F: np.ndarray | None = None, rows: np.ndarray | None = None) -> np.ndarray:
    """Stationary covariance of the states (or ``rows P rows'``) of the model with system matrix ``F``
    (default the model's own), for its tracks (see the module docstring)."""
    F = model.F0 if F is None else F
    q, tw = model.noise_intensity, model.delay
    parts = _per_track(model)
    p = sum(delayed_lyapunov(F, d0, d1, q, tw, rows=rows) for d0, d1 in parts.values())
    if model.tracks == "isotropic" and len(parts) == 2:
        p = p + _isotropic_cross(model, F, parts, rows)
    return p


def _isotropic_cross(model: FamilyModel, F: np.ndarray, parts, rows) -> np.ndarray:
    """The cross term of the two isotropic tracks (module docstring), by adaptive quadrature."""
    check_stable(F)
    veh, v = model.vehicle, model.speed
    ys = [c.y for c in veh.corners]
    width = max(ys) - min(ys)
    r = np.eye(F.shape[0]) if rows is None else rows
    (l0, l1), (r0, r1) = parts[0], parts[1]
    tw = model.delay
    sww = model.noise_intensity / (2.0 * math.pi)
    a = model.road.alpha_r
    kappa_max = math.sqrt(max((_X_MAX / width) ** 2 - a * a, 0.0))
    wmax = kappa_max * v

    # modal form: (j w - F)^-1 d = V diag(1 / (j w - lam)) V^-1 d, O(n k) per frequency
    lam, vec = np.linalg.eig(F)
    vinv = np.linalg.inv(vec)
    bl0, bl1, br0, br1 = (vinv @ d for d in (l0, l1, r0, r1))
    rv = r @ vec

    def integrand(w: float) -> np.ndarray:
        ex = np.exp(-1j * w * tw)
        res = 1.0 / (1j * w - lam)
        xl = rv @ ((bl0 + bl1 * ex) * res)
        xr = rv @ ((br0 + br1 * ex) * res)
        s = np.outer(xl, xr.conj())
        x = width * math.sqrt(a * a + (w / v) ** 2)
        g = x * float(k1e(x)) * math.exp(-x)                      # isotropic_coherence(w / V)
        return (2.0 * sww * g) * (s + s.conj().T).real          # omega and -omega together

    pts = sorted({float(x) for x in np.abs(lam.imag)} | {float(x) for x in np.abs(lam)})
    edges = [0.0, *[p for p in pts if 0.0 < p < wmax], wmax]
    total = np.zeros((r.shape[0], r.shape[0]))
    for lo, hi in zip(edges[:-1], edges[1:]):
        if hi > lo:
            total += integrate.quad_vec(integrand, lo, hi, epsrel=1e-8, epsabs=0.0, limit=2000)[0]
    return 0.5 * (total + total.T)


# ---------------------------------------------------------------------------- equivalent linearization
@dataclass(frozen=True, eq=False)
class FamilyResult:
    """Stationary statistics of a vehicle (SI units): ``rms`` per metric (its ``output_names``), J
    (Eq. 26 with :func:`halfcar_gym.physics.vehicle_simulator.metric_weights`), the Bouc-Wen coefficients
    [C_h, K_h] per corner, the fixed point's evaluations, convergence and residual."""

    rms: dict[str, float]
    J: float
    coefficients: np.ndarray
    iterations: int
    converged: bool
    residual: float
    model: FamilyModel = field(repr=False)
    state_covariance: np.ndarray = field(repr=False)


def _result(model: FamilyModel, F, theta, iterations, converged, residual) -> FamilyResult:
    p = covariance(model, F)
    cov = model.C @ p @ model.C.T
    rms = {k: math.sqrt(max(float(cov[i, i]), 0.0)) for i, k in enumerate(model.output_names)}
    j = float(np.dot(metric_weights(model.vehicle), [rms[k] ** 2 for k in model.output_names]))
    return FamilyResult(rms, j, np.asarray(theta, dtype=float), iterations, converged, residual, model, p)


def equivalent_linearization(veh: vehicles.Vehicle, speed: float, currents=None, *, road: RoadParams | None = None,
                             tracks: str = "isotropic", model: str = "semi-active", tol: float = 1e-6,
                             max_iterations: int = 50, memory: int = 3) -> FamilyResult:
    """Stationary response of ``veh`` at ``speed`` [m/s] and the corners' ``currents`` [A]: the
    semi-active model by equivalent linearization of every corner's Bouc-Wen law (the half car's
    fixed point and Anderson solver), the active model (passive, zero actuator force) exactly."""
    fm = family_model(veh, speed, currents, road=road, tracks=tracks, model=model)
    if model == "active":
        return _result(fm, fm.F0, np.zeros(0), 0, True, 0.0)
    nc = len(veh.corners)
    n = fm.F0.shape[0]
    rows = np.zeros((2 * nc, n))
    for j in range(nc):
        rows[2 * j] = fm.v_rows[j]
        rows[2 * j + 1, fm.z_index[j]] = 1.0
    dampers = [c.damper for c in veh.corners]

    def gmap(theta):
        cov = covariance(fm, fm.system_matrix(theta), rows)
        g = np.empty(2 * nc)
        for j, d in enumerate(dampers):
            sv = math.sqrt(max(float(cov[2 * j, 2 * j]), 0.0))
            sz = math.sqrt(max(float(cov[2 * j + 1, 2 * j + 1]), 0.0))
            evz = float(cov[2 * j, 2 * j + 1])
            if not (sv > 0.0 and sz > 0.0):
                raise FloatingPointError("zero Bouc-Wen variance: the linearization is undefined")
            g[2 * j] = _S2P * (d.gamma * evz / sv + d.beta * sz) - d.a_bw            # Eqs. (16)-(19)
            g[2 * j + 1] = _S2P * (d.gamma * sv + d.beta * evz / sz)
        return g, None

    start = np.ravel([(-0.5 * d.a_bw, _K_STIFF) for d in dampers])
    g, _ = gmap(start)
    x0 = np.ravel([(-0.5 * d.a_bw, g[2 * j + 1]) for j, d in enumerate(dampers)])
    mix = np.tile(_MIX[:2], nc)
    theta, _, _, evaluations, converged, residual = anderson(gmap, x0, mix, tol, max_iterations, memory, 1)
    return _result(fm, fm.system_matrix(theta), theta, evaluations, converged, residual)


# ---------------------------------------------------------------------------- ride comfort
#: ISO 2631-1 seat-surface factors k of the rotational axes [m/rad] (Table 1): roll r_x, pitch r_y
SEAT_FACTORS = {"roll": 0.63, "pitch": 0.40}
_COMFORT = (("heave_acc", "heave_acc_wk", "Wk"), ("pitch_acc", "pitch_acc_we", "We"), ("roll_acc", "roll_acc_we", "We"))


def comfort_rms(result: FamilyResult) -> dict[str, float]:
    """ISO 2631-1 ride comfort of a linearized vehicle (:mod:`halfcar_gym.analysis.comfort`): the
    Wk-weighted heave acceleration at the centre of gravity [m/s^2], the We-weighted pitch and roll
    accelerations [rad/s^2] where the body has them, each exact (the weighting's states appended to
    the model, its covariance on the vehicle's tracks), and ``seat_total`` [m/s^2], the point
    vibration total value ``sqrt(a_wz^2 + (k_pitch a_wpitch)^2 + (k_roll a_wroll)^2)`` with the
    seat-surface factors :data:`SEAT_FACTORS`."""
    from halfcar_gym.analysis.comfort import weighting_filter

    m = result.model
    F = m.system_matrix(result.coefficients)
    n = F.shape[0]
    out: dict[str, float] = {}
    for metric, name, weighting in _COMFORT:
        if metric not in m.output_names:
            continue
        row = m.C[m.output_names.index(metric)]
        wf = weighting_filter(weighting)
        k = wf.order
        fa = np.zeros((n + k, n + k))
        fa[:n, :n] = F
        fa[n:, :n] = np.outer(wf.B, row)
        fa[n:, n:] = wf.A
        aug = FamilyModel(**{**m.__dict__, "F0": fa, "E": np.zeros((0, n + k, n + k)),
                             "inputs": {key: np.concatenate([d, np.zeros(k)]) for key, d in m.inputs.items()}})
        var = covariance(aug, fa, np.concatenate([wf.D * row, wf.C])[None, :])
        out[name] = math.sqrt(max(float(var[0, 0]), 0.0))
    out["seat_total"] = math.sqrt(out["heave_acc_wk"] ** 2 + (SEAT_FACTORS["pitch"] * out.get("pitch_acc_we", 0.0)) ** 2
                                  + (SEAT_FACTORS["roll"] * out.get("roll_acc_we", 0.0)) ** 2)
    return out


# ---------------------------------------------------------------------------- Monte-Carlo
@dataclass(frozen=True)
class MonteCarloResult:
    """rms per metric over the roads and its 95 % half-width (from the spread between roads) [SI]."""

    rms: dict[str, float]
    ci95: dict[str, float]
    realizations: int


def monte_carlo(veh: vehicles.Vehicle, speed: float, currents=None, *, road: RoadParams | None = None,
                tracks: str = "isotropic", model: str = "semi-active", realizations: int = 8,
                duration: float = 30.0, transient: float = 5.0, seed: int = 0, dt: float = SUB_STEP,
                substeps: int = 10) -> MonteCarloResult:
    """The nonlinear vehicles on ``realizations`` roads (the benchmark's road seeds), constant
    currents (or zero actuator force): each road's mean square over ``duration`` s after
    ``transient`` s; the rms is the root of their mean."""
    nc = len(veh.corners)
    batch = VehicleBatch(veh, int(realizations), model=model, road=road, tracks=tracks, dt=dt, substeps=substeps,
                         min_speed=speed)
    batch.reset(speed, road_generators(seed, 0, int(realizations)))
    act = np.broadcast_to(np.asarray(np.zeros(nc) if currents is None else currents, dtype=float),
                          (batch.n, nc)).copy()
    period = dt * substeps
    skip, steps = int(round(transient / period)), int(round(duration / period))
    acc = np.zeros_like(batch.mean_square)
    for k in range(skip + steps):
        ms = batch.step(act)
        if k >= skip:
            acc += ms
    if batch.diverged.any():
        raise FloatingPointError(f"the simulation diverged on {int(batch.diverged.sum())} roads")
    per_road = acc / steps
    mean = per_road.mean(axis=0)
    half = 1.96 * per_road.std(axis=0, ddof=1) / math.sqrt(batch.n) if batch.n > 1 else np.full(mean.shape, np.inf)
    rms = np.sqrt(mean)
    names = batch.names
    # the rms's half-width from the mean square's (delta method)
    return MonteCarloResult({k: float(rms[i]) for i, k in enumerate(names)},
                            {k: float(half[i] / (2.0 * rms[i])) if rms[i] > 0 else 0.0 for i, k in enumerate(names)},
                            batch.n)
