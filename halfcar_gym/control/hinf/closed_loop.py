"""Stationary response of the H-infinity loop with preview (paper section 6, Eqs. 37-38 and 42).

The augmented loop holds the plant (Eqs. 25, 29), the H-infinity filter (Eq. 33), the preview
feedforward and the rear wheel's road delay t_w = (a + b) / V.  Its road response is computed in
the frequency domain, ``E[y^2] = (Q / pi) int_0^inf |H(w)|^2 dw``, with the delay's
``exp(-j w t_w)`` and the preview kernel's ``int exp((Ac' + j w) s) ds`` taken exactly (no
discretisation of the kernel), or, without any preview, from the exact delayed Lyapunov
equation; the measurement noise's share comes from a Lyapunov equation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from halfcar_gym.analysis.covariance import delayed_lyapunov
from halfcar_gym.analysis.linear import COMBINED_FORCE_NAMES
from halfcar_gym.control.hinf.synthesis import FEEDBACKS, HinfController, modal_form
from halfcar_gym.physics.metrics import METRIC_NAMES, performance_index
from halfcar_gym.physics.params import check_real

#: Outputs of the loop: the eight metrics of Eq. (26), then the combined forces (front, rear) [N].
OUTPUT_NAMES: tuple[str, ...] = METRIC_NAMES + COMBINED_FORCE_NAMES


@dataclass(frozen=True)
class ClosedLoopRMS:
    """Stationary closed-loop rms (SI) of the METRIC_NAMES and combined forces; J of Eq. (26).

    ``mean_square_road`` / ``mean_square_noise``: the shares of the road and of the
    measurement noise in each mean square (OUTPUT_NAMES order).
    """

    speed: float
    preview_distance: float
    rear_preview: bool
    feedback: str
    measurement_noise: bool
    rms: dict[str, float]
    J: float
    mean_square_road: np.ndarray = field(repr=False)
    mean_square_noise: np.ndarray = field(repr=False)


def loop_matrices(ctrl: HinfController, feedback: str):
    """Augmented loop: X' = Acl X + Bw1 w + Bw2 w(t-t_w) + Bu u_ff + Bn zeta, y = Cc X + Dc u_ff."""
    m = ctrl.model
    n = m.n_states
    rows = [m.output_index(k) for k in OUTPUT_NAMES]
    c, d = m.C[rows], m.D[rows]
    if feedback == "state":
        acl = m.F - m.G @ ctrl.K
        return (acl, m.D1, m.D2, m.G, np.zeros((n, 0)), c - d @ ctrl.K, d)
    f = ctrl.filter
    if f is None:
        raise ValueError("feedback='filter' needs a design with with_filter=True")
    lc = f.L @ f.Cm
    acl = np.block([[m.F, -m.G @ ctrl.K], [lc, m.F - m.G @ ctrl.K - lc]])   # Eqs. (25), (29), (33)
    z = np.zeros(n)
    bw1 = np.concatenate([m.D1, z])
    bw2 = np.concatenate([m.D2, z])
    bu = np.vstack([m.G, m.G])
    bn = np.vstack([np.zeros_like(f.L), f.L])
    cc = np.hstack([c, -d @ ctrl.K])
    return acl, bw1, bw2, bu, bn, cc, d


def _frequency_grid(poles: np.ndarray, horizons, order: int = 8):
    """Nodes and weights of a composite Gauss-Legendre rule on [0, inf) [rad s^-1].

    Uniform panels up to ``w1`` narrow enough for the slowest oscillation exp(j w T) (T the
    largest delay or horizon) and for the sharpest resonance (|Re| of the poles); geometric
    panels up to ``w2 = 100 w1``; the tail [w2, inf) with w = w2 / t.
    """
    tmax = max([1e-3, *horizons])
    damp = np.abs(poles.real).min()
    h = max(1e-3, min(math.pi / (3.0 * tmax), 0.5 * damp, 2.0))
    w1 = max(1000.0, 3.0 * np.abs(poles.imag).max())
    w2 = 100.0 * w1
    xg, wg = np.polynomial.legendre.leggauss(order)
    edges = np.concatenate([np.arange(0.0, w1, h), [w1], np.geomspace(w1, w2, 400)[1:]])
    lo, hi = edges[:-1, None], edges[1:, None]
    nodes = (0.5 * (hi - lo) * xg + 0.5 * (hi + lo)).ravel()
    weights = (0.5 * (hi - lo) * wg).ravel()
    t = 0.5 * xg + 0.5                     # tail: w = w2 / t, dw = w2 / t^2 dt on (0, 1]
    nodes = np.concatenate([nodes, w2 / t])
    weights = np.concatenate([weights, 0.5 * wg * w2 / t**2])
    return nodes, weights


