"""Random road profiles in space, paper section 2 (Eqs. 1-3) and section 7 (Eq. 43).

A road *source* produces the profile on a uniform spatial grid of spacing ``dx`` [m], one
chunk at a time, from a ``numpy.random.Generator``:

* :class:`OURoad`: the exponentially correlated process of Eq. (1),
  ``E[h(x) h(x + d)] = sigma^2 exp(-alpha_r |d|)``, sampled exactly as an AR(1) sequence
  ``h[k+1] = rho h[k] + sqrt(sigma^2 (1 - rho^2)) xi[k]`` with ``rho = exp(-alpha_r dx)``
  (no Euler step, any grid spacing).
* :class:`CosineRoad`: the paper's sum of cosines, Eq. (43) (Shinozuka's spectral
  representation, random phases and jittered frequencies), applied to the profile itself.

Spectra.  In space, with wavenumber kappa [rad m^-1], the profile's two-sided PSD is
``S(kappa) = sigma^2/pi * alpha_r / (kappa^2 + alpha_r^2)`` [m^3 rad^-1] (its integral over the
real line is sigma^2).  At speed V the temporal frequency is ``omega = V kappa`` and
``S_h(omega) = S(omega / V) / V``, which is Eq. (1).  The one-sided PSDs are twice the two-sided
ones: ``G(kappa) = 2 S(kappa)`` per rad m^-1, and per cycle m^-1 (n = kappa / 2 pi)
``G(n) = 4 pi S(2 pi n) = 4 sigma^2 alpha_r / (alpha_r^2 + (2 pi n)^2)`` [m^3].

Between grid points the profile is taken linear (:func:`profile_at`); front and rear wheels,
and the preview, read the same profile, so the rear input is the front's delayed by exactly
(a + b) / V (:func:`wheel_inputs`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy.signal import lfilter

from halfcar_gym.physics.params import RoadParams, check_real

__all__ = ["OURoad", "CosineRoad", "ou_profile", "spatial_psd", "profile_at", "wheel_inputs",
           "ROAD_SOURCES", "PAPER_N_TERMS", "PAPER_OMEGA_UPPER", "PAPER_JITTER",
           "DEFAULT_WAVENUMBER_UPPER", "LOG_WAVENUMBER_LOWER", "road_seeds", "episode_road_rng", "road_generators"]

#: Eq. (43) settings of section 7: N intervals, upper cut-off omega_u [rad s^-1], jitter
#: width Delta omega' as a fraction of Delta omega (the lower cut-off omega_l is 0).
PAPER_N_TERMS = 1000
PAPER_OMEGA_UPPER = 2.0 * math.pi * 100.0
PAPER_JITTER = 0.05
#: Lowest wavenumber of :class:`CosineRoad` with ``spacing="log"`` [rad m^-1]: wavelengths up to
#: 6 km; the variance below it, (2 sigma^2 / pi) arctan(kappa_l / alpha_r), is 0.1 % at 0.45 rad/m.
LOG_WAVENUMBER_LOWER = 1e-3
#: Default upper wavenumber of :class:`CosineRoad` [rad m^-1]: the paper's omega_u at 10 m/s
#: (shortest wavelength 0.1 m; 99.5 % of sigma^2 lies below it at alpha_r = 0.45 rad/m).
DEFAULT_WAVENUMBER_UPPER = PAPER_OMEGA_UPPER / 10.0


def spatial_psd(road: RoadParams, wavenumber) -> np.ndarray:
    """Two-sided spatial PSD of Eq. (1), ``S(kappa) = sigma^2 alpha_r / (pi (kappa^2 + alpha_r^2))``.

    ``wavenumber`` kappa [rad m^-1]; returns [m^2 / (rad m^-1)] = [m^3 rad^-1].
    """
    k = np.asarray(wavenumber, dtype=float)
    return road.variance / math.pi * road.alpha_r / (k * k + road.alpha_r ** 2)


def ou_profile(rng: np.random.Generator, n: int, dx: float, road: RoadParams,
               h_last: float | None = None) -> np.ndarray:
    """``n`` exact samples of the OU road spaced ``dx`` metres apart [m].

    With ``h_last`` the samples continue a profile whose previous point was ``h_last``;
    without it the first point is drawn from the stationary law N(0, sigma^2).
    """
    dx = check_real("dx", dx, 0.0, strict_low=True)
    rho = math.exp(-road.alpha_r * dx)
    sd = math.sqrt(road.variance)
    xi = rng.standard_normal(n)
    if h_last is None:
        xi[0] *= sd
        start = 0.0
        scale = np.full(n, sd * math.sqrt(1.0 - rho * rho))
        scale[0] = 1.0
        xi *= scale
    else:
        start = rho * float(h_last)
        xi *= sd * math.sqrt(1.0 - rho * rho)
    out, _ = lfilter([1.0], [1.0, -rho], xi, zi=[start])
    return out


class OURoad:
    """Stateful OU road source: :meth:`start` draws a new realisation, :meth:`take` continues it."""

    def __init__(self, road: RoadParams, dx: float):
        self.road = road
        self.dx = check_real("dx", dx, 0.0, strict_low=True)
        self._rng: np.random.Generator | None = None
        self._last: float | None = None

    def start(self, rng: np.random.Generator) -> None:
        """Begin a new stationary realisation drawn from ``rng``."""
        self._rng = rng
        self._last = None

    def take(self, n: int) -> np.ndarray:
        """The next ``n`` grid samples of the profile [m]."""
        if self._rng is None:
            raise RuntimeError("call start(rng) before take()")
        h = ou_profile(self._rng, n, self.dx, self.road, self._last)
        self._last = float(h[-1])
        return h


class CosineRoad:
    """Sum-of-cosines road, Eq. (43) applied to the profile in space.

    ``h(x) = sum_k sqrt(2 G(kappa_k) dkappa) cos(kappa'_k x + phi_k)``, k = 1..N, with the
    one-sided PSD ``G = 2 S`` (:func:`spatial_psd`), ``kappa_k = (k - 1/2) dkappa``,
    ``dkappa = kappa_u / N``, jittered wavenumbers ``kappa'_k = kappa_k + delta_k`` with
    ``delta_k`` uniform on ``[-jitter dkappa / 2, jitter dkappa / 2]`` and phases ``phi_k``
    uniform on [0, 2 pi), all drawn by :meth:`start`.  Its variance is
    ``sum_k G(kappa_k) dkappa ~= (2 sigma^2 / pi) arctan(kappa_u / alpha_r)`` [m^2].

    Working in space makes the statistics per metre independent of speed; the paper's
    temporal settings (omega_l = 0, omega_u = 2 pi 100 rad/s, N = 1000) at speed V correspond
    to ``kappa_u = omega_u / V`` (:meth:`at_speed`).  The profile repeats approximately every
    ``2 pi / dkappa`` metres (100 m at the defaults).  Grid samples are exact point values of
    this continuous profile (wavenumbers above pi / dx alias, as for any sampled profile).

    Parameters: ``road``; ``dx`` grid spacing [m]; ``n_terms`` N; ``wavenumber_upper``
    kappa_u [rad m^-1]; ``jitter`` Delta omega' / Delta omega [-] (paper: 0.05).
    ``spacing``: "uniform" (the paper's Eq. 43) or "log": N bins of equal ratio between
    :data:`LOG_WAVENUMBER_LOWER` and kappa_u, each term at its bin's geometric middle with the
    bin's width as dkappa (and jitter): as many terms per decade at long waves as at short ones,
    so that a resonance of a fast car meets many of them, and a profile that does not repeat.
    """

    block = 256   # samples between exact re-evaluations of the phases

    def __init__(self, road: RoadParams, dx: float, n_terms: int = PAPER_N_TERMS,
                 wavenumber_upper: float = DEFAULT_WAVENUMBER_UPPER, jitter: float = PAPER_JITTER,
                 spacing: str = "uniform"):
        self.road = road
        self.dx = check_real("dx", dx, 0.0, strict_low=True)
        if not isinstance(n_terms, (int, np.integer)) or isinstance(n_terms, bool) or n_terms < 1:
            raise ValueError(f"n_terms must be a positive integer, got {n_terms!r}")
        self.n_terms = int(n_terms)
        self.wavenumber_upper = check_real("wavenumber_upper", wavenumber_upper, 0.0, strict_low=True)
        self.jitter = check_real("jitter", jitter, 0.0, 1.0)
        if spacing == "uniform":
            self.dk = np.full(self.n_terms, self.wavenumber_upper / self.n_terms)
            self.wavenumbers = (np.arange(self.n_terms) + 0.5) * self.dk
        elif spacing == "log":
            if not LOG_WAVENUMBER_LOWER < self.wavenumber_upper:
                raise ValueError(f"wavenumber_upper must exceed {LOG_WAVENUMBER_LOWER} rad/m with spacing='log', "
                                 f"got {self.wavenumber_upper}")
            edges = np.geomspace(LOG_WAVENUMBER_LOWER, self.wavenumber_upper, self.n_terms + 1)
            self.dk = np.diff(edges)
            self.wavenumbers = np.sqrt(edges[:-1] * edges[1:])
        else:
            raise ValueError(f"spacing must be 'uniform' or 'log', got {spacing!r}")
        self.amplitudes = np.sqrt(2.0 * (2.0 * spatial_psd(road, self.wavenumbers)) * self.dk)
        self._k: np.ndarray | None = None
        self._phi: np.ndarray | None = None
        self._pos = 0

    @classmethod
    def at_speed(cls, road: RoadParams, dx: float, speed: float, n_terms: int = PAPER_N_TERMS,
                 omega_upper: float = PAPER_OMEGA_UPPER, jitter: float = PAPER_JITTER) -> CosineRoad:
        """The paper's temporal settings at ``speed`` [m s^-1]: ``kappa_u = omega_u / V``."""
        speed = check_real("speed", speed, 0.0, strict_low=True)
        omega_upper = check_real("omega_upper", omega_upper, 0.0, strict_low=True)
        return cls(road, dx, n_terms, omega_upper / speed, jitter)

    @property
    def variance(self) -> float:
        """Variance of the generated profile, ``sum_k amplitude_k^2 / 2`` [m^2]."""
        return float(0.5 * np.sum(self.amplitudes ** 2))

    def start(self, rng: np.random.Generator) -> None:
        """Draw new phases and wavenumber jitters from ``rng``; the profile starts at x = 0."""
        half = 0.5 * self.jitter * self.dk
        self._phi = rng.uniform(0.0, 2.0 * math.pi, self.n_terms)
        self._k = self.wavenumbers + rng.uniform(-half, half, self.n_terms)
        self._pos = 0

    def take(self, n: int) -> np.ndarray:
        """The next ``n`` grid samples of the profile [m] (compiled, O(n N) operations)."""
        if self._k is None:
            raise RuntimeError("call start(rng) before take()")
        n = int(n)
        out = np.empty(max(n, 0))
        _cosine_sum(self.amplitudes, self._k * self.dx, self._phi, self._pos, out, self.block)
        self._pos += out.size
        return out

    def take_correlated(self, gain, own, phases, n: int) -> tuple[np.ndarray, np.ndarray]:
        """The next ``n`` samples of the profile and of a second one with the same wavenumbers,
        ``sum_k (gain_k A_k cos(kappa'_k x + phi_k) + own_k cos(kappa'_k x + phases_k))`` [m]
        (a correlated track), in one pass."""
        if self._k is None:
            raise RuntimeError("call start(rng) before take()")
        n = max(int(n), 0)
        left, right = np.empty(n), np.empty(n)
        _correlated_sums(self.amplitudes, np.asarray(gain, dtype=float), np.asarray(own, dtype=float),
                         self._k * self.dx, self._phi, np.asarray(phases, dtype=float), self._pos, left, right,
                         self.block)
        self._pos += n
        return left, right


@njit(cache=True, fastmath=True)
def _cosine_sum(amp, kdx, phi, pos0, out, block):
    """``out[m] = sum_k amp_k cos(kdx_k (pos0 + m) + phi_k)``.

    Each term's phasor is computed exactly at the start of every block of ``block`` samples
    and rotated by ``exp(i kdx_k)`` within it (rounding error grows by about 1e-16 per step).
    """
    nk = amp.shape[0]
    n = out.shape[0]
    c = np.empty(nk)
    s = np.empty(nk)
    cr = np.cos(kdx)
    sr = np.sin(kdx)
    for j0 in range(0, n, block):
        for k in range(nk):
            th = kdx[k] * float(pos0 + j0) + phi[k]
            c[k] = amp[k] * math.cos(th)
            s[k] = amp[k] * math.sin(th)
        for m in range(j0, min(j0 + block, n)):
            acc = 0.0
            for k in range(nk):
                acc += c[k]
                cn = c[k] * cr[k] - s[k] * sr[k]
                s[k] = s[k] * cr[k] + c[k] * sr[k]
                c[k] = cn
            out[m] = acc


@njit(cache=True, fastmath=True)
def _correlated_sums(amp, gain, own, kdx, phi, psi, pos0, left, right, block):
    """``left[m] = sum_k amp_k cos(th_k)``, ``right[m] = sum_k (gain_k amp_k cos(th_k) + own_k cos(ps_k))``
    with ``th_k = kdx_k (pos0 + m) + phi_k``, ``ps_k = kdx_k (pos0 + m) + psi_k``: two correlated
    profiles in one pass (the phasors rotated as in :func:`_cosine_sum`)."""
    nk = amp.shape[0]
    n = left.shape[0]
    c, s, c2, s2 = np.empty(nk), np.empty(nk), np.empty(nk), np.empty(nk)
    cr = np.cos(kdx)
    sr = np.sin(kdx)
    for j0 in range(0, n, block):
        for k in range(nk):
            x = kdx[k] * float(pos0 + j0)
            c[k] = math.cos(x + phi[k])
            s[k] = math.sin(x + phi[k])
            c2[k] = math.cos(x + psi[k])
            s2[k] = math.sin(x + psi[k])
        for m in range(j0, min(j0 + block, n)):
            a = 0.0
            b = 0.0
            for k in range(nk):
                a += amp[k] * c[k]
                b += gain[k] * amp[k] * c[k] + own[k] * c2[k]
                cn = c[k] * cr[k] - s[k] * sr[k]
                s[k] = s[k] * cr[k] + c[k] * sr[k]
                c[k] = cn
                cn = c2[k] * cr[k] - s2[k] * sr[k]
                s2[k] = s2[k] * cr[k] + c2[k] * sr[k]
                c2[k] = cn
            left[m] = a
            right[m] = b


def profile_at(profile, dx: float, positions) -> np.ndarray:
    """Profile [m] at ``positions`` [m] from its first grid point, linear between grid points.

    ``profile`` holds grid samples spaced ``dx`` [m]; positions must lie in
    [0, (len(profile) - 1) dx].  The interpolation is the one the simulator uses.
    """
    dx = check_real("dx", dx, 0.0, strict_low=True)
    h = np.asarray(profile, dtype=float)
    if h.ndim != 1 or h.size < 2:
        raise ValueError(f"profile must be a 1-D array of at least 2 samples, got shape {h.shape}")
    s = np.asarray(positions, dtype=float) / dx
    if s.size and not (np.all(np.isfinite(s)) and s.min() >= 0.0 and s.max() <= h.size - 1):
        raise ValueError(f"positions must lie in [0, {(h.size - 1) * dx}] m (the profile's extent)")
    k = np.minimum(np.floor(s).astype(np.intp), h.size - 2)
    return h[k] + (s - k) * (h[k + 1] - h[k])


def wheel_inputs(profile, dx: float, positions, wheelbase: float) -> tuple[np.ndarray, np.ndarray]:
    """Road heights (front, rear) [m] with the front wheel at ``positions`` [m] on ``profile``.

    The rear wheel is ``wheelbase`` = a + b [m] behind, so at speed V it sees the front's input
    delayed by exactly (a + b) / V, Eq. (3).  Rear positions must lie on the profile too.
    """
    wheelbase = check_real("wheelbase", wheelbase, 0.0)
    x = np.asarray(positions, dtype=float)
    return profile_at(profile, dx, x), profile_at(profile, dx, x - wheelbase)


#: Road sources by name, as accepted by ``HalfCarBatch(road_source=...)`` and the environments.
ROAD_SOURCES: dict[str, type] = {"ou": OURoad, "cosine": CosineRoad}


# ------------------------------------------------------------------ seeding of road realisations
def road_seeds(seed: int, group: int, realizations: int) -> list[int]:
    """The seeds of road realisations 0 .. R-1 of ``group``: ``SeedSequence([seed, group, k])``.

    The seeding scheme of the benchmark's roads: the benchmark and
    :func:`halfcar_gym.evaluation.evaluate.evaluate` reset the environment of realisation k at
    speed index ``group`` with seed k of this list (common random numbers for every policy);
    :func:`halfcar_gym.analysis.montecarlo.simulate_rms` with ``speed_index=group`` drives the
    same roads through :func:`road_generators`.  Realisation k does not depend on R.
    """
    return [int(np.random.SeedSequence([int(seed), int(group), k]).generate_state(1)[0])
            for k in range(int(realizations))]


def episode_road_rng(rng: np.random.Generator) -> np.random.Generator:
    """The road generator of an episode, seeded by one draw from the episode's generator ``rng``.

    The road has its own generator so that the number of road samples generated, which
    depends on buffer refills, never shifts later draws of ``rng``.
    """
    return np.random.default_rng(int(rng.integers(0, 2**63 - 1, dtype=np.int64)))


def road_generators(seed: int, group: int, realizations: int) -> list[np.random.Generator]:
    """The road generators of :func:`road_seeds`: those of an environment reset with these seeds
    at a fixed speed (its speed draw, if any, comes before the road's)."""
    return [episode_road_rng(np.random.default_rng(s)) for s in road_seeds(seed, group, realizations)]
