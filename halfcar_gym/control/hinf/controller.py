"""The H-infinity preview controller at a control period: filter, feedforward and gain stepping.

:class:`SampledController` runs a design of :mod:`halfcar_gym.control.hinf.synthesis` for N cars
at one speed: the filter of Eq. (33) discretised with the force held over the period, the
preview feedforward on the road points the history of preview readings covers
(:func:`halfcar_gym.control.sampling.preview_tracks`) and the gain ``u = -C_a x^ + u_ff``.
Every per-car product is a fixed-order row product (:func:`halfcar_gym.support.reproducible.matmul_rows`),
so a car's forces do not depend on the batch it is in.
"""

from __future__ import annotations

import numpy as np

from halfcar_gym.control.hinf.synthesis import FEEDBACKS, HinfController
from halfcar_gym.control.sampling import advance_history, interpolation_row, preview_tracks
from halfcar_gym.physics.params import check_real
from halfcar_gym.support.reproducible import matmul_rows


class SampledController:
    """Discrete-time H-infinity preview controller of N cars at one speed.

    Every control period ``dt`` [s] it receives, per car, the measurements (the four strokes
    and stroke rates of :data:`MEASUREMENT_NAMES` for ``feedback='filter'``; the eight
    vehicle states for ``feedback='state'``) and the preview observation (road heights [m] at
    ``preview_points`` ahead of the front wheel), and returns the actuator forces [N]
    ``u = -C_a x^ + u_ff``, held over the period.  The filter (33) is discretised with u held
    and the measurement averaged over the period; the feedforward acts on the road points
    known from the history of preview observations (:func:`preview_tracks`).  With
    ``noise_rng`` the filter reads its measurements with white noise of intensity R added
    (variance R / dt per sample), as in the design of Eqs. (28)-(35).
    """

    def __init__(self, ctrl: HinfController, dt: float, n: int = 1, *, preview_points=(),
                 preview_distance: float = 0.0, rear_preview: bool = True, feedback: str = "filter",
                 noise_rng: np.random.Generator | None = None):
        if feedback not in FEEDBACKS:
            raise ValueError(f"feedback must be one of {FEEDBACKS}, got {feedback!r}")
        if feedback == "filter" and ctrl.filter is None:
            raise ValueError("feedback='filter' needs a design with with_filter=True")
        self.ctrl = ctrl
        self.dt = check_real("dt", dt, 0.0, strict_low=True)
        self.n = int(n)
        self.feedback = feedback
        self.noise_rng = noise_rng
        pd = check_real("preview_distance", preview_distance, 0.0)
        pts = np.asarray(preview_points, dtype=float)
        self.uses_road = pd > 0 or rear_preview or feedback == "state"
        if self.uses_road and pts.size == 0:
            raise ValueError("preview_points: this controller needs observed road samples "
                             "(preview_distance > 0, rear_preview or feedback='state')")
        self.n_points = pts.size
        m = ctrl.model
        if self.uses_road:
            x, mi, ji = preview_tracks(pts, m.speed * self.dt, ctrl.wheelbase, pd)
            if pd > 0 or rear_preview:
                self.feedforward = ctrl.feedforward(pd, rear_preview=rear_preview, distances=x)
                self._ffgain = self.feedforward.gain
            else:
                self.feedforward = None
                self._ffgain = np.zeros((2, x.size))
            # road under the wheels (state feedback): hat interpolation on the same points
            wheel_rows = np.stack([interpolation_row(x, 0.0), interpolation_row(x, -ctrl.wheelbase)])
            self.history = int(mi.max()) + 1
            # gains on the history array (history, points): entry (m, j) = observed m steps ago
            flat = mi * pts.size + ji
            self._ffdense = np.zeros((2, self.history * pts.size))
            self._wheeldense = np.zeros((2, self.history * pts.size))
            np.add.at(self._ffdense, (slice(None), flat), self._ffgain)
            np.add.at(self._wheeldense, (slice(None), flat), wheel_rows)
        else:
            self.feedforward = None
            self.history = 1
            self._ffgain = np.zeros((2, 0))
        if feedback == "filter":
            self._phi, self._gu, self._gy = ctrl.filter.discretize(m, self.dt)
            self._noise_sd = np.sqrt(np.diag(ctrl.filter.R) / self.dt)
        self._xhat = np.zeros((self.n, m.n_states))
        self._u = np.zeros((self.n, 2))
        self._y = np.zeros((self.n, 4))
        self._hist = np.zeros((self.n, self.history, max(self.n_points, 1)))
        self._fresh = np.ones(self.n, dtype=bool)

    def reset(self, mask=None) -> None:
        """Forget the filter state and road history of all cars (or those in ``mask``)."""
        rows = slice(None) if mask is None else np.asarray(mask, dtype=bool)
        self._xhat[rows] = 0.0
        self._u[rows] = 0.0
        self._fresh[rows] = True

    def __call__(self, measurements, road=None, rows=None, applied=None) -> np.ndarray:
        """Forces (R, 2) [N] of the cars ``rows`` (default all) from their (R, k) inputs.

        ``applied`` (R, 2) [N]: the actuator forces that acted over the last period, when they
        differ from the ones this controller returned (saturation; an MR damper tracking it).
        """
        idx = np.arange(self.n) if rows is None else np.asarray(rows)
        if applied is not None:
            self._u[idx] = np.asarray(applied, dtype=float).reshape(idx.size, 2)
        y = np.asarray(measurements, dtype=float).reshape(idx.size, -1)
        ff = np.zeros((idx.size, 2))
        h_wheels = None
        if self.uses_road:
            h = np.asarray(road, dtype=float).reshape(idx.size, self.n_points)
            flat = advance_history(self._hist, None if rows is None else idx, h, self._fresh[idx])
            ff = matmul_rows(flat, self._ffdense)
            h_wheels = matmul_rows(flat, self._wheeldense)
        if self.feedback == "state":
            if y.shape[1] != 8:
                raise ValueError(f"measurements must hold the 8 vehicle states, got {y.shape[1]}")
            x = np.hstack([y, h_wheels])
        else:
            if y.shape[1] != 4:
                raise ValueError(f"measurements must hold the 4 strokes / stroke rates, got {y.shape[1]}")
            if self.noise_rng is not None:
                y = y + self._noise_sd * self.noise_rng.standard_normal(y.shape)
            fresh = self._fresh[idx]
            prev = np.where(fresh[:, None], y, self._y[idx])
            # x^(t_k) from x^(t_k-1), u over the last period and the mean measurement over it
            xh = self._xhat[idx]
            xh = np.where(fresh[:, None], xh, matmul_rows(xh, self._phi) + matmul_rows(self._u[idx], self._gu)
                          + matmul_rows(0.5 * (prev + y), self._gy))
            self._xhat[idx] = xh
            self._y[idx] = y
            x = xh
        u = -matmul_rows(x, self.ctrl.K) + ff
        self._u[idx] = u
        self._fresh[idx] = False
        return u