def _checked_loop(ctrl: HinfController, preview_distance: float, feedback: str):
    """P_D [m] checked and the matrices of :func:`loop_matrices` for ``feedback``."""
    if feedback not in FEEDBACKS:
        raise ValueError(f"feedback must be one of {FEEDBACKS}, got {feedback!r}")
    return check_real("preview_distance", preview_distance, 0.0), loop_matrices(ctrl, feedback)


def closed_loop_rms(ctrl: HinfController, preview_distance: float = 0.0, *, rear_preview: bool = True,
                    feedback: str = "filter", measurement_noise: bool = True,
                    method: str = "auto") -> ClosedLoopRMS:
    """Stationary rms of the closed loop with preview P_D [m], Eq. (42) and Eqs. (37)-(38).

    Road part: ``E[y^2] = (Q / pi) int_0^inf |H(w)|^2 dw`` with the loop's frequency response
    including the wheelbase delay ``exp(-j w t_w)`` and the preview's
    ``int exp((Ac' + j w) s) ds`` terms (no discretisation of the kernel).  Noise part (only
    ``feedback='filter'``, when ``measurement_noise``): Lyapunov equation of the loop driven by
    the measurement noise of intensity R.  ``method``: "frequency" always integrates over
    frequency; "auto" uses the exact delayed Lyapunov equation of the notes (no integration)
    when there is no preview at all (P_D = 0 and ``rear_preview=False``).
    """
    if method not in ("auto", "frequency"):
        raise ValueError(f"method must be 'auto' or 'frequency', got {method!r}")
    pd, (acl, bw1, bw2, bu, bn, cc, dc) = _checked_loop(ctrl, preview_distance, feedback)
    if np.linalg.eigvals(acl).real.max() >= 0:
        raise ValueError("the closed loop is unstable")
    m = ctrl.model
    tw = m.delay
    tp, t2 = ctrl.horizons(pd, rear_preview)
    preview = tp > 0 or t2 > 0
    if method == "auto" and not preview:
        p = delayed_lyapunov(acl, bw1, bw2, m.noise_intensity, tw)
        return _result(ctrl, pd, rear_preview, feedback, measurement_noise, acl, bn, cc,
                       np.einsum("ij,jk,ik->i", cc, p, cc))
    response = _road_response(ctrl, acl, bw1, bw2, bu, cc, dc, tw, tp, t2)
    om, wq = _frequency_grid(np.linalg.eigvals(acl), (tw, tp, t2))
    total = np.zeros(cc.shape[0])
    for lo in range(0, om.size, 20000):
        y = response(om[lo:lo + 20000])
        total += wq[lo:lo + 20000] @ (y.real ** 2 + y.imag ** 2)
    return _result(ctrl, pd, rear_preview, feedback, measurement_noise, acl, bn, cc,
                   m.noise_intensity / math.pi * total)


