"""N vehicles of the family (:mod:`halfcar_gym.physics.vehicles`) on their own roads, advanced by the
compiled :mod:`halfcar_gym.physics.vehicle_kernel`.

:class:`VehicleBatch` is the front end of :func:`halfcar_gym.physics.vehicle_kernel.advance` as
:class:`halfcar_gym.physics.simulator.HalfCarBatch` is the half car's: it owns the road grids
(one per track, spacing V dt, so that the foremost wheels meet one grid point per sub-step),
the states, the applied currents (or forces) and the divergence flags.  The metrics of a step
are :func:`metric_names`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from halfcar_gym.physics import kernels, vehicle_kernel, vehicles
from halfcar_gym.physics.metrics import PAPER_WEIGHTS
from halfcar_gym.physics.obstacles import EventRoad, make_event
from halfcar_gym.physics.params import FORCE_MAX, SUB_STEP, ParameterError, RoadParams, check_real, end_stop_params
from halfcar_gym.physics.road import ROAD_SOURCES
from halfcar_gym.physics.tracks import TRACKS, TwoTrackRoad
from halfcar_gym.support import compiling

__all__ = ["VehicleBatch", "corner_names", "metric_names", "metric_weights"]

MODELS = {"semi-active": kernels.SEMI_ACTIVE, "active": kernels.ACTIVE}


def corner_names(veh: vehicles.Vehicle) -> tuple[str, ...]:
    """The corners' names: "" (quarter car), front / rear (half car), front_left ... rear_right."""
    nc = len(veh.corners)
    if nc == 1:
        return ("",)
    names = []
    for c in veh.corners:
        axle = "front" if c.x > 0 else "rear"
        names.append(axle if veh.body_dofs < 3 else f"{axle}_{'left' if c.y > 0 else 'right'}")
    return tuple(names)


def metric_names(veh: vehicles.Vehicle) -> tuple[str, ...]:
    """The kernel's metrics by name: body accelerations, then per corner stroke, tyre, force."""
    body = ("heave_acc", "pitch_acc", "roll_acc")[: veh.body_dofs]
    corners = corner_names(veh)
    return body + tuple(f"{q}_{c}" if c else q for q in ("stroke", "tire", "force") for c in corners)


def metric_weights(veh: vehicles.Vehicle) -> tuple[float, ...]:
    """Eq. (26)'s weights over :func:`~halfcar_gym.physics.vehicle_simulator.metric_names`: the
    paper's rho_1 for heave, rho_2 for pitch and roll, and each corner the weights of its axle,
    shared by the axle's wheels (so that the full car on identical tracks scores as the half car)."""
    out = [PAPER_WEIGHTS["heave_acc"], PAPER_WEIGHTS["pitch_acc"], PAPER_WEIGHTS["pitch_acc"]][: veh.body_dofs]
    axles = [c.axle or ("front" if c.x >= 0 else "rear") for c in veh.corners]
    for q in ("stroke", "tire", "force"):
        for axle in axles:
            out.append(PAPER_WEIGHTS[f"{q}_{axle}"] / axles.count(axle))
    return tuple(out)


