"""The modified Bouc-Wen MR damper of Eqs. (8)-(13): its one definition.

Every consumer of the damper model calls the functions here: the vehicle kernel
(:mod:`halfcar_gym.physics.kernels`, exact), the smoothed model whose adjoint gives the
clairvoyant bound's gradient (:mod:`halfcar_gym.analysis.sensitivity`), and the MPC's damper
observer, force band and inverse model (:mod:`halfcar_gym.control.mpc`).  A change of the model
made in :func:`mr_damper` or :func:`coefficients` reaches all of them.

A damper's parameters are read from a float64 block in the order of :data:`FIELDS` (the
kernels' packed vector holds one block per damper; :func:`damper_vector` gives one block with
the largest current appended).  The current-dependent coefficients alpha, C1, C2 are linear in
the current I [A] (section 4.3): ``alpha = alpha_a + alpha_b I`` and likewise C1, C2.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from halfcar_gym.physics.params import MRDamperParams

__all__ = ["FIELDS", "SIZE", "damper_vector", "coefficients", "mr_damper", "stroke_force", "rational_form"]

#: the damper block of a parameter vector: MRDamperParams fields in the order the compiled code reads them
FIELDS = ("k1", "k2", "alpha_a", "alpha_b", "c1_a", "c1_b", "c2_a", "c2_b", "beta", "gamma", "a_bw", "n")
#: the length of a damper block
SIZE = len(FIELDS)

# IEEE-safe fast-math subset of the kernels: fused multiply-add and reciprocal, NaN/inf kept
_FAST = {"contract", "arcp", "nsz"}


def damper_vector(damper: MRDamperParams) -> np.ndarray:
    """One damper's block (:data:`FIELDS`), then its largest current [A] at index :data:`SIZE`."""
    return np.array([float(getattr(damper, k)) for k in FIELDS] + [float(damper.current_max)])


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FAST)
def coefficients(p, o, current):
    """(alpha [N/m], C1, C2 [N s/m], 1 / (C1 + C2)) of the damper block at offset ``o`` of ``p``
    at ``current`` [A]."""
    alpha = p[o + 2] + p[o + 3] * current
    c1 = p[o + 4] + p[o + 5] * current
    c2 = p[o + 6] + p[o + 7] * current
    return alpha, c1, c2, 1.0 / (c1 + c2)


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def mr_damper(yb, vb, yw, vw, y1, z, k1, k2, alpha, c1, c2, inv_c12, beta, gamma, a_bw, n, eps_v, eps_z):
    """Modified Bouc-Wen damper between a body point (yb, vb) and a wheel (yw, vw) [m, m/s].

    Eqs. (8)-(13): the internal node y1 is tied to the wheel by C1, K1 and the Bouc-Wen element
    and to the body by C2; K2 spans the damper; inv_c12 = 1 / (C1 + C2).  Returns the force on
    the body [N] (positive upward) and the rates dy1/dt [m/s], dz/dt [m/s].

    ``eps_v``, ``eps_z`` = 0: the model.  Positive: |v| and |z| replaced by
    ``sqrt(v^2 + eps_v^2)`` and ``sqrt(z^2 + eps_z^2)``, the smoothed law whose derivative exists
    everywhere (for gradients).
    """
    dy1 = (k1 * (yw - y1) + c1 * vw + c2 * vb - alpha * z) * inv_c12     # Eqs. (10)-(11)
    v = dy1 - vw
    av = abs(v) if eps_v == 0.0 else math.sqrt(v * v + eps_v * eps_v)
    az = abs(z) if eps_z == 0.0 else math.sqrt(z * z + eps_z * eps_z)
    if n == 1.0:
        dz = -gamma * av * z - beta * v * az + a_bw * v                  # Eqs. (12)-(13)
    else:
        azn = az ** n
        dz = -gamma * av * math.copysign(azn, z) - beta * v * azn + a_bw * v
    force = k2 * (yw - yb) + c2 * (dy1 - vb)                               # Eqs. (8)-(9)
    return force, dy1, dz


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FAST)
def stroke_force(e, de, y1, z, current, d):
    """Force on the body [N] of the damper block ``d`` at stroke e [m], stroke rate de [m/s]
    (body minus wheel), internal states y1 - y_w [m] and z [m], at ``current`` [A]."""
    alpha, c1, c2, ic = coefficients(d, 0, current)
    force, _, _ = mr_damper(e, de, 0.0, 0.0, y1, z, d[0], d[1], alpha, c1, c2, ic, d[8], d[9], d[10], d[11],
                            0.0, 0.0)
    return force


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FAST)
def rational_form(de, y1, z, d):
    """(n0, n1, n2, d0, d1) with ``-K2 e - F(I) = (n0 + n1 I + n2 I^2) / (d0 + d1 I)``, the force's
    dependence on the current I at one state (stroke rate de, internal states y1, z).

    Eqs. (8)-(11) give ``F = -K2 e - C2 (C1 de + K1 y1 + alpha z) / (C1 + C2)`` with alpha, C1, C2
    linear in I: the numerator is quadratic and the denominator linear.  Both are read off
    :func:`stroke_force` (at e = 0) and :func:`coefficients` at I = 0, 1, 2 A, so they follow
    the model's definition.
    """
    _, c1a, c2a, _ = coefficients(d, 0, 0.0)
    _, c1b, c2b, _ = coefficients(d, 0, 1.0)
    _, c1c, c2c, _ = coefficients(d, 0, 2.0)
    q0 = -stroke_force(0.0, de, y1, z, 0.0, d) * (c1a + c2a)
    q1 = -stroke_force(0.0, de, y1, z, 1.0, d) * (c1b + c2b)
    q2 = -stroke_force(0.0, de, y1, z, 2.0, d) * (c1c + c2c)
    n2 = 0.5 * (q2 - 2.0 * q1 + q0)
    return q0, q1 - q0 - n2, n2, c1a + c2a, (c1b + c2b) - (c1a + c2a)