def _road_response(ctrl, acl, bw1, bw2, bu, cc, dc, tw, tp, t2):
    """w -> (W, outputs) complex response of the loop to the front road noise w(t).

    Includes the rear input's delay ``exp(-j w t_w)`` and the preview feedforward's
    ``int_0^T exp((Ac' + j w) s) ds`` terms over the horizons tp (front) and t2 (rear).
    """
    proj, sd = ctrl.kernel_vectors()
    preview = tp > 0 or t2 > 0
    lam_c, vec_c, inv_c = modal_form(acl, "the closed loop")
    # modal coordinates of the loop: x = V (j w - lam)^-1 V^-1 (inputs)
    cv = cc @ vec_c
    b1, b2, bv = inv_c @ bw1, inv_c @ bw2, inv_c @ bu
    if preview:
        lam_a, vec_a, inv_a = modal_form(ctrl.Ac.T, "the adjoint matrix Ac'")
        pv = proj @ vec_a                                                  # (2, n)
        s1, s2 = inv_a @ sd[:, 0], inv_a @ sd[:, 1]

    def response(w):
        ph = np.exp(-1j * w * tw)                                          # rear input delay
        res = 1.0 / (1j * w[:, None] - lam_c[None, :])                     # (W, nc)
        xin = b1[None, :] + ph[:, None] * b2[None, :]
        ff = np.zeros((w.size, 2), dtype=complex)
        if preview:
            mu = lam_a[None, :] + 1j * w[:, None]                          # (W, n)
            # int_0^T exp((Ac' + j w) s) ds in modal form: front horizon tp, rear horizon t2
            win1 = np.expm1(mu * tp) / mu if tp > 0 else np.zeros_like(mu)
            win2 = np.expm1(mu * t2) / mu if t2 > 0 else np.zeros_like(mu)
            ff = (win1 * s1[None, :]) @ pv.T + ph[:, None] * ((win2 * s2[None, :]) @ pv.T)
            xin = xin + ff @ bv.T
        return (res * xin) @ cv.T + ff @ dc.T                              # (W, outputs)

    return response


def closed_loop_psd(ctrl: HinfController, output: str, omega, *, preview_distance: float = 0.0,
                    rear_preview: bool = True, feedback: str = "filter",
                    measurement_noise: bool = True) -> np.ndarray:
    """One-sided PSD [unit^2 s/rad] of ``output`` (an OUTPUT_NAMES entry) at ``omega`` [rad/s].

    The road part is (Q / pi) |H(w)|^2 of the loop of :func:`closed_loop_rms` (delay and
    preview included); the measurement noise adds (1 / pi) H_n R H_n^*.  It integrates over
    w in [0, inf) to the mean square of :func:`closed_loop_rms`.
    """
    if output not in OUTPUT_NAMES:
        raise ValueError(f"output must be one of {OUTPUT_NAMES}, got {output!r}")
    pd, (acl, bw1, bw2, bu, bn, cc, dc) = _checked_loop(ctrl, preview_distance, feedback)
    tp, t2 = ctrl.horizons(pd, rear_preview)
    k = OUTPUT_NAMES.index(output)
    w = np.asarray(omega, dtype=float).ravel()
    y = _road_response(ctrl, acl, bw1, bw2, bu, cc[k:k + 1], dc[k:k + 1], ctrl.model.delay, tp, t2)(w)[:, 0]
    psd = ctrl.model.noise_intensity / math.pi * np.abs(y) ** 2
    if feedback == "filter" and measurement_noise:
        hn = cc[k] @ np.linalg.solve(1j * w[:, None, None] * np.eye(len(acl)) - acl[None], bn[None])
        psd = psd + np.einsum("wi,ij,wj->w", hn, ctrl.filter.R, hn.conj()).real / math.pi
    return psd


def _result(ctrl, pd, rear_preview, feedback, measurement_noise, acl, bn, cc, ms_road) -> ClosedLoopRMS:
    """Add the measurement noise's share (Lyapunov) to the road's and name the outputs."""
    m = ctrl.model
    ms_noise = np.zeros_like(ms_road)
    if feedback == "filter" and measurement_noise:
        r = ctrl.filter.R
        pz = sla.solve_continuous_lyapunov(acl, -bn @ r @ bn.T)
        ms_noise = np.einsum("ij,jk,ik->i", cc, pz, cc)
    ms = ms_road + ms_noise
    rms = dict(zip(OUTPUT_NAMES, map(float, np.sqrt(ms))))
    return ClosedLoopRMS(speed=m.speed, preview_distance=pd, rear_preview=bool(rear_preview),
                         feedback=feedback, measurement_noise=bool(measurement_noise), rms=rms,
                         J=performance_index(rms, dict(zip(METRIC_NAMES, ctrl.index.weights))),
                         mean_square_road=ms_road, mean_square_noise=ms_noise)
