"""Random road profiles in space, paper section 2 (Eqs. 1-3) and section 7 (Eq. 43).

A road *source* produces the profile on a uniform spatial grid of spacing ``dx`` [m], one
chunk at a time, from a ``numpy.random.Generator``:

* :class:`OURoad`: the exponentially correlated process of Eq. (1),
  ``E[h(x) h(x + d)] = sigma^2 exp(-alpha_r |d|)``, sampled exactly as an AR(1) sequence
  ``h[k+1] = rho h[k] + sqrt(sigma^2 (1 - rho^2)) xi[k]`` with ``rho = exp(-alpha_r dx)``
  (no Euler step, any grid spacing).

Between grid points the profile is taken linear; front and rear wheels, and the preview,
read the same profile, so the rear input is the front's delayed by exactly (a + b) / V.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import lfilter

from .params import RoadParams, check_real

__all__ = ["OURoad", "ou_profile", "ROAD_SOURCES"]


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


#: Road sources by name, as accepted by ``HalfCarBatch(road_source=...)`` and the environments.
ROAD_SOURCES: dict[str, type] = {"ou": OURoad}
