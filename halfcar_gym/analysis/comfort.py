"""Ride comfort by ISO 2631-1: frequency weightings, weighted rms, VDV, MTVV, seat accelerations.

The paper judges a suspension by its index J (Eq. 26); vehicle engineers judge ride comfort by
the frequency-weighted accelerations of ISO 2631-1:1997.  The weightings are the standard's
analytic definitions (Annex A, Table A.2 parameters f1..f6 [Hz], Q4..Q6, gain K)::

    band limiting  H_h = s^2 / (s^2 + w1 s / Q1 + w1^2)          high-pass, Q1 = 1/sqrt(2)
                   H_l = w2^2 / (s^2 + w2 s / Q2 + w2^2)          low-pass,  Q2 = 1/sqrt(2)
    a-v transition H_t = (1 + s/w3) / (1 + s/(Q4 w4) + s^2/w4^2)
    upward step    H_s = (w5/w6)^2 (1 + s/(Q5 w5) + s^2/w5^2) / (1 + s/(Q6 w6) + s^2/w6^2)
    W = K H_h H_l H_t H_s,   w_i = 2 pi f_i,  s = j 2 pi f

An infinite f_i drops its factor (f3 = inf: no zero; f4 = inf too: no transition; f5 = f6 =
inf: no step).  ``Wk`` weighs vertical acceleration at the seat [m s^-2], ``We`` rotational
acceleration [rad s^-2] (pitch here; the standard's axis multiplying factors k, e.g.
0.40 m/rad for pitch at the seat surface, are not applied), ``Wd`` horizontal acceleration.

Time-domain measures of a sampled, already weighted signal a_w(t) (ISO 2631-1, 6.1-6.3):
the weighted rms ``sqrt(mean a_w^2)``, the vibration dose value ``VDV = (int a_w^4 dt)^(1/4)``
[m s^-1.75] and the maximum transient vibration value ``MTVV``, the largest running rms over
``window`` = 1 s (linear integration).

Seat positions: the body is rigid with pitch angle theta positive nose up (the front axle
rises by ``a theta``, see :mod:`halfcar_gym.physics.kernels`), so a point at signed distance x [m]
ahead of the centre of gravity (x < 0 behind it) has the vertical acceleration
``heave_acc + x pitch_acc``; x = 0 is the centre of gravity.

Filtering a sampled signal uses the weighting's state space discretised at the sampling step,
by default with a first-order hold (exact for an input linear between samples; bilinear and
zero-order hold are offered); :func:`discretization_error` states the error of the discrete
response against the continuous one.  The filter loop is a compiled kernel, one car (row) at a time in
time order, so a row's bits do not depend on how many rows are filtered together.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy import signal as _signal

__all__ = [
    "WEIGHTINGS",
    "WeightingFilter",
    "weighting",
    "weighting_filter",
    "DiscreteWeighting",
    "discretize",
    "discretization_error",
    "RowFilter",
    "filter_sample",
    "filter_signal",
    "weighted_rms",
    "vdv",
    "mtvv",
    "running_rms",
    "seat_acceleration",
    "seat_row",
    "stationary_weighted_rms",
    "stationary_comfort_rms",
]

_INF = math.inf

#: Table A.2 of ISO 2631-1 (f in Hz): band limits f1, f2; a-v transition f3, f4, Q4; upward
#: step f5, Q5, f6, Q6; gain K.
WEIGHTINGS: dict[str, dict[str, float]] = {
    "Wk": dict(f1=0.4, f2=100.0, f3=12.5, f4=12.5, q4=0.63, f5=2.37, q5=0.91, f6=3.35, q6=0.91, k=1.0),
    "Wd": dict(f1=0.4, f2=100.0, f3=2.0, f4=2.0, q4=0.63, f5=_INF, q5=1.0, f6=_INF, q6=1.0, k=1.0),
    "Wc": dict(f1=0.4, f2=100.0, f3=8.0, f4=8.0, q4=0.63, f5=_INF, q5=1.0, f6=_INF, q6=1.0, k=1.0),
    "We": dict(f1=0.4, f2=100.0, f3=1.0, f4=1.0, q4=0.63, f5=_INF, q5=1.0, f6=_INF, q6=1.0, k=1.0),
    "Wj": dict(f1=0.4, f2=100.0, f3=_INF, f4=_INF, q4=1.0, f5=3.75, q5=0.91, f6=5.32, q6=0.91, k=1.0),
    "Wf": dict(f1=0.08, f2=0.63, f3=_INF, f4=0.25, q4=0.86, f5=0.0625, q5=0.80, f6=0.10, q6=0.80, k=1.0),
}

_Q_BAND = 1.0 / math.sqrt(2.0)


def _params(name: str) -> dict[str, float]:
    if not isinstance(name, str) or name not in WEIGHTINGS:
        raise ValueError(f"weighting must be one of {sorted(WEIGHTINGS)}, got {name!r}")
    return WEIGHTINGS[name]


def _sections(name: str) -> list[tuple[float, float, float, float, float]]:
    """Second-order sections (b2, b1, b0, w, Q) of ``(b2 s^2 + b1 s + b0) / (s^2 + w s/Q + w^2)``."""
    p = _params(name)
    w = {i: 2.0 * math.pi * p[f"f{i}"] for i in range(1, 7)}
    out = [(1.0, 0.0, 0.0, w[1], _Q_BAND),               # H_h
           (0.0, 0.0, w[2] ** 2, w[2], _Q_BAND)]          # H_l
    if math.isfinite(w[4]):                               # H_t = w4^2 (1 + s/w3) / den
        b1 = w[4] ** 2 / w[3] if math.isfinite(w[3]) else 0.0
        out.append((0.0, b1, w[4] ** 2, w[4], p["q4"]))
    if math.isfinite(w[5]) and math.isfinite(w[6]):       # H_s = (w5/w6)^2 num5 / den6 (w5^2, w6^2 cancel)
        out.append((1.0, w[5] / p["q5"], w[5] ** 2, w[6], p["q6"]))
    return out


def _check_frequencies(f) -> np.ndarray:
    f = np.asarray(f, dtype=float)
    if not np.all(np.isfinite(f)) or np.any(f < 0):
        raise ValueError("f must hold finite non-negative frequencies [Hz]")
    return f


def weighting(name: str, f) -> np.ndarray:
    """Complex response W(j 2 pi f) of ISO 2631-1 weighting ``name`` at frequencies ``f`` [Hz].

    ``name``: one of :data:`WEIGHTINGS` ("Wk", "We", "Wd", "Wc", "Wj", "Wf").  The result has
    the shape of ``f`` and is dimensionless (weighted acceleration per acceleration).
    """
    sections = _sections(name)
    f = _check_frequencies(f)
    s = 2j * math.pi * f
    h = np.full(f.shape, complex(_params(name)["k"]))
    for b2, b1, b0, w, q in sections:
        h = h * (b2 * s ** 2 + b1 * s + b0) / (s ** 2 + (w / q) * s + w ** 2)
    return h


@dataclass(frozen=True, eq=False)
class WeightingFilter:
    """Continuous state space ``dx/dt = A x + B u``, ``y = C x + D u`` of a weighting.

    u is the unweighted acceleration, y the weighted one (same unit); time in s.  Built as the
    cascade of the standard's second-order sections, each in the scaled form
    ``dx1/dt = w x2``, ``dx2/dt = -w x1 - (w/Q) x2 + w u`` (well conditioned at 100 Hz).
    """

    name: str
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: float

    @property
    def order(self) -> int:
        """Number of states."""
        return self.A.shape[0]

    def transfer_function(self) -> tuple[np.ndarray, np.ndarray]:
        """(numerator, denominator) polynomial coefficients in s, highest power first."""
        num, den = _signal.ss2tf(self.A, self.B[:, None], self.C[None, :], np.array([[self.D]]))
        return num[0], den

    def to_statespace(self):
        """The filter as a ``control.StateSpace`` (input: acceleration, output: weighted)."""
        import control

        return control.ss(self.A, self.B[:, None], self.C[None, :], np.array([[self.D]]))


def weighting_filter(name: str) -> WeightingFilter:
    """The continuous-time state space of weighting ``name`` (see :class:`WeightingFilter`)."""
    a = np.zeros((0, 0))
    b = np.zeros(0)
    c = np.zeros(0)
    d = float(_params(name)["k"])
    for b2, b1, b0, w, q in _sections(name):
        a2 = np.array([[0.0, w], [-w, -w / q]])
        bb2 = np.array([0.0, w])
        # b2 s^2 + b1 s + b0 = b2 den + (b1 - b2 w/Q) s + (b0 - b2 w^2); x1 = w^2 u/den, x2 = w s u/den
        c2 = np.array([(b0 - b2 * w * w) / (w * w), (b1 - b2 * w / q) / w])
        n = a.shape[0]
        big = np.zeros((n + 2, n + 2))
        big[:n, :n] = a
        big[n:, :n] = np.outer(bb2, c)
        big[n:, n:] = a2
        a = big
        b = np.concatenate([b, bb2 * d])
        c = np.concatenate([b2 * c, c2])
        d = b2 * d
    return WeightingFilter(name=name, A=a, B=b, C=c, D=d)


@dataclass(frozen=True, eq=False)
class DiscreteWeighting:
    """``x[k+1] = A x[k] + B u[k]``, ``y[k] = C x[k] + D u[k]`` at sampling step ``dt`` [s]."""

    name: str
    dt: float
    method: str
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: float

    def response(self, f) -> np.ndarray:
        """Complex response at frequencies ``f`` [Hz] (z = exp(j 2 pi f dt))."""
        f = _check_frequencies(f)
        z = np.exp(2j * math.pi * f * self.dt).ravel()
        n = self.A.shape[0]
        x = np.linalg.solve(z[:, None, None] * np.eye(n) - self.A[None], np.broadcast_to(
            self.B.astype(complex), (z.size, n))[..., None])[..., 0]
        return (x @ self.C + self.D).reshape(f.shape)

    def packed(self) -> np.ndarray:
        """The system as one (n + 1, n + 1) array ``[[A, B], [C, D]]`` (what :func:`filter_sample` reads)."""
        n = self.A.shape[0]
        m = np.empty((n + 1, n + 1))
        m[:n, :n] = self.A
        m[:n, n] = self.B
        m[n, :n] = self.C
        m[n, n] = self.D
        return m


_METHODS = ("bilinear", "foh", "zoh")


def discretize(name: str, dt: float, method: str = "foh") -> DiscreteWeighting:
    """Weighting ``name`` discretised at the sampling step ``dt`` [s].

    ``method``: "foh" (the default; exact for an input linear between samples), "bilinear"
    (Tustin) or "zoh" (exact for an input constant between samples).
    """
    if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive sampling step [s], got {dt!r}")
    if method not in _METHODS:
        raise ValueError(f"method must be one of {_METHODS}, got {method!r}")
    wf = weighting_filter(name)
    ad, bd, cd, dd, _ = _signal.cont2discrete((wf.A, wf.B[:, None], wf.C[None, :], np.array([[wf.D]])),
                                              float(dt), method=method)
    return DiscreteWeighting(name=name, dt=float(dt), method=method, A=np.ascontiguousarray(ad),
                             B=np.ascontiguousarray(bd[:, 0]), C=np.ascontiguousarray(cd[0]),
                             D=float(dd[0, 0]))


def discretization_error(name: str, dt: float, f_max: float = 80.0, method: str = "foh",
                         f_min: float = 0.5) -> float:
    """Largest ``|H_d / W - 1|`` over the one-third-octave bands f_min..f_max [Hz].

    The error of the discretised weighting's response against the continuous one: for Wk and We
    at 0.5 ms (the simulator's sub-step) 0.03 % to 20 Hz and 0.5 % to 80 Hz with "foh"
    (bilinear: 0.04 % and 1.1 %).
    """
    bands = 10.0 ** (np.arange(-30, 31) / 10.0)
    f = bands[(bands >= f_min * 0.99) & (bands <= f_max * 1.01)]
    if f.size == 0:
        raise ValueError(f"no one-third-octave band between f_min={f_min} and f_max={f_max} Hz")
    return float(np.max(np.abs(discretize(name, dt, method).response(f) / weighting(name, f) - 1.0)))


@njit(cache=True, error_model="numpy")
def filter_sample(m, x, u, tmp):  # pragma: no cover - compiled
    """One sample of a discretised weighting ``m = [[A, B], [C, D]]`` (:meth:`DiscreteWeighting.packed`):
    returns ``y = C x + D u`` and advances the state ``x`` (n,) in place to ``A x + B u`` (``tmp``
    (n,) scratch).  The one arithmetic of every filter here (:class:`RowFilter`, the environments'
    comfort channels)."""
    k = x.shape[0]
    y = m[k, k] * u
    for i in range(k):
        y += m[k, i] * x[i]
    for i in range(k):
        s = m[i, k] * u
        for j in range(k):
            s += m[i, j] * x[j]
        tmp[i] = s
    for i in range(k):
        x[i] = tmp[i]
    return y


@njit(cache=True, error_model="numpy")
def _filter_rows(m, u, state, out, start, sumsq):  # pragma: no cover - compiled
    """Filter each row of u (R, T) in time order from ``state`` (R, n), updated in place.

    out (R, T) receives the weighted samples; sumsq (R,) accumulates the squares of those with
    time index >= start (sequential sums, one row at a time: bits independent of R).
    """
    n_rows, n_t = u.shape
    tmp = np.empty(state.shape[1])
    for r in range(n_rows):
        x = state[r]
        acc = 0.0
        for t in range(n_t):
            y = filter_sample(m, x, u[r, t], tmp)
            out[r, t] = y
            if t >= start:
                acc += y * y
        sumsq[r] += acc


class RowFilter:
    """A discretised weighting applied to R signals (cars) chunk by chunk, states carried.

    :meth:`push` filters the next (R, T) samples and adds the squares of the weighted samples
    from index ``start`` on to :attr:`sum_squares` (R,).
    """

    def __init__(self, disc: DiscreteWeighting, rows: int):
        self.disc = disc
        self._packed = disc.packed()
        self.state = np.zeros((int(rows), disc.A.shape[0]))
        self.sum_squares = np.zeros(int(rows))

    def push(self, u: np.ndarray, start: int = 0) -> np.ndarray:
        """Weighted samples of ``u`` (R, T); squares from column ``start`` on are accumulated."""
        u = np.ascontiguousarray(u, dtype=np.float64)
        out = np.empty_like(u)
        _filter_rows(self._packed, u, self.state, out, int(start), self.sum_squares)
        return out


def filter_signal(name: str, x, dt: float, method: str = "foh") -> np.ndarray:
    """Weighted signal: ``x`` (T,) or (R, T) sampled every ``dt`` [s], filtered from rest."""
    x = np.asarray(x, dtype=float)
    if x.ndim not in (1, 2) or x.shape[-1] < 1:
        raise ValueError(f"x must be a non-empty (T,) or (R, T) signal, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("x must be finite; got NaN or infinite samples")
    rows = np.atleast_2d(x)
    y = RowFilter(discretize(name, dt, method), rows.shape[0]).push(rows)
    return y[0] if x.ndim == 1 else y


def _weighted(x, dt, weighting_name, transient, min_samples=2) -> np.ndarray:
    """The weighted samples after ``transient`` [s] of a 1-d signal (checked)."""
    x = np.asarray(x, dtype=float)
    if x.ndim != 1:
        raise ValueError(f"signal must be one-dimensional (T,), got shape {x.shape}")
    if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive sampling step [s], got {dt!r}")
    if not (math.isfinite(transient) and transient >= 0):
        raise ValueError(f"transient must be a non-negative time [s], got {transient!r}")
    skip = int(round(transient / dt))
    if x.size - skip < min_samples:
        raise ValueError(f"signal too short: {x.size} samples of {dt:g} s leave {max(x.size - skip, 0)} after the "
                         f"{transient:g} s transient; need at least {min_samples}")
    y = x if weighting_name is None else filter_signal(weighting_name, x, dt)
    if not np.all(np.isfinite(y)):
        raise ValueError("signal must be finite; got NaN or infinite samples")
    return y[skip:]


def weighted_rms(x, dt: float, weighting: str | None = None, transient: float = 0.0) -> float:
    """a_w: rms of the weighted signal (ISO 2631-1 Eq. 1) [unit of x].

    ``x`` (T,) sampled every ``dt`` [s]; with ``weighting`` a name it is first filtered from
    rest (else it is taken as weighted); the first ``transient`` [s] are left out.
    """
    y = _weighted(x, dt, weighting, transient)
    return float(math.sqrt(np.mean(y * y)))


def vdv(x, dt: float, weighting: str | None = None, transient: float = 0.0) -> float:
    """Vibration dose value ``(sum a_w^4 dt)^(1/4)`` (ISO 2631-1 Eq. 8) [m s^-1.75 for m s^-2]."""
    y = _weighted(x, dt, weighting, transient)
    return float(np.sum(y ** 4) * dt) ** 0.25


def running_rms(x, dt: float, weighting: str | None = None, transient: float = 0.0,
                window: float = 1.0) -> np.ndarray:
    """Running rms over the last ``window`` [s] at every sample with a full window (ISO Eq. 6)."""
    if not (math.isfinite(window) and window > 0):
        raise ValueError(f"window must be a positive time [s], got {window!r}")
    m = max(int(round(window / dt)), 1) if isinstance(dt, int | float) and dt > 0 else 1
    y = _weighted(x, dt, weighting, transient, min_samples=max(m, 2))
    c = np.concatenate([[0.0], np.cumsum(y * y)])
    return np.sqrt(np.maximum(c[m:] - c[:-m], 0.0) / m)


def mtvv(x, dt: float, weighting: str | None = None, transient: float = 0.0, window: float = 1.0) -> float:
    """Maximum transient vibration value: the largest running rms over ``window`` [s] (ISO Eq. 7)."""
    return float(np.max(running_rms(x, dt, weighting, transient, window)))


def seat_acceleration(heave_acc, pitch_acc, x: float = 0.0):
    """Vertical acceleration [m s^-2] of a body point x [m] ahead of the c.g. (x < 0: behind).

    ``heave_acc + x pitch_acc`` with pitch positive nose up; x = 0 is the centre of gravity.
    """
    if not math.isfinite(x):
        raise ValueError(f"x must be a finite distance from the centre of gravity [m], got {x!r}")
    return np.asarray(heave_acc, dtype=float) + x * np.asarray(pitch_acc, dtype=float)


def seat_row(model, x: float = 0.0) -> np.ndarray:
    """State row of the seat acceleration at x [m] ahead of the c.g. in a linear model."""
    return seat_acceleration(model.C[model.output_index("heave_acc")], model.C[model.output_index("pitch_acc")], x)


def stationary_weighted_rms(model, row: np.ndarray, name: str) -> float:
    """Exact stationary rms of the weighted output ``row @ x`` of a linear model [SI].

    The weighting's states are appended to the model (input: the output row, no control
    input), and the augmented covariance is solved with the delayed rear input
    (:func:`halfcar_gym.analysis.covariance.delayed_lyapunov`, Eq. A.13).
    """
    from halfcar_gym.analysis.covariance import delayed_lyapunov

    wf = weighting_filter(name)
    row = np.asarray(row, dtype=float)
    n, k = model.n_states, wf.order
    if row.shape != (n,):
        raise ValueError(f"row must have shape ({n},), got {row.shape}")
    if model.noise_intensity == 0.0:
        return 0.0
    f = np.zeros((n + k, n + k))
    f[:n, :n] = model.F
    f[n:, :n] = np.outer(wf.B, row)
    f[n:, n:] = wf.A
    pad = np.zeros(k)
    out_row = np.concatenate([wf.D * row, wf.C])[None, :]
    var = delayed_lyapunov(f, np.concatenate([model.D1, pad]), np.concatenate([model.D2, pad]),
                           model.noise_intensity, model.delay, rows=out_row)
    return math.sqrt(max(float(var[0, 0]), 0.0))


def stationary_comfort_rms(model) -> dict[str, float]:
    """:data:`~halfcar_gym.physics.metrics.COMFORT_METRIC_NAMES` of a linear model: Wk-weighted heave
    acceleration at the c.g. [m s^-2] and We-weighted pitch acceleration [rad s^-2]."""
    return {"heave_acc_wk": stationary_weighted_rms(model, model.C[model.output_index("heave_acc")], "Wk"),
            "pitch_acc_we": stationary_weighted_rms(model, model.C[model.output_index("pitch_acc")], "We")}
