"""Two parallel wheel tracks (left, right) of one random road, for the full car.

The left and right profiles of a road are each the paper's road (Eq. 1, variance sigma^2,
correlation ``exp(-alpha_r |d|)``); how alike they are is the *coherence* of the two tracks.
Three models (``tracks=``):

* ``"identical"``: the right track is the left one (coherence 1; the full car does not roll);
* ``"independent"``: two independent realisations (coherence 0);
* ``"isotropic"``: the road surface is a homogeneous isotropic random field (Dodds and Robson,
  "The description of road surface roughness", J. Sound Vib. 31(2), 1973, 175-183): its
  correlation depends on the distance between two points only, so the tracks, ``B`` metres
  apart, have the cross-correlation ``sigma^2 exp(-alpha_r sqrt(d^2 + B^2))`` at a
  longitudinal lag d, the isotropic extension of Eq. (1).  Its cross-spectrum in wavenumber
  kappa [rad/m] is (Gradshteyn and Ryzhik 3.961.2)
  ``S_LR(kappa) = sigma^2 / pi * alpha_r B K1(B r) / r`` with ``r = sqrt(alpha_r^2 + kappa^2)``,
  so the coherence is ``gamma(kappa) = S_LR / S = B r K1(B r)`` (:func:`isotropic_coherence`): 1
  for long waves (kappa B << 1) and B = 0, falling to 0 for waves much shorter than the track
  width.  The limits ``B -> 0`` and ``B -> inf`` are the identical and the independent tracks.

The isotropic tracks are drawn by the spectral representation of a two-variate process
(Shinozuka's cosine sums, the paper's Eq. 43 in space): ``L = sum_k A_k cos(kappa_k x + phi_k)``,
``R = sum_k A_k (gamma_k cos(kappa_k x + phi_k) + sqrt(1 - gamma_k^2) cos(kappa_k x + psi_k))``
with independent phases, whose auto- and cross-spectra are ``S`` and ``gamma S`` at the
wavenumbers of :class:`halfcar_gym.physics.road.CosineRoad` with ``spacing="log"`` (equal ratios:
the long waves that move the body are resolved finely at any speed).  SI units.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import k1e

from halfcar_gym.physics.params import RoadParams, check_real
from halfcar_gym.physics.road import DEFAULT_WAVENUMBER_UPPER, ROAD_SOURCES, CosineRoad

__all__ = ["TRACKS", "ISOTROPIC_TERMS", "isotropic_coherence", "isotropic_cross_covariance", "TwoTrackRoad"]

#: the two-track models: right track identical to the left, independent of it, or isotropic
TRACKS = ("identical", "independent", "isotropic")
#: cosine terms of the isotropic tracks, log-spaced from 1e-3 rad/m to the grid's Nyquist wavenumber
#: pi / dx (628 rad/m at 10 m/s): about 50 per decade, a wavenumber step of 5 %, so a vehicle
#: resonance (relative width 2 zeta, 0.2 or more) meets several of them at any speed
ISOTROPIC_TERMS = 300


def isotropic_coherence(wavenumber, track_width: float, road: RoadParams) -> np.ndarray:
    """Coherence ``gamma = B r K1(B r)``, ``r = sqrt(alpha_r^2 + kappa^2)``, of two tracks
    ``track_width`` B [m] apart on the isotropic road, at wavenumbers kappa [rad/m] (in [0, 1])."""
    b = check_real("track_width", track_width, 0.0, unit="m")
    k = np.asarray(wavenumber, dtype=float)
    if b == 0.0:
        return np.ones_like(k)
    x = b * np.sqrt(road.alpha_r ** 2 + k * k)
    return x * k1e(x) * np.exp(-x)          # K1(x) = k1e(x) e^-x: no overflow for small x


def isotropic_cross_covariance(lag, track_width: float, road: RoadParams) -> np.ndarray:
    """``E[h_L(x) h_R(x + d)] = sigma^2 exp(-alpha_r sqrt(d^2 + B^2))`` [m^2] at lags d [m]."""
    b = check_real("track_width", track_width, 0.0, unit="m")
    d = np.asarray(lag, dtype=float)
    return road.variance * np.exp(-road.alpha_r * np.sqrt(d * d + b * b))


class TwoTrackRoad:
    """Source of a road's left and right tracks, one chunk (2, n) at a time, on a grid of ``dx`` [m].

    ``tracks``: one of :data:`TRACKS`; ``track_width`` B [m]; ``source``: the one-track generator
    (``"ou"`` or ``"cosine"``, :data:`~halfcar_gym.physics.road.ROAD_SOURCES`) of the identical
    and independent tracks; the isotropic tracks are cosine sums (``n_terms``, ``wavenumber_upper``,
    ``spacing`` as for :class:`~halfcar_gym.physics.road.CosineRoad`, log-spaced by default).
    """

    def __init__(self, road: RoadParams, dx: float, tracks: str = "isotropic", track_width: float = 1.5,
                 source: str = "ou", **cosine):
        if tracks not in TRACKS:
            raise ValueError(f"tracks must be one of {TRACKS}, got {tracks!r}")
        if source not in ROAD_SOURCES:
            raise ValueError(f"source must be one of {sorted(ROAD_SOURCES)}, got {source!r}")
        self.road = road
        self.dx = check_real("dx", dx, 0.0, strict_low=True, unit="m")
        self.tracks = tracks
        self.track_width = check_real("track_width", track_width, 0.0, 10.0, unit="m")
        if tracks == "isotropic":
            # up to the grid's Nyquist wavenumber, as the OU tracks' samples reach (at least the default)
            upper = max(DEFAULT_WAVENUMBER_UPPER, math.pi / self.dx)
            self._left = CosineRoad(road, dx, **{"spacing": "log", "n_terms": ISOTROPIC_TERMS,
                                                 "wavenumber_upper": upper, **cosine})
            g = isotropic_coherence(self._left.wavenumbers, self.track_width, road)
            self._gain = g
            self._own = self._left.amplitudes * np.sqrt(np.maximum(1.0 - g * g, 0.0))
            self._psi: np.ndarray | None = None
        else:
            self._left = ROAD_SOURCES[source](road, dx)
            self._right = ROAD_SOURCES[source](road, dx) if tracks == "independent" else None

    def start(self, rng: np.random.Generator) -> None:
        """Begin new tracks drawn from ``rng`` (the left track first, as a one-track road would)."""
        self._left.start(rng)
        if self.tracks == "isotropic":
            self._psi = rng.uniform(0.0, 2.0 * math.pi, self._left.n_terms)
        elif self._right is not None:
            self._right.start(rng.spawn(1)[0])          # its own stream: the left track is unchanged

    def take(self, n: int) -> np.ndarray:
        """The next ``n`` grid samples of both tracks, (2, n) [m]: left, right."""
        if self.tracks == "isotropic":
            if self._psi is None:
                raise RuntimeError("call start(rng) before take()")
            return np.stack(self._left.take_correlated(self._gain, self._own, self._psi, n))
        left = self._left.take(n)
        if self.tracks == "identical":
            return np.stack([left, left])
        return np.stack([left, self._right.take(n)])
