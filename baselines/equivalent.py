"""Constant currents tabulated in speed: H-infinity mean-square equivalents and EL-optimal.

* ``hinf-equivalent`` / ``hinf-equivalent-preview``: the currents of
  :func:`halfcar_gym.control.equivalence.equivalent_currents` (paper section 8, Figs. 7-8) without
  preview (P_D = 0) and with the preview distance ``preview_distance`` (5 m by default);
* ``el-optimal``: the constant currents minimising the equivalent-linearization J of Eq. (26)
  at each speed (not in the paper; the best passive-adaptive setting for a known speed).

The table is a grid of speeds (``grid``, m/s); each node is computed when first needed and
the currents are linear in speed between nodes.  The speed is read from the observation.
"""

from __future__ import annotations

import functools
import warnings

import numpy as np
from scipy.optimize import minimize

from halfcar_gym.analysis.linearization import LinearizationWarning, equivalent_linearization
from halfcar_gym.control.equivalence import equivalent_currents
from halfcar_gym.physics.params import PREVIEW_DISTANCE, MRDamperParams, RoadParams, VehicleParams, check_real

from .base import Policy

__all__ = ["SpeedTable", "HinfEquivalent", "HinfEquivalentPreview", "ELOptimal", "el_optimal_currents",
           "el_optimal_axle_currents"]

DEFAULT_GRID = tuple(float(v) for v in range(1, 51))


@functools.lru_cache(maxsize=512)
def _equivalent_node(speed, preview_distance, measurement_noise, vehicle, front, rear, road):
    e = equivalent_currents(speed, preview_distance, measurement_noise=measurement_noise,
                            vehicle=vehicle, damper_front=front, damper_rear=rear, road=road)
    return e.current_front, e.current_rear


@functools.lru_cache(maxsize=512)
def el_optimal_currents(speed: float, vehicle: VehicleParams | None = None,
                        damper_front: MRDamperParams | None = None,
                        damper_rear: MRDamperParams | None = None,
                        road: RoadParams | None = None) -> tuple[float, float, float]:
    """(I_f, I_r, J) minimising the linearized J of Eq. (26) at speed V [m/s] (bounded search).

    A 5 x 5 grid on [0, I_max]^2 locates the basin; L-BFGS-B refines it within the bounds.
    """
    speed = check_real("speed", speed, 0.0, 1000.0, strict_low=True)
    df = damper_front or MRDamperParams()
    dr = damper_rear or MRDamperParams()
    kw = dict(vehicle=vehicle, damper_front=df, damper_rear=dr, road=road)

    def j(x):
        i_f = float(np.clip(x[0], 0.0, df.current_max))
        i_r = float(np.clip(x[1], 0.0, dr.current_max))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", LinearizationWarning)
            return equivalent_linearization(speed, i_f, i_r, tol=1e-9, **kw).J

    grid = [(a, b) for a in np.linspace(0, df.current_max, 5) for b in np.linspace(0, dr.current_max, 5)]
    best = min(grid, key=j)
    res = minimize(j, np.array(best), method="L-BFGS-B",
                   bounds=[(0.0, df.current_max), (0.0, dr.current_max)], options=dict(eps=1e-5))
    x = np.clip(res.x, 0.0, [df.current_max, dr.current_max])
    return float(x[0]), float(x[1]), float(j(x))


