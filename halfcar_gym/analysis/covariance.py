"""Stationary second moments of a linear half-car model under the delayed rear road input.

For ``dx/dt = F x + D1 w(t) + D2 w(t - t_w)`` with ``E[w(t) w(s)] = Q delta(t - s)`` and F stable
(Eq. 20 / 25; Appendix A, Eq. A.13 with phi(t, t - t_w) = expm(F t_w)), the zero-lag
covariance P solves exactly

    F P + P F' + Q (D1 D1' + D2 D2') + Q (Phi D1 D2' + D2 D1' Phi') = 0,   Phi = expm(F t_w).

The same statistics follow from the response spectrum of Eq. (41): with
``H(w) = (j w I - F)^-1`` and the rear input's factor ``exp(-j w t_w)`` (the "phi" printed in
Eq. (41) is this factor, not a state-transition matrix),

    S_x(w) = S_ww H (D1 + D2 e^{-j w t_w}) (D1 + D2 e^{-j w t_w})^* H^*,   S_ww = Q / (2 pi),

whose integral over all w is P (two-sided convention; the one-sided spectrum on w >= 0 is
twice this).  :func:`frequency_covariance` evaluates that integral numerically, independently of
the Lyapunov route.  Frequencies are in rad/s, spectra in (unit)^2 s / rad.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from scipy import integrate, linalg

from halfcar_gym.analysis.linear import LinearModel
from halfcar_gym.physics.metrics import METRIC_NAMES
from halfcar_gym.physics.metrics import performance_index as _performance_index

__all__ = [
    "UnstableSystemError",
    "StationaryResponse",
    "delayed_lyapunov",
    "state_covariance",
    "output_covariance",
    "output_rms",
    "stationary_response",
    "frequency_covariance",
    "response_psd",
    "check_stable",
]


class UnstableSystemError(ValueError):
    """The system matrix has an eigenvalue with non-negative real part: no stationary state."""


@dataclass(frozen=True, eq=False)
class StationaryResponse:
    """Stationary statistics of a LinearModel.

    state_covariance (n, n) [SI^2]; output_covariance (p, p); rms: output name -> rms [SI];
    J: Eq. (26) from the eight METRIC_NAMES rms (NaN if the model lacks some of them).
    """

    rms: dict[str, float]
    J: float
    state_covariance: np.ndarray = field(repr=False)
    output_covariance: np.ndarray = field(repr=False)
    output_names: tuple[str, ...] = field(repr=False, default=())


def _check_eigenvalues(lam: np.ndarray, margin: float = 0.0) -> None:
    worst = int(np.argmax(lam.real))
    if not np.all(np.isfinite(lam)) or lam[worst].real >= -margin:
        raise UnstableSystemError(
            f"system matrix F is not asymptotically stable: eigenvalue {lam[worst]:.6g} 1/s has "
            f"real part >= {-margin:g}, so no stationary covariance exists (check the feedback "
            f"gain or the equivalent damper coefficients)")


def check_stable(F: np.ndarray, margin: float = 0.0) -> np.ndarray:
    """Eigenvalues of F; raise UnstableSystemError if any has real part >= -margin [s^-1]."""
    lam = np.linalg.eigvals(F)
    _check_eigenvalues(lam, margin)
    return lam


_MAX_MODAL_COND = 1e6      # largest eigenvector condition number for the modal solution


def _modal_solution(lam, vec, d1, d2, intensity, delay, rows=None):
    """P (or rows P rows') from F = V diag(lam) V^-1, or None if V is ill conditioned.

    In modal coordinates the equation decouples: with b = V^-1 D and R~ = V^-1 R V^-H,
    P~_ij = -Q R~_ij / (lam_i + conj(lam_j)) and P = V P~ V^H; V^-1 expm(F t) D1 = e^(lam t) b1.
    (Scipy's scaling-and-squaring expm also slows down a thousandfold on the subnormal numbers
    that very fast modes produce; the modal form has no such problem.)
    """
    try:
        vinv = np.linalg.inv(vec)
    except np.linalg.LinAlgError:
        return None
    if np.linalg.norm(vec, 1) * np.linalg.norm(vinv, 1) > _MAX_MODAL_COND:
        return None
    b1 = vinv @ d1
    b2 = vinv @ d2
    pb1 = np.exp(lam * delay) * b1 if delay > 0 else b1
    left = np.column_stack([b1, b2, pb1, b2])
    right = np.column_stack([b1, b2, b2, pb1])
    pm = (-intensity) * (left @ right.conj().T) / (lam[:, None] + lam.conj()[None, :])
    u = vec if rows is None else rows @ vec
    return (u @ pm @ u.conj().T).real


def delayed_lyapunov(F: np.ndarray, D1: np.ndarray, D2: np.ndarray, intensity: float, delay: float,
                     *, check: bool = True, method: str = "auto",
                     rows: np.ndarray | None = None) -> np.ndarray:
    """Exact stationary covariance with the delayed second input (see the module docstring).

    F (n, n) stable; D1, D2 (n,) input vectors; intensity Q of w [unit^2 s^-1]; delay t_w [s].
    With ``rows`` (k, n) only ``rows P rows'`` (k, k) is returned (cheaper for few outputs).
    ``method``: "modal" (eigendecomposition), "schur" (scipy's Bartels-Stewart solver and
    ``expm``) or "auto" (modal unless the eigenvectors are ill conditioned).
    Raises UnstableSystemError (a ValueError) if F is not asymptotically stable.
    """
    F = np.asarray(F, dtype=float)
    d1 = np.asarray(D1, dtype=float).ravel()
    d2 = np.asarray(D2, dtype=float).ravel()
    if delay < 0 or not math.isfinite(delay):
        raise ValueError(f"delay must be a finite non-negative time [s], got {delay}")
    if method not in ("auto", "modal", "schur"):
        raise ValueError(f"method must be 'auto', 'modal' or 'schur', got {method!r}")
    if not np.all(np.isfinite(F)):
        raise UnstableSystemError("system matrix F has non-finite entries")
    lam, vec = np.linalg.eig(F)
    if check:
        _check_eigenvalues(lam)
    if method != "schur":
        p = _modal_solution(lam, vec, d1, d2, intensity, delay, rows)
        if p is not None:
            return 0.5 * (p + p.T)
        if method == "modal":
            raise np.linalg.LinAlgError("F has ill-conditioned eigenvectors; use method='schur'")
    phid1 = linalg.expm(F * delay) @ d1 if delay > 0 else d1
    cross = np.outer(phid1, d2)
    rhs = np.outer(d1, d1) + np.outer(d2, d2) + cross + cross.T
    p = linalg.solve_continuous_lyapunov(F, -intensity * rhs)
    if rows is not None:
        p = rows @ p @ rows.T
    return 0.5 * (p + p.T)


def state_covariance(model: LinearModel) -> np.ndarray:
    """Stationary state covariance P of a model without (or with zero) control input."""
    return delayed_lyapunov(model.F, model.D1, model.D2, model.noise_intensity, model.delay)


def output_covariance(model: LinearModel, P: np.ndarray | None = None) -> np.ndarray:
    """Covariance C P C' of the outputs (control inputs, if any, held at zero)."""
    if P is None:
        P = state_covariance(model)
    return model.C @ P @ model.C.T


def _rms_dict(model: LinearModel, cov: np.ndarray) -> dict[str, float]:
    return {k: math.sqrt(max(float(cov[i, i]), 0.0)) for i, k in enumerate(model.output_names)}


def output_rms(model: LinearModel, P: np.ndarray | None = None) -> dict[str, float]:
    """rms of every output [SI], keyed by ``model.output_names``."""
    return _rms_dict(model, output_covariance(model, P))


def _index(rms: Mapping[str, float], weights: Mapping[str, float] | None) -> float:
    if not all(k in rms for k in METRIC_NAMES):
        return math.nan
    return _performance_index(rms, weights)


def stationary_response(model: LinearModel, weights: Mapping[str, float] | None = None,
                        P: np.ndarray | None = None) -> StationaryResponse:
    """Covariances, rms of every output and J of Eq. (26) (paper weights when ``None``)."""
    if P is None:
        P = state_covariance(model)
    cov = output_covariance(model, P)
    rms = _rms_dict(model, cov)
    return StationaryResponse(rms=rms, J=_index(rms, weights), state_covariance=P,
                              output_covariance=cov, output_names=model.output_names)


# ---------------------------------------------------------------------------- frequency domain
def _rows(model: LinearModel, output) -> np.ndarray:
    """Output selection: a name, an index, a list of those, a (k, n) matrix or None (= C)."""
    if output is None:
        return model.C
    if isinstance(output, str | int | np.integer):
        output = [output]
    if isinstance(output, np.ndarray) and output.dtype.kind == "f":
        return np.atleast_2d(output)
    rows = []
    for o in output:
        rows.append(model.C[model.output_index(o) if isinstance(o, str) else int(o)])
    return np.array(rows)


def _amplitudes(model: LinearModel, rows: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """R H(w) [D1 D2] for every w: (len(w), k, 2) complex."""
    n = model.n_states
    w = np.asarray(omega, dtype=float).ravel()
    a = 1j * w[:, None, None] * np.eye(n) - model.F[None]
    b = np.broadcast_to(np.column_stack([model.D1, model.D2]).astype(complex), (w.size, n, 2))
    x = np.linalg.solve(a, b)
    return np.einsum("kn,wnj->wkj", rows, x)


def response_psd(model: LinearModel, output, omega, *, one_sided: bool = True) -> np.ndarray:
    """Response PSD of outputs at frequencies ``omega`` [rad/s] (Eq. 41; Figs. 18-19).

    ``output``: a name (e.g. "heave_acc"), an index, a list of those, a (k, n) matrix of
    state rows, or None for every output.  Returns (len(omega),) for one output, else
    (k, len(omega)), in unit^2 s/rad.
    One-sided (``one_sided=True``) integrates to the variance over w in [0, inf); two-sided
    over (-inf, inf).  Control inputs, if any, are held at zero.
    """
    single = isinstance(output, str | int | np.integer) or (
        isinstance(output, np.ndarray) and output.dtype.kind == "f" and output.ndim == 1)
    rows = _rows(model, output)
    w = np.asarray(omega, dtype=float).ravel()
    x = _amplitudes(model, rows, w)
    y = x[:, :, 0] + x[:, :, 1] * np.exp(-1j * w * model.delay)[:, None]
    s = (model.noise_intensity / (2.0 * math.pi)) * np.abs(y) ** 2
    if one_sided:
        s = 2.0 * s
    s = s.T
    return s[0] if single else s


def _ou_moment(beta: float, delay: float) -> tuple[float, float]:
    """Two-sided integrals of 1/(w^2 + b^2) and cos(w t)/(w^2 + b^2) over the real line."""
    return math.pi / beta, math.pi * math.exp(-beta * delay) / beta


def frequency_covariance(model: LinearModel, output=None, *, states: bool = False,
                         omega_max: float | None = None, epsrel: float = 1e-9,
                         limit: int = 20000) -> np.ndarray:
    """Covariance by integrating the spectrum of Eq. (41) over frequency, R P R'.

    ``states=True`` returns the state covariance P (R = I); otherwise R is the selected output
    rows (all outputs when ``output`` is None).  To make the integrand decay fast, the
    spectrum of ``R (D1 + D2 e^{-jwt}) W / (jw + b)`` (a first-order filter at b = the largest
    eigenvalue modulus of F, same high-frequency behaviour as the model) is subtracted and its
    integral added in closed form; the remainder falls like w^-4 and is integrated by adaptive
    quadrature on [0, omega_max] (default 20 b; truncation error about 1e-6 relative).
    Independent of :func:`delayed_lyapunov`.
    """
    lam = check_stable(model.F)
    rows = np.eye(model.n_states) if states else _rows(model, output)
    beta = float(np.max(np.abs(lam)))
    wmax = float(omega_max) if omega_max is not None else 20.0 * beta
    tau = model.delay
    sww = model.noise_intensity / (2.0 * math.pi)
    d = np.column_stack([model.D1, model.D2])
    r0 = rows @ d                                                   # (k, 2)

    def integrand(w: float) -> np.ndarray:
        x = _amplitudes(model, rows, np.array([w]))[0]              # (k, 2)
        xa = r0 / (1j * w + beta)
        e = np.exp(1j * w * tau)
        m = np.array([[1.0, e], [np.conj(e), 1.0]])
        s = x @ m @ x.conj().T - xa @ m @ xa.conj().T
        return (2.0 * sww) * s.real                                 # w and -w together

    pts = sorted({float(v) for v in np.abs(lam.imag)} | {float(v) for v in np.abs(lam)})
    pts = [p for p in pts if 0.0 < p < wmax]
    edges = [0.0, *pts, wmax]
    i_flat, i_cos = _ou_moment(beta, tau)
    sym = r0[:, [0]] @ r0[:, [1]].T
    analytic = sww * (i_flat * (r0 @ r0.T) + i_cos * (sym + sym.T))
    # absolute tolerance: relative to the size of the spectrum near its peaks
    scale = max(float(np.max(np.abs(integrand(p)))) * max(p, 1.0) for p in [*pts, beta])
    scale = max(scale, float(np.max(np.abs(analytic))))
    total = analytic.copy()
    for lo, hi in zip(edges[:-1], edges[1:]):
        if hi - lo <= 0:
            continue
        val, _ = integrate.quad_vec(integrand, lo, hi, epsrel=epsrel, epsabs=1e-3 * epsrel * scale,
                                    norm="max", limit=limit)
        total += val
    return 0.5 * (total + total.T)

