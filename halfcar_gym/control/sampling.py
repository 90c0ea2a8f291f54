"""Sampled-data pieces shared by the H-infinity and the MPC controllers.

A controller acts every control period dt [s] with its force held over the period, and knows
the road only through the preview samples it has read so far:

* :func:`zero_order_hold`: the exact discretisation of ``x' = a x + b u`` with u held;
* :func:`preview_tracks`: where the road heights read by a preview sensor over past periods
  now lie, relative to the front wheel [m];
* :func:`interpolation_row`: linear interpolation between such points (the road is taken
  linear between samples, as in the simulator);
* :func:`advance_history`: the per-car history of preview readings those points index.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg as sla

from halfcar_gym.physics.params import check_real

__all__ = ["zero_order_hold", "preview_tracks", "interpolation_row", "advance_history"]


def zero_order_hold(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(Phi, Gamma) of ``x[k+1] = Phi x[k] + Gamma u[k]`` for ``x' = a x + b u``, u held over ``dt`` [s].

    One matrix exponential of ``[[a, b], [0, 0]] dt``: ``Phi = exp(a dt)``, ``Gamma = int_0^dt exp(a s) ds b``.
    """
    n, m = b.shape
    big = np.zeros((n + m, n + m))
    big[:n, :n] = a
    big[:n, n:] = b
    e = sla.expm(big * dt)
    return e[:n, :n], e[:n, n:]


def preview_tracks(preview_points, step_distance: float, wheelbase: float, preview_distance: float):
    """Road points known from a history of preview observations, as kernel sample positions.

    A preview sensor reports the road at ``preview_points`` d_1 < ... < d_P [m] ahead of the
    front wheel every control step, during which the car advances ``step_distance`` = V dt [m].
    The observation made m steps ago at d_j is now at ``d_j - m V dt``.  Positions in
    (d_j, d_(j+1)] come from the track of d_(j+1), those at or below d_1 (down to the rear
    wheel, -(a+b)) from the track of d_1.  Returns (distances, m, j) sorted by distance;
    only points up to the first d_j >= preview_distance are kept.
    """
    d = np.asarray(preview_points, dtype=float)
    if d.size == 0 or np.any(np.diff(d) <= 0) or d[0] <= 0:
        raise ValueError("preview_points must be positive and strictly ascending")
    if preview_distance > d[-1] + 1e-9:
        raise ValueError(f"preview_distance = {preview_distance} m exceeds the farthest preview "
                         f"point {d[-1]} m")
    step = check_real("step_distance", step_distance, 0.0, strict_low=True)
    last = int(np.searchsorted(d, preview_distance - 1e-9))
    xs, ms, js = [], [], []
    n0 = int(math.ceil((d[0] + wheelbase) / step - 1e-9))
    m0 = np.arange(n0 + 1)
    xs.append(d[0] - m0 * step)
    ms.append(m0)
    js.append(np.zeros_like(m0))
    for j in range(1, last + 1):
        nj = int(math.floor((d[j] - d[j - 1]) / step * (1.0 - 1e-12)))
        mj = np.arange(nj + 1)
        x = d[j] - mj * step
        keep = x > d[j - 1] + 1e-9 * step
        xs.append(x[keep])
        ms.append(mj[keep])
        js.append(np.full(keep.sum(), j))
    x, m, j = np.concatenate(xs), np.concatenate(ms), np.concatenate(js)
    order = np.argsort(x)
    return x[order], m[order], j[order]


def interpolation_row(x: np.ndarray, at: float) -> np.ndarray:
    """Weights of linear interpolation at ``at`` [m] on the ascending points ``x`` [m]
    (extrapolation from the end segments outside them)."""
    row = np.zeros(x.size)
    k = int(np.clip(np.searchsorted(x, at) - 1, 0, x.size - 2))
    f = (at - x[k]) / (x[k + 1] - x[k])
    row[k], row[k + 1] = 1.0 - f, f
    return row


def advance_history(history: np.ndarray, rows, heights: np.ndarray, fresh: np.ndarray) -> np.ndarray:
    """Age the preview history of the cars ``rows`` by one period and store their new readings.

    history (N, steps, P): entry [i, m, j] is car i's reading [m] at preview point j made m
    periods ago (the m, j of :func:`preview_tracks`), updated in place; rows: the cars' indices
    (None: all N cars); heights (R, P): the readings now; fresh (R,) bool: cars without a past,
    whose whole history is filled with the present reading.  Returns the cars' histories
    flattened to (R, steps * P).
    """
    hist = history if rows is None else history[rows]
    hist[:, 1:] = hist[:, :-1]
    hist[:, 0] = heights
    hist[fresh] = heights[fresh][:, None, :]
    if rows is not None:
        history[rows] = hist
    return hist.reshape(hist.shape[0], -1)