class SpeedTable(Policy):
    """Constant currents interpolated in the observed speed on a lazily filled grid."""

    models = ("semi-active",)

    def __init__(self, env, grid=DEFAULT_GRID):
        super().__init__(env)
        g = np.asarray(sorted(float(v) for v in grid))
        if g.size < 1 or g[0] <= 0:
            raise ValueError("grid must hold positive speeds [m/s]")
        self.grid = g
        self._nodes: dict[float, tuple[float, float]] = {}

    def node(self, speed: float) -> tuple[float, ...]:
        """Currents [A] at a grid speed, one per corner (front, rear on the half car)."""
        raise NotImplementedError

    def _node(self, v: float) -> np.ndarray:
        if v not in self._nodes:
            self._nodes[v] = self.node(v)
        return np.asarray(self._nodes[v])

    def currents(self, speed: float) -> np.ndarray:
        """Currents [A] at ``speed`` [m/s], linear between grid nodes, constant beyond."""
        g = self.grid
        if speed <= g[0]:
            return self._node(float(g[0]))
        if speed >= g[-1]:
            return self._node(float(g[-1]))
        k = int(np.searchsorted(g, speed)) - 1
        w = (speed - g[k]) / (g[k + 1] - g[k])
        lo = self._node(float(g[k]))
        return lo if w == 0 else (1 - w) * lo + w * self._node(float(g[k + 1]))

    def _physical(self, obs: np.ndarray) -> np.ndarray:
        v = self.layout.get(obs, "speed")
        out = np.empty((obs.shape[0], self.current_max.size))
        for s in np.unique(v):
            out[v == s] = self.currents(float(s))
        return out


class HinfEquivalent(SpeedTable):
    """Currents whose MR mean-square force equals the H-infinity combined force's, P_D = 0."""

    preview_distance = 0.0

    def __init__(self, env, grid=DEFAULT_GRID, measurement_noise: bool = True,
                 preview_distance: float | None = None):
        super().__init__(env, grid)
        if preview_distance is not None:
            self.preview_distance = check_real("preview_distance", preview_distance, 0.0)
        self.measurement_noise = bool(measurement_noise)

    def node(self, speed: float) -> tuple[float, float]:
        c = self.config
        return _equivalent_node(speed, self.preview_distance, self.measurement_noise, c.vehicle,
                                c.damper_front, c.damper_rear, c.road)


class HinfEquivalentPreview(HinfEquivalent):
    """As :class:`HinfEquivalent` for the H-infinity design with preview (P_D = 5 m)."""

    preview_distance = PREVIEW_DISTANCE


class ELOptimal(SpeedTable):
    """Constant currents minimising the linearized J at each speed (one per axle on every vehicle)."""

    vehicles = ("half", "quarter", "full")

    def node(self, speed: float) -> tuple[float, ...]:
        c = self.config
        if self.vehicle is not None:
            currents, _ = el_optimal_axle_currents(self.vehicle, speed, c.road, c.tracks)
            return currents
        i_f, i_r, _ = el_optimal_currents(speed, c.vehicle, c.damper_front, c.damper_rear, c.road)
        return i_f, i_r


@functools.lru_cache(maxsize=128)
def el_optimal_axle_currents(vehicle, speed: float, road: RoadParams | None = None,
                             tracks: str = "isotropic") -> tuple[tuple[float, ...], float]:
    """Each corner's current [A] (one per axle) minimising the linearized J of a family vehicle
    (:func:`halfcar_gym.analysis.family.equivalent_linearization`) at ``speed`` [m/s], and that J:
    the half car's search (a grid locates the basin, L-BFGS-B refines it within [0, I_max])."""
    from halfcar_gym.analysis.family import equivalent_linearization as family_linearization

    speed = check_real("speed", speed, 0.0, 1000.0, strict_low=True)
    axle = [1 if c.x < 0 else 0 for c in vehicle.corners]
    n = max(axle) + 1
    imax = [min(c.damper.current_max for c, k in zip(vehicle.corners, axle) if k == a) for a in range(n)]

    def corners(x):
        return tuple(float(np.clip(x[k], 0.0, imax[k])) for k in axle)

    def j(x):
        return family_linearization(vehicle, speed, corners(x), road=road, tracks=tracks, tol=1e-9).J

    grid = [np.array(p) for p in np.stack(np.meshgrid(*[np.linspace(0, m, 5) for m in imax]), -1).reshape(-1, n)]
    best = min(grid, key=j)
    res = minimize(j, best, method="L-BFGS-B", bounds=[(0.0, m) for m in imax], options=dict(eps=1e-5))
    x = np.clip(res.x, 0.0, imax)
    return corners(x), float(j(x))