class VehicleBatch:
    """N cars of one vehicle and model on independent roads (every argument SI).

    ``tracks`` (:data:`~halfcar_gym.physics.tracks.TRACKS`): how the right track follows the left
    on a vehicle with two (the full car); a one-track vehicle rolls on the ``road_source`` road.
    ``max_lookahead`` [m]: the farthest preview ahead of the foremost wheels that will be read.
    ``end_stops`` and ``unilateral_tyres``: the physical limits of every corner (off by default,
    as :class:`~halfcar_gym.physics.simulator.HalfCarBatch`'s); with unilateral tyres
    :attr:`lift_off` (N, C) holds the seconds each wheel spent off the ground in the last step.
    ``events``: road events (:mod:`halfcar_gym.physics.obstacles`) at distances from the front
    wheels' start, across the whole road (every track), on the random road or, with
    ``random_road=False``, on a flat one.  ``max_lookbehind`` [m]: the farthest distance behind the
    foremost wheels that will be read (a late preview sensor); a car's road is the same for every value.
    """

    def __init__(self, vehicle: vehicles.Vehicle, n: int = 1, *, model: str = "semi-active",
                 road: RoadParams | None = None, tracks: str = "isotropic", road_source: str = "ou",
                 dt: float = SUB_STEP, substeps: int = 10, min_speed: float = 0.5, max_lookahead: float = 0.0,
                 force_max: float = FORCE_MAX, state_bound: float = 100.0, end_stops=None,
                 unilateral_tyres: bool = False, events=(), random_road: bool = True, max_lookbehind: float = 0.0):
        if model not in MODELS:
            raise ParameterError(f"model must be one of {sorted(MODELS)}, got {model!r}")
        if tracks not in TRACKS:
            raise ParameterError(f"tracks must be one of {TRACKS}, got {tracks!r}")
        if road_source not in ROAD_SOURCES:
            raise ParameterError(f"road_source must be one of {sorted(ROAD_SOURCES)}, got {road_source!r}")
        if isinstance(n, bool) or int(n) < 1:
            raise ParameterError(f"n must be a positive integer, got {n!r}")
        self.vehicle = vehicle
        self.n = int(n)
        self.model = model
        self.kind = MODELS[model]
        self.road = road or RoadParams()
        self.tracks = tracks
        self.road_source = road_source
        self.dt = check_real("dt", dt, 0.0, 0.01, strict_low=True, unit="s")
        self.substeps = int(substeps)
        self.min_speed = check_real("min_speed", min_speed, 0.0, strict_low=True, unit="m/s")
        self.max_lookahead = check_real("max_lookahead", max_lookahead, 0.0, unit="m")
        self.state_bound = float(state_bound)
        nc, nt = len(vehicle.corners), vehicle.tracks
        self.corners = nc
        self.names = metric_names(vehicle)
        self.events = tuple(make_event(e) for e in events)
        if not random_road and not self.events:
            raise ParameterError("random_road=False needs events (a flat road without events is no test)")
        self.random_road = bool(random_road)
        self.end_stops = end_stop_params(end_stops)
        if not isinstance(unilateral_tyres, bool | np.bool_):
            raise ParameterError(f"unilateral_tyres must be True or False, got {unilateral_tyres!r}")
        self.unilateral_tyres = bool(unilateral_tyres)
        self.params = vehicle_kernel.pack(vehicle, self.end_stops, self.unilateral_tyres)
        self.car_params = np.tile(self.params, (self.n, 1))
        if self.kind == kernels.SEMI_ACTIVE:
            self.action_low = np.zeros(nc)
            self.action_high = np.array([c.damper.current_max for c in vehicle.corners])
            self._lag_coef = np.array([1.0 if c.damper.current_time_constant == 0 else
                                       -math.expm1(-self.dt / c.damper.current_time_constant)
                                       for c in vehicle.corners])
        else:
            f = check_real("force_max", force_max, 0.0, strict_low=True, unit="N")
            self.action_low, self.action_high, self._lag_coef = np.full(nc, -f), np.full(nc, f), np.ones(nc)
        dx_min = self.min_speed * self.dt
        # the road of a reset starts its delays' history behind the front wheels whatever max_lookbehind
        # is (the same road for every value); the points further back repeat its first elevation
        self.max_lookbehind = check_real("max_lookbehind", max_lookbehind, 0.0, 1e4, unit="m")
        self._road_hist = int(math.ceil(float(vehicle.delays.max()) / dx_min)) + 2
        self._hist = max(self._road_hist, int(math.ceil(self.max_lookbehind / dx_min)) + 2)
        self._ahead = int(math.ceil(self.max_lookahead / dx_min)) + 2
        self._chunk = max(4096, 4 * self.substeps)
        self._size = self._hist + self._ahead + self._chunk + self.substeps
        self.state = np.zeros((self.n, vehicle.n_states))
        self.applied = np.zeros((self.n, nc))
        self.speeds = np.full(self.n, np.nan)
        self._road = np.zeros((self.n, nt, self._size))
        self._lag = np.zeros((self.n, nc))
        self._i0 = self._hist
        self._filled = 0
        self._sources: list = [None] * self.n
        self._act = np.zeros((self.n, nc))
        nm = len(self.names)
        self.mean_square = np.zeros((self.n, nm))
        self.last = np.full((self.n, nm), np.nan)
        self._acc = np.zeros((self.n, nm))
        self.clipped = np.zeros(self.n, dtype=bool)
        self.diverged = np.zeros(self.n, dtype=bool)
        self.lift_off = np.zeros((self.n, nc)) if self.unilateral_tyres else None
        # the kernel's arguments besides (actions, i0, lag, n_sub), bound once
        self._kernel_args = ((self.state, self.applied),
                             (self.action_low, self.action_high, self._act, self.clipped, self.car_params, self.kind,
                              self._road),
                             (self.dt, self._lag_coef, self.mean_square, self.last, self.diverged, self.state_bound,
                              kernels.STIFF_STEP, np.zeros((0, nc)) if self.lift_off is None else self.lift_off))

    def _source(self, speed: float, road: RoadParams | None = None):
        dx = speed * self.dt
        road = road or self.road
        if not self.random_road:
            src = None
        elif self.vehicle.tracks == 1:
            src = ROAD_SOURCES[self.road_source](road, dx)
        else:
            ys = [c.y for c in self.vehicle.corners]
            src = TwoTrackRoad(road, dx, self.tracks, max(ys) - min(ys), self.road_source)
        # sample k at distance (k - hist) V dt from the front wheels' start, as the half car's
        return EventRoad(src, self.events, dx, origin=self._road_hist) if self.events else src

    def _take(self, src, n: int) -> np.ndarray:
        h = src.take(n)
        return h[None] if h.ndim == 1 else h

    def reset(self, speeds, rngs: Sequence[np.random.Generator], mask: np.ndarray | None = None, *,
              cars: Sequence[vehicles.Vehicle | None] | None = None,
              roads: Sequence[RoadParams | None] | None = None) -> None:
        """Start the cars (all, or those where ``mask``) at ``speeds`` [m/s] on roads drawn from the
        road generators ``rngs[i]``, at rest on the road under their wheels.  ``cars[i]`` /
        ``roads[i]`` (None: the batch's own) give car i another vehicle of the same layout (a
        mismatched car) or another road for this episode."""
        idx = np.arange(self.n) if mask is None else np.flatnonzero(mask)
        sp = np.broadcast_to(np.asarray(speeds, dtype=float), (self.n,))
        if len(rngs) != self.n:
            raise ParameterError(f"rngs must hold one Generator per car ({self.n}), got {len(rngs)}")
        if mask is None or self._filled == 0:
            self._filled = self._size
            self._i0 = self._hist
        for i in idx:
            v = check_real("speed", sp[i], self.min_speed, 1000.0, unit="m/s")
            car = self.vehicle if cars is None or cars[i] is None else cars[i]
            if car is not self.vehicle:
                if [(c.x, c.y, c.track) for c in car.corners] != [(c.x, c.y, c.track) for c in self.vehicle.corners]:
                    raise ParameterError("cars[i] must have the batch's corner layout (positions and tracks)")
                self.car_params[i] = vehicle_kernel.pack(car, self.end_stops, self.unilateral_tyres)
            else:
                self.car_params[i] = self.params
            src = self._source(v, None if roads is None else roads[i])
            src.start(rngs[i])
            self._sources[i] = src
            start = self._i0 - self._road_hist
            self._road[i, :, start: self._filled] = self._take(src, self._filled - start)
            self._road[i, :, self._i0 - self._hist: start] = self._road[i, :, start: start + 1]
            self._lag[i] = vehicles.lags(self.vehicle, v, self.dt)
            self.speeds[i] = v
            self.state[i] = vehicles.static_state(car, self.wheel_road(i),
                                                         semi_active=self.kind == kernels.SEMI_ACTIVE)
            self.applied[i] = 0.0
            self.diverged[i] = False
            self.last[i] = np.nan

    def wheel_road(self, i: int) -> np.ndarray:
        """Road heights under car ``i``'s wheels now [m], as the kernel reads them."""
        out = np.empty(self.corners)
        for j, c in enumerate(self.vehicle.corners):
            row = self._road[i, c.track]
            g = float(self._lag[i, j])
            out[j] = row[self._i0] if g == 0.0 else kernels.rear_road(row, self._i0, g)
        return out

    def _ensure(self, n_ahead: int) -> None:
        if self._i0 + n_ahead < self._filled:
            return
        keep_from = self._i0 - self._hist
        kept = self._filled - keep_from
        self._road[:, :, :kept] = self._road[:, :, keep_from: self._filled]
        for i, src in enumerate(self._sources):
            if src is not None:
                self._road[i, :, kept:] = self._take(src, self._size - kept)
        self._i0 -= keep_from
        self._filled = self._size

    def step(self, actions) -> np.ndarray:
        """One control step (``substeps`` sub-steps) at ``actions`` (N, C) [A] or [N], clipped to the
        action range (:attr:`clipped`); returns the mean squares of the metrics over the step (N, M).
        Non-finite actions raise ValueError; a blown-up car is flagged in :attr:`diverged`."""
        if self._filled == 0:
            raise RuntimeError("call reset() before stepping")
        a = actions if type(actions) is np.ndarray and actions.shape == self._act.shape and \
            actions.dtype == np.float64 and actions.flags.c_contiguous else \
            np.array(np.broadcast_to(np.asarray(actions, dtype=float), (self.n, self.corners)), order="C")
        m = self.substeps
        if self.lift_off is not None:
            self.lift_off[:] = 0.0
        if self._i0 + m + 1 + self._ahead >= self._filled:
            self._ensure(m + 1 + self._ahead)
        head, mid, tail = self._kernel_args
        kernel = vehicle_kernel.advance
        if compiling.ready(kernel):
            ok = kernel(*head, a, *mid, self._i0, self._lag, m, *tail)
        else:
            ok = compiling.first_call(kernel, *head, a, *mid, self._i0, self._lag, m, *tail)
        if not ok:
            raise ValueError("actions must be finite; got NaN or infinite values")
        self._i0 += m
        return self.mean_square

    def road_buffer(self) -> tuple[np.ndarray, int]:
        """``(grid, i0)``: the live road buffers (N, T, M) [m], spaced ``speeds * dt`` apart, with the
        foremost wheels at grid point ``i0`` (read them, never write; valid until the next step)."""
        return self._road, self._i0

    def road_ahead(self, distances) -> np.ndarray:
        """Road heights at ``distances`` [m] (P,) ahead of the foremost wheels, per track: (N, T, P) [m]."""
        d = np.asarray(distances, dtype=float)
        if d.size and (d.min() < 0 or d.max() > self.max_lookahead + 1e-12):
            raise ValueError(f"distances must lie in [0, max_lookahead={self.max_lookahead}] m")
        pos = self._i0 + d[None, :] / (self.speeds[:, None] * self.dt)
        k = np.floor(pos).astype(np.intp)
        rows = np.arange(self.n)[:, None, None]
        tr = np.arange(self._road.shape[1])[None, :, None]
        lo = self._road[rows, tr, k[:, None, :]]
        return lo + (pos - k)[:, None, :] * (self._road[rows, tr, k[:, None, :] + 1] - lo)
