"""H-infinity synthesis with limited state feedback and road preview (paper section 5).

Design on the active model of :func:`halfcar_gym.analysis.linear.active_model` (8 vehicle states plus the
road states h_f, h_r; inputs: actuator forces [N]):

* **Performance index** (26)-(27): the output ``z = C_yu x + D_yu u`` stacks the eight metrics
  of :data:`halfcar_gym.physics.metrics.METRIC_NAMES` scaled by ``sqrt(rho_i)``, so that
  ``J = E[z' z]``; ``A = C_yu' C_yu``, ``B = D_yu' D_yu`` and the cross weight
  ``N = C_yu' D_yu``.  J2 is the pitch *acceleration* and its row divides by I (notes).
* **State feedback** from the Riccati equation (32),
  ``S (F - G B^-1 N') + (F - G B^-1 N')' S - S (G B^-1 G' - Gamma^-2 D D') S
  + A - N B^-1 N' = 0`` with ``D = [D1, D2]``; gain ``C_a = B^-1 (N' + G' S)`` (Eq. 31).
  ``Gamma_min`` is found by bisection (smallest bound with a stabilising solution S >= 0);
  the design uses ``Gamma = margin * Gamma_min`` (margin 1.1 by default).  As Gamma grows the
  design becomes the LQ regulator.
* **Preview feedforward** in the corrected form of the notes (the printed
  ``C_b = -B^-1 N'`` is a misprint): ``u_ff = -B^-1 G' r(t)``,
  ``r(t) = int_0^tp exp(Ac' s) S D1 w(t+s) ds + int_0^T2 exp(Ac' s) S D2 w(t+s-t_w) ds``,
  ``tp = P_D / V`` and ``T2 = tp + t_w`` (the rear's wheelbase preview; ``rear_preview=False``
  gives ``T2 = tp``).  w is not observed pointwise; the integrals are Stieltjes integrals of
  the previewed road, ``w ds = dh + alpha_r V h ds = dh + alpha_r h dd`` (d: distance along the
  road), evaluated exactly for a road that is linear between the samples.  The rear's road
  is the front's road delayed by t_w, so both terms act on one vector of road samples at
  distances ``d`` relative to the front wheel: the front term on ``0 <= d <= P_D``, the rear
  term on ``-(a+b) <= d <= P_D``.
* **Adjoint matrix Ac**: by default the paper's Eq. (30), the closed loop ``Ac = F - G C_a``
  (``adjoint="closed-loop"``); ``adjoint="worst-case"`` uses the game's adjoint
  ``F - G C_a + Gamma^-2 D D' S``.  At Gamma = inf both equal the LQ preview solution.
* **Limited state feedback** (Eqs. 33-35): the H-infinity filter
  ``dx^/dt = F x^ + G u + L (psi - C_m x^)``, ``L = P C_m' R^-1``, from the measured front and
  rear suspension strokes and stroke rates (``R = 1e-3 I``), P from
  ``F P + P F' - P (C_m' R^-1 C_m - Gamma^-2 C_yu' C_yu) P + Q (D1 D1' + D2 D2') = 0``.
  By default (``filter_noise="delayed"``) the noise term of Eq. (35) keeps the delayed cross
  terms: ``Q (D1 D1' + D2 D2') + Q (Phi D1 D2' + D2 D1' Phi')``, ``Phi = exp((F - G C_a) t_w)``
  (Eq. 36), the exact driving term of the covariance of the loop without preview (A.13).
  That term is indefinite, so P is the stabilising solution of Eq. (35) without the
  requirement P >= 0, provided the error dynamics F - L C_m are stable.
  ``filter_noise="appendix-c"`` adds Appendix C's ``P1 D1' + D1 P1' + P2 D2' + D2 P2'`` for the
  preview ``filter_preview`` (:func:`delayed_noise_term`); with the paper's data Eq. (35) then has
  no positive semi-definite stabilising solution (the term is indefinite), and the design says
  so.  ``filter_noise="independent"`` treats w(t) and w(t - t_w) as
  independent white noises.  The control is ``u = -C_a x^ + u_ff``.

The loop's stationary response is in :mod:`halfcar_gym.control.hinf.closed_loop`, the controller
that runs it at a control period in :mod:`halfcar_gym.control.hinf.controller`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.linalg as sla

from halfcar_gym.analysis.linear import LinearModel, active_model
from halfcar_gym.control.sampling import zero_order_hold
from halfcar_gym.physics.metrics import METRIC_NAMES, weight_vector
from halfcar_gym.physics.params import RoadParams, VehicleParams, check_real

#: Measurements of the limited state feedback (section 5.2): strokes [m], stroke rates [m/s].
MEASUREMENT_NAMES: tuple[str, ...] = ("stroke_front", "stroke_rear", "stroke_rate_front",
                                      "stroke_rate_rear")
ADJOINTS = ("closed-loop", "worst-case")
FILTER_NOISES = ("delayed", "appendix-c", "independent")
FEEDBACKS = ("filter", "state")


# ---------------------------------------------------------------------------- index and Riccati
@dataclass(frozen=True, eq=False)
class IndexMatrices:
    """Eq. (27): ``z = Cz x + Dz u`` with ``J = E[z'z]``; A = Cz'Cz, B = Dz'Dz, N = Cz'Dz."""

    Cz: np.ndarray
    Dz: np.ndarray
    A: np.ndarray
    B: np.ndarray
    N: np.ndarray
    weights: np.ndarray


def index_matrices(model: LinearModel, weights=None) -> IndexMatrices:
    """Weighted output rows of the eight metrics (sqrt(rho_i) per row), Eqs. (26)-(27), App. B."""
    w = weight_vector(weights)
    if np.any(w < 0):
        raise ValueError(f"weights must be non-negative, got {w}")
    rows = [model.output_index(k) for k in METRIC_NAMES]
    sq = np.sqrt(w)[:, None]
    cz = sq * model.C[rows]
    dz = sq * model.D[rows]
    b = dz.T @ dz
    if np.linalg.eigvalsh(b).min() <= 0:
        raise ValueError("weights must make B = D_yu' D_yu positive definite (rho7, rho8 > 0 or "
                         "rho1, rho2 > 0)")
    return IndexMatrices(cz, dz, cz.T @ cz, b, cz.T @ dz, w)


def measurement_matrix(model: LinearModel) -> np.ndarray:
    """C_m of Eq. (28): front/rear strokes and their rates (rate row = stroke row times F)."""
    cs = model.C[[model.output_index("stroke_front"), model.output_index("stroke_rear")]]
    if np.abs(cs @ model.G).max() > 0:
        raise ValueError("model: stroke rows must not depend on the input")
    return np.vstack([cs, cs @ model.F])


def _stabilising_solution(a: np.ndarray, m: np.ndarray, q: np.ndarray, psd: bool = True) -> np.ndarray | None:
    """Stabilising X >= 0 of ``X a + a' X - X m X + q = 0`` via the Hamiltonian, or None.

    None when the Hamiltonian has eigenvalues on the imaginary axis, the stable subspace is
    not a graph, or X is not positive semi-definite (the H-infinity bound is then too small;
    ``psd=False`` skips that last test, for an indefinite q).
    """
    n = a.shape[0]
    ham = np.block([[a, -m], [-q, -a.T]])
    ev = np.linalg.eigvals(ham)
    if not np.all(np.isfinite(ev)):
        return None
    scale = max(np.abs(ev).max(), 1e-300)
    if np.min(np.abs(ev.real)) < 1e-10 * scale:
        return None
    try:
        _, u, sdim = sla.schur(ham, sort="lhp")
    except (np.linalg.LinAlgError, ValueError):
        return None
    if sdim != n:
        return None
    u11, u21 = u[:n, :n], u[n:, :n]
    if np.linalg.cond(u11) > 1e12:
        return None
    x = np.linalg.solve(u11.T, u21.T).T
    x = 0.5 * (x + x.T)
    e = np.linalg.eigvalsh(x)
    if psd and e.min() < -1e-8 * max(abs(e.max()), 1e-300):
        return None
    resid = x @ a + a.T @ x - x @ m @ x + q
    if np.abs(resid).max() > 1e-6 * max(np.abs(q).max(), np.abs(x @ m @ x).max(), 1e-300):
        return None
    return x


def _gamma_term(gamma: float) -> float:
    return 0.0 if math.isinf(gamma) else gamma ** -2


def _check_gamma(gamma: float) -> float:
    g = float(gamma)
    if not g > 0:
        raise ValueError(f"gamma must be positive (inf allowed), got {gamma!r}")
    return g


def _control_riccati(model: LinearModel, ix: IndexMatrices, gamma: float) -> np.ndarray | None:
    f, g = model.F, model.G
    d = np.column_stack([model.D1, model.D2])
    bi_nt = np.linalg.solve(ix.B, ix.N.T)
    a = f - g @ bi_nt                                                       # Eq. (32)
    m = g @ np.linalg.solve(ix.B, g.T) - _gamma_term(gamma) * d @ d.T
    q = ix.A - ix.N @ bi_nt
    return _stabilising_solution(a, m, 0.5 * (q + q.T))


def solve_control_riccati(model: LinearModel, gamma: float, weights=None) -> np.ndarray:
    """S of Eq. (32) for the bound ``gamma`` (inf: the LQ Riccati); ValueError if none exists."""
    gamma = _check_gamma(gamma)
    s = _control_riccati(model, index_matrices(model, weights), gamma)
    if s is None:
        raise ValueError(f"gamma = {gamma} is below Gamma_min: Eq. (32) has no stabilising S >= 0")
    return s


def _filter_riccati(model: LinearModel, ix: IndexMatrices, cm: np.ndarray, r: np.ndarray,
                    gamma: float, q: np.ndarray | None = None) -> np.ndarray | None:
    """P of Eq. (35) for the noise term q (None: independent w(t), w(t - t_w)), or None.

    A given q holds the delayed cross terms and is indefinite: P need not be positive
    semi-definite then, but the estimation error dynamics F - L C_m must be stable.
    """
    indefinite = q is not None
    if q is None:
        q = model.noise_intensity * (np.outer(model.D1, model.D1) + np.outer(model.D2, model.D2))
    m = cm.T @ np.linalg.solve(r, cm) - _gamma_term(gamma) * ix.A          # Eq. (35)
    p = _stabilising_solution(model.F.T, 0.5 * (m + m.T), 0.5 * (q + q.T), psd=not indefinite)
    if p is not None and indefinite:
        if np.linalg.eigvals(model.F - p @ cm.T @ np.linalg.solve(r, cm)).real.max() >= 0:
            return None
    return p


def _integral_exp_sandwich(a: np.ndarray, m: np.ndarray, b: np.ndarray, t: float) -> np.ndarray:
    """``int_0^t exp(a s) m exp(b s) ds`` via the Kronecker sum (vec(e^(as) m e^(bs)) = e^(Ks) vec m)."""
    if t <= 0:
        return np.zeros_like(m)
    n, k = m.shape
    ks = np.kron(np.eye(k), a) + np.kron(b.T, np.eye(n))
    big = np.zeros((2 * n * k, 2 * n * k))
    big[:n * k, :n * k] = ks
    big[:n * k, n * k:] = np.eye(n * k)
    e = sla.expm(big * t)
    return (e[:n * k, n * k:] @ m.reshape(-1, order="F")).reshape(n, k, order="F")


def delayed_noise_term(model: LinearModel, K: np.ndarray, S: np.ndarray, Ac: np.ndarray, B: np.ndarray,
                       preview_distance: float = 0.0, rear_preview: bool = True) -> np.ndarray:
    """Noise term of Eq. (35) with the delayed cross terms (n, n) [SI]: the driving term of the
    state covariance of the loop ``x' = (F - G C_a) x + G u_ff + D1 w(t) + D2 w(t - t_w)``.

    ``Q (D1 D1' + D2 D2') + Q (Phi D1 D2' + D2 D1' Phi') + P1 D1' + D1 P1' + P2 D2' + D2 P2'``,
    ``Phi(s) = exp((F - G C_a) s)`` (Eq. 36).  Appendix C: the feedforward at t - s holds w(t)
    through the kernel ``C_b exp(Ac' s) S D1`` (front, s <= tp) or, for the rear term,
    ``C_b exp(Ac' (s + t_w)) S D2``; so ``P1 = Q [Y(tp) S D1 + Y(T2 - t_w) exp(Ac' t_w) S D2]`` and
    ``P2 = Q [Phi(t_w) Y(tp) S D1 + Y(T2) S D2]`` with ``Y(T) = int_0^T Phi(s) G C_b exp(Ac' s) ds``,
    ``C_b = -B^-1 G'``, tp = P_D / V, T2 = tp + t_w (tp without the rear's wheelbase preview).
    Without preview (P_D = 0, ``rear_preview=False``) the Lyapunov equation with this term gives
    the exact state covariance; with preview the feedforward is a coloured input and P1, P2 do
    not account for it (tests measure the gap).
    """
    q, d1, d2, tw = model.noise_intensity, model.D1, model.D2, model.delay
    acl = model.F - model.G @ K
    phi_w = sla.expm(acl * tw)
    term = q * (np.outer(d1, d1) + np.outer(d2, d2) + np.outer(phi_w @ d1, d2) + np.outer(d2, phi_w @ d1))
    tp = float(preview_distance) / model.speed
    t2 = tp + tw if rear_preview else tp
    if tp <= 0 and t2 <= 0:
        return term
    gcb = -model.G @ np.linalg.solve(B, model.G.T)
    sd1, sd2 = S @ d1, S @ d2
    y_tp = _integral_exp_sandwich(acl, gcb, Ac.T, tp)
    p1 = y_tp @ sd1
    p2 = phi_w @ (y_tp @ sd1) + _integral_exp_sandwich(acl, gcb, Ac.T, t2) @ sd2
    if t2 > tw:
        p1 = p1 + _integral_exp_sandwich(acl, gcb, Ac.T, t2 - tw) @ (sla.expm(Ac.T * tw) @ sd2)
    p1, p2 = q * p1, q * p2
    return term + np.outer(p1, d1) + np.outer(d1, p1) + np.outer(p2, d2) + np.outer(d2, p2)


def solve_filter_riccati(model: LinearModel, gamma: float, weights=None,
                         noise: float = 1e-3) -> np.ndarray:
    """P of Eq. (35) with R = noise * I [SI] and independent w(t), w(t - t_w); ValueError if
    no stabilising P >= 0 exists."""
    gamma = _check_gamma(gamma)
    noise = check_real("noise", noise, 0.0, strict_low=True)
    cm = measurement_matrix(model)
    p = _filter_riccati(model, index_matrices(model, weights), cm, noise * np.eye(len(cm)), gamma)
    if p is None:
        raise ValueError(f"gamma = {gamma} is too small for the filter Riccati equation (35)")
    return p


def _bisect(admissible, rtol: float) -> float:
    """Smallest positive gamma with admissible(gamma), by geometric bisection."""
    hi = 1.0
    while not admissible(hi):
        hi *= 10.0
        if hi > 1e12:
            raise ValueError("no admissible gamma below 1e12")
    lo = hi / 10.0
    while admissible(lo):
        hi, lo = lo, lo / 10.0
        if lo < 1e-12:
            return hi
    while hi / lo > 1.0 + rtol:
        mid = math.sqrt(lo * hi)
        if admissible(mid):
            hi = mid
        else:
            lo = mid
    return hi


def gamma_min(model: LinearModel, weights=None, *, rtol: float = 1e-4) -> float:
    """Gamma_min of the state-feedback problem (32), bisection to relative accuracy ``rtol``."""
    ix = index_matrices(model, weights)
    return _bisect(lambda g: _control_riccati(model, ix, g) is not None, rtol)


def modal_form(a: np.ndarray, name: str):
    """(lam, V, V^-1) of ``a = V diag(lam) V^-1``; ValueError naming ``name`` if V is ill-conditioned."""
    lam, vec = np.linalg.eig(a)
    if np.linalg.cond(vec) > 1e10:
        raise ValueError(f"{name} is too close to defective for the modal frequency response")
    return lam, vec, np.linalg.inv(vec)


# ---------------------------------------------------------------------------- designs
@dataclass(frozen=True, eq=False)
class HinfFilter:
    """The H-infinity filter of Eqs. (33)-(35).

    P (n, n) error covariance bound, L (n, 4) gain, Cm (4, n), R (4, 4) [SI];
    gamma_min: smallest bound for which Eq. (35) has a solution; noise_model: one of
    FILTER_NOISES; preview: (P_D [m], rear_preview) of the "appendix-c" terms.
    """

    P: np.ndarray
    L: np.ndarray
    Cm: np.ndarray
    R: np.ndarray
    gamma: float
    gamma_min: float
    measurement_names: tuple[str, ...] = MEASUREMENT_NAMES
    noise_model: str = "delayed"
    preview: tuple[float, bool] = (0.0, True)

    def discretize(self, model: LinearModel, dt: float):
        """Zero-order-hold discretisation over ``dt`` [s] of Eq. (33) with ``u`` and ``psi`` held.

        Returns (Phi, Gamma_u, Gamma_psi): x^[k+1] = Phi x^[k] + Gamma_u u[k] + Gamma_psi psi[k].
        """
        dt = check_real("dt", dt, 0.0, strict_low=True)
        phi, gam = zero_order_hold(model.F - self.L @ self.Cm, np.column_stack([model.G, self.L]), dt)
        m = model.G.shape[1]
        return phi, gam[:, :m], gam[:, m:]


@dataclass(frozen=True, eq=False)
class PreviewFeedforward:
    """``u_ff = gain @ h`` [N] with h the road heights [m] at ``distances`` [m] from the front wheel.

    distances ascend; negative values lie behind the front wheel (already passed; the rear
    term needs them down to -(a + b)).  The road is taken linear between samples.
    """

    distances: np.ndarray
    gain: np.ndarray
    preview_distance: float
    rear_preview: bool

    def __call__(self, heights) -> np.ndarray:
        """Feedforward forces (front, rear) [N] for heights (P,) or a batch (..., P)."""
        h = np.asarray(heights, dtype=float)
        if h.shape[-1] != self.distances.size:
            raise ValueError(f"heights must have {self.distances.size} samples in the last axis, "
                             f"got shape {h.shape}")
        return h @ self.gain.T


@dataclass(frozen=True, eq=False)
class HinfController:
    """An H-infinity design at one speed (section 5).

    K: C_a of Eq. (31) (2, n) [N per state unit]; S: Riccati solution of Eq. (32);
    Ac: the adjoint matrix used by the preview (see ``adjoint``); gamma = margin * gamma_min
    (or the requested bound); filter: the limited-state-feedback H-infinity filter.
    """

    model: LinearModel
    index: IndexMatrices
    gamma: float
    gamma_min: float
    margin: float
    S: np.ndarray
    K: np.ndarray
    Ac: np.ndarray
    adjoint: str
    filter: HinfFilter | None = field(default=None)

    @property
    def speed(self) -> float:
        """V [m s^-1]."""
        return self.model.speed

    @property
    def wheelbase(self) -> float:
        """a + b [m]."""
        return self.model.speed * self.model.delay

    def kernel_vectors(self):
        """The projection -B^-1 G' (2, n) and the columns S D1, S D2 (n, 2) of the preview."""
        proj = -np.linalg.solve(self.index.B, self.model.G.T)
        sd = np.column_stack([self.S @ self.model.D1, self.S @ self.model.D2])
        return proj, sd

    def horizons(self, preview_distance: float, rear_preview: bool) -> tuple[float, float]:
        """(tp, T2) [s]: the front's preview time P_D / V and the rear's, tp + t_w (tp without
        the rear's wheelbase preview)."""
        tp = preview_distance / self.speed
        return tp, (tp + self.model.delay) if rear_preview else tp

    def _kernel_function(self, proj: np.ndarray, sd: np.ndarray):
        """s -> -B^-1 G' exp(Ac' s) S D_c for an array of times s [s]: (2, len(s))."""
        try:
            lam, vec, inv = modal_form(self.Ac.T, "the adjoint matrix Ac'")
        except ValueError:
            def slow(s, c):
                return np.stack([proj @ (sla.expm(self.Ac.T * t) @ sd[:, c]) for t in s], axis=1)
            return slow
        pv = proj @ vec
        coef = inv @ sd

        def fast(s, c):
            return ((pv * coef[:, c]) @ np.exp(np.outer(lam, s))).real
        return fast

    def feedforward(self, preview_distance: float, *, rear_preview: bool = True,
                    spacing: float = 0.05, distances=None, nodes: int = 4) -> PreviewFeedforward:
        """The discretised preview kernel for look-ahead ``preview_distance`` = P_D [m].

        ``distances`` (ascending, relative to the front wheel [m]) must cover the kernel's
        support, [-(a+b), P_D] (or [-(a+b), -(a+b) + P_D] and [0, P_D] without the rear's
        wheelbase preview); by default a grid of about ``spacing`` [m] that contains 0 and P_D.
        Each segment is integrated with ``nodes``-point Gauss-Legendre quadrature.
        """
        pd = check_real("preview_distance", preview_distance, 0.0)
        wb = self.wheelbase
        if distances is None:
            spacing = check_real("spacing", spacing, 0.0, strict_low=True)
            back = np.linspace(-wb, 0.0, max(1, math.ceil(wb / spacing)) + 1)
            ahead = np.linspace(0.0, pd, max(1, math.ceil(pd / spacing)) + 1) if pd > 0 else np.zeros(1)
            d = np.unique(np.concatenate([back, ahead]))
        else:
            d = np.asarray(distances, dtype=float)
            if d.ndim != 1 or d.size < 2 or np.any(np.diff(d) <= 0):
                raise ValueError("distances must be a strictly ascending 1-D array of >= 2 points")
            if d[0] > -wb + 1e-9 or d[-1] < pd - 1e-9:
                raise ValueError(f"distances must cover [-{wb:.4g}, {pd:.4g}] m")
        tp, t2 = self.horizons(pd, rear_preview)
        v = self.speed
        alpha = -self.model.F[self.model.state_index("h_f"), self.model.state_index("h_f")] / v
        proj, sd = self.kernel_vectors()
        kern = self._kernel_function(proj, sd)
        gain = np.zeros((2, d.size))
        xg, wg = np.polynomial.legendre.leggauss(int(nodes))
        # front: s = d / V on [0, tp]; rear: s = d / V + t_w on [0, t2], i.e. d in [-wb, V t2 - wb]
        for c, (lo, hi, off) in enumerate(((0.0, pd, 0.0), (-wb, v * t2 - wb, self.model.delay))):
            if hi <= lo:
                continue
            a0 = np.maximum(d[:-1], lo)
            a1 = np.minimum(d[1:], hi)
            seg = np.flatnonzero(a1 > a0)
            a0, a1 = a0[seg], a1[seg]
            h = (d[seg + 1] - d[seg])[:, None]
            xs = 0.5 * (a1 - a0)[:, None] * xg + 0.5 * (a0 + a1)[:, None]       # (S, q)
            ws = 0.5 * (a1 - a0)[:, None] * wg
            ev = kern(xs.ravel() / v + off, c).reshape(2, *xs.shape)             # (2, S, q)
            phi1 = (xs - d[seg][:, None]) / h
            # w ds = dh + alpha h dd, h linear on the segment: hat functions and their slopes
            w_lo = ws * (-1.0 / h + alpha * (1.0 - phi1))
            w_hi = ws * (1.0 / h + alpha * phi1)
            np.add.at(gain, (slice(None), seg), np.einsum("csq,sq->cs", ev, w_lo))
            np.add.at(gain, (slice(None), seg + 1), np.einsum("csq,sq->cs", ev, w_hi))
        return PreviewFeedforward(distances=d, gain=gain, preview_distance=pd,
                                  rear_preview=bool(rear_preview))


def _filter_failure(model: LinearModel, ix: IndexMatrices, cm: np.ndarray, r: np.ndarray, gamma: float,
                    q: np.ndarray | None, filter_noise: str, noise: float) -> str:
    """Why Eq. (35) has no stabilising solution: the bound below the filter's own Gamma_min, or
    no solution at any bound (then the Hamiltonian's eigenvalues on the imaginary axis say so)."""
    where = (f"gamma = {gamma:.6g}: the filter Riccati equation (35) has no stabilising solution at R = {noise:g} "
             f"(noise) and {model.speed:g} m/s with filter_noise={filter_noise!r}")
    if _filter_riccati(model, ix, cm, r, math.inf, q) is not None:
        return f"{where}: the bound is below the filter's own Gamma_min; raise gamma (margin)"
    qq = model.noise_intensity * (np.outer(model.D1, model.D1) + np.outer(model.D2, model.D2)) if q is None else q
    m = cm.T @ np.linalg.solve(r, cm)
    ev = np.linalg.eigvals(np.block([[model.F.T, -0.5 * (m + m.T)], [-0.5 * (qq + qq.T), -model.F]]))
    axis = float(np.min(np.abs(ev.real)) / max(np.abs(ev).max(), 1e-300))
    cause = (f"its Hamiltonian has eigenvalues on the imaginary axis (smallest |Re| {axis:.1e} of the largest "
             "|eigenvalue|)" if axis < 1e-10 else "its stabilising solution does not exist")
    other = ""
    if q is not None and _filter_riccati(model, ix, cm, r, gamma, None) is not None:
        other = "; filter_noise='independent' (without the delay's cross terms) has one here"
    return (f"{where}: not at any bound, not even Gamma = inf, as {cause}, so no gamma helps; "
            f"try a larger noise R{other}")


def design_filter(ctrl: HinfController, *, noise: float = 1e-3, filter_noise: str = "delayed",
                  filter_preview: tuple[float, bool] = (0.0, True), rtol: float = 1e-4) -> HinfController:
    """``ctrl`` with the H-infinity filter of Eqs. (33)-(35) (re)designed at its bound.

    noise: measurement noise intensity R [SI] (R = noise * I); filter_noise: "delayed" (Eq. 35
    with the wheelbase-delay cross terms), "appendix-c" (also Appendix C's P1, P2 for the
    preview ``filter_preview`` = (P_D [m], rear_preview)) or "independent" (w(t), w(t - t_w)
    uncorrelated).  ValueError when Eq. (35) has no stabilising solution at the bound.
    """
    if filter_noise not in FILTER_NOISES:
        raise ValueError(f"filter_noise must be one of {FILTER_NOISES}, got {filter_noise!r}")
    noise = check_real("noise", noise, 0.0, strict_low=True)
    pd, rear = filter_preview
    pd = check_real("filter_preview distance", pd, 0.0)
    model, ix = ctrl.model, ctrl.index
    cm = measurement_matrix(model)
    r = noise * np.eye(len(cm))
    q = None
    if filter_noise == "delayed":
        q = delayed_noise_term(model, ctrl.K, ctrl.S, ctrl.Ac, ix.B, 0.0, False)
    elif filter_noise == "appendix-c":
        q = delayed_noise_term(model, ctrl.K, ctrl.S, ctrl.Ac, ix.B, pd, bool(rear))
    p = _filter_riccati(model, ix, cm, r, ctrl.gamma, q)
    if p is None:
        raise ValueError(_filter_failure(model, ix, cm, r, ctrl.gamma, q, filter_noise, noise))
    fmin = _bisect(lambda g: _filter_riccati(model, ix, cm, r, g, q) is not None, rtol)
    filt = HinfFilter(P=p, L=p @ cm.T @ np.linalg.inv(r), Cm=cm, R=r, gamma=ctrl.gamma,
                      gamma_min=fmin, noise_model=filter_noise, preview=(pd, bool(rear)))  # Eq. (34)
    return replace(ctrl, filter=filt)


def design(speed: float, *, weights=None, gamma: float | None = None, margin: float = 1.1,
           adjoint: str = "closed-loop", noise: float = 1e-3, with_filter: bool = True,
           filter_noise: str = "delayed", filter_preview: tuple[float, bool] = (0.0, True),
           vehicle: VehicleParams | None = None, road: RoadParams | None = None,
           rtol: float = 1e-4, discount_rate: float = 0.0) -> HinfController:
    """H-infinity design at speed V [m s^-1] (section 5.2; the paper's rho by default).

    gamma: the bound (None: ``margin * Gamma_min``; ``math.inf``: the LQ regulator).
    noise: the measurement noise intensity R of the filter [SI]; filter_noise, filter_preview:
    see :func:`design_filter`.  ValueError for a bound below Gamma_min or a filter Riccati
    equation without solution at that bound.
    discount_rate: beta [1/s] >= 0; the state feedback then minimises the discounted index
    ``int e^(-beta t) z'z dt`` (Eq. 32 with F - beta/2 I), the index a reinforcement-learning agent
    with discount gamma per decision period dt optimises (beta = -ln(gamma) / dt); 0 (default) is
    the paper's.  The loop (Ac, the filter) keeps the real F.
    """
    if adjoint not in ADJOINTS:
        raise ValueError(f"adjoint must be one of {ADJOINTS}, got {adjoint!r}")
    margin = check_real("margin", margin, 1.0, strict_low=True)
    model = active_model(speed, vehicle=vehicle, road=road)
    ix = index_matrices(model, weights)
    beta = check_real("discount_rate", discount_rate, 0.0)
    shifted = model if beta == 0 else replace(model, F=model.F - 0.5 * beta * np.eye(model.n_states))
    gmin = _bisect(lambda g: _control_riccati(shifted, ix, g) is not None, rtol)
    if gamma is None:
        gam = margin * gmin
    else:
        gam = _check_gamma(gamma)
        margin = gam / gmin
    s = _control_riccati(shifted, ix, gam)
    if s is None:
        raise ValueError(f"gamma = {gam} is below Gamma_min = {gmin}")
    k = np.linalg.solve(ix.B, ix.N.T + model.G.T @ s)                       # Eq. (31)
    ac = model.F - model.G @ k                                             # Eq. (30)
    if adjoint == "worst-case":
        d = np.column_stack([model.D1, model.D2])
        ac = ac + _gamma_term(gam) * d @ d.T @ s
    if filter_noise not in FILTER_NOISES:
        raise ValueError(f"filter_noise must be one of {FILTER_NOISES}, got {filter_noise!r}")
    ctrl = HinfController(model=model, index=ix, gamma=gam, gamma_min=gmin, margin=margin, S=s,
                          K=k, Ac=ac, adjoint=adjoint, filter=None)
    if not with_filter:
        return ctrl
    return design_filter(ctrl, noise=noise, filter_noise=filter_noise, filter_preview=filter_preview, rtol=rtol)
