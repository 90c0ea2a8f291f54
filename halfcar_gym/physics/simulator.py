"""N nonlinear half cars, each on its own random road, advanced by the compiled kernel.

:class:`HalfCarBatch` is the one front-end of :func:`halfcar_gym.physics.kernels.advance`: the single
environment uses it with N = 1, the vector environment and the Monte-Carlo analysis with N > 1.
It owns the road grids (spacing V dt, so the front wheel meets one grid point per sub-step),
the vehicle states, the applied currents (or forces) and the bookkeeping of divergence.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np

from halfcar_gym.physics import kernels
from halfcar_gym.physics.obstacles import EventRoad, make_event
from halfcar_gym.physics.params import (
    SUB_STEP,
    MRDamperParams,
    ParameterError,
    RoadParams,
    VehicleParams,
    check_real,
    end_stop_params,
)
from halfcar_gym.physics.road import ROAD_SOURCES
from halfcar_gym.support import compiling

__all__ = ["HalfCarBatch", "StepResult", "SimulationDiverged", "static_equilibrium", "MODELS", "INTEGRATORS"]

MODELS = {"semi-active": kernels.SEMI_ACTIVE, "active": kernels.ACTIVE}
#: Integrators by name, as ``stiff_step`` of :func:`halfcar_gym.physics.kernels.advance`: "adaptive"
#: splits a sub-step where the MR dampers are stiff (no divergence over the advertised speeds,
#: roads and currents); "fixed" is one RK4 step per sub-step whatever the state.
INTEGRATORS = {"adaptive": kernels.STIFF_STEP, "fixed": 0.0}
#: the smallest batch split over threads (below it, starting the threads costs more than it saves)
THREADED_MIN_CARS = 16


class SimulationDiverged(RuntimeError):
    """The numerical solution blew up (state non-finite or beyond the state bound)."""


@dataclass(frozen=True)
class StepResult:
    """Outputs of :meth:`HalfCarBatch.step`: views of arrays that the next step overwrites.

    mean_square (N, 8): mean of each squared metric over the step's sub-steps;
    last (N, 8): the metrics at the end of the step (NaN for a diverged car);
    clipped (N,): the action was outside its range and was clipped;
    diverged (N,): the car's state blew up (it is no longer integrated).
    """

    mean_square: np.ndarray
    last: np.ndarray
    clipped: np.ndarray
    diverged: np.ndarray


def static_equilibrium(vehicle: VehicleParams, k2_front: float, k2_rear: float,
                       h_front: float, h_rear: float) -> np.ndarray:
    """Static [y_c, theta, y_f, y_r] on road heights h_front, h_rear [m].

    Springs K_f + K2_f and K_r + K2_r act across the suspensions (K2 is the MR damper's
    spring, 0 for the active model); dampers carry no static force.
    """
    v = vehicle
    tf = np.array([1.0, v.a, -1.0, 0.0])
    tr = np.array([1.0, -v.b, 0.0, -1.0])
    k = (v.spring_front + k2_front) * np.outer(tf, tf) + (v.spring_rear + k2_rear) * np.outer(tr, tr)
    k[2, 2] += v.tire_front
    k[3, 3] += v.tire_rear
    f = np.array([0.0, 0.0, v.tire_front * h_front, v.tire_rear * h_rear])
    return np.linalg.solve(k, f)


class HalfCarBatch:
    """N half cars of one model on independent roads.

    Parameters
    ----------
    n : number of cars.
    model : "semi-active" (Eqs. 4-13, actions are currents [A]) or "active" (Eqs. 21-24,
        actions are actuator forces [N]).
    vehicle, damper_front, damper_rear, road : parameters (paper defaults).
    dt : integration sub-step [s]; RK4, 0.5 ms by default.  The metrics' mean squares are
        sampled at the sub-step starts.
    integrator : "adaptive" (default): a sub-step in which the MR dampers' internal dynamics are
        stiff (large stroke rates, rate about (gamma + beta) |v|) is split into as many RK4
        micro-steps as keep |lambda| h <= 1, chosen per car from its own state; "fixed": one
        RK4 step per sub-step (diverges on rough roads at high speed with dt = 0.5 ms).
    substeps : sub-steps per control step (control period = substeps * dt).
    min_speed : slowest speed that will be used [m s^-1]; sizes the road buffers.
    max_lookahead : farthest preview distance ahead of the front wheel that will be read [m].
    max_lookbehind : farthest distance behind the front wheel that will be read [m] (a stored road,
        a late preview sensor); the buffers always hold the wheelbase, which the rear wheel reads.
        A car's road starts a wheelbase behind its front wheel whatever this is (the same road
        for every value); the points further back repeat the road's first elevation.
    road_source : name of the road generator in ``road.ROAD_SOURCES`` ("ou": exact AR(1)).
    state_bound : a state entry beyond this magnitude counts as a numerical blow-up.
    events : deterministic road events (:mod:`halfcar_gym.physics.obstacles`: objects or mappings
        such as ``{"kind": "hump", "at": 20.0}``), at distances from the front wheel's start,
        added to the random road (or to a flat one with ``random_road=False``); the rear wheel
        meets them a wheelbase later.
    random_road : whether the random road of ``road_source`` is under the events (default True).
    end_stops : progressive bump and rebound stops on each suspension (an option outside the
        paper, off by default): None / False (off), True (the defaults of
        :class:`~halfcar_gym.physics.params.EndStopParams`), an EndStopParams or a mapping of its fields.
    unilateral_tyres : tyres that cannot pull (no tension when the wheel leaves the ground; off
        by default, the paper's linear tyres); then :attr:`lift_off` (N, 2) holds the seconds each
        wheel (front, rear) spent off the ground during the last :meth:`run` / :meth:`step`.
    threads : threads the cars are split over (:func:`~halfcar_gym.physics.kernels.advance_threads`),
        default numba's current number (``NUMBA_NUM_THREADS``, all cores; 1 in the benchmark's
        worker processes, which use the cores themselves).  With one thread, or fewer than
        :data:`THREADED_MIN_CARS` cars, the cars run in :func:`~halfcar_gym.physics.kernels.advance`,
        which starts no thread pool (numba's OpenMP layer must not run in a forked child once the
        parent has used it: forked workers keep to one thread).  A car's results are the same bits
        for every number of threads and either kernel.
    """

    def __init__(self, n: int = 1, *, model: str = "semi-active", vehicle: VehicleParams | None = None,
                 damper_front: MRDamperParams | None = None, damper_rear: MRDamperParams | None = None,
                 road: RoadParams | None = None, dt: float = SUB_STEP, substeps: int = 10,
                 min_speed: float = 0.5, max_lookahead: float = 0.0, max_lookbehind: float = 0.0,
                 road_source: str = "ou",
                 state_bound: float = 100.0, integrator: str = "adaptive", events: Sequence = (),
                 random_road: bool = True, end_stops=None, unilateral_tyres: bool = False,
                 threads: int | None = None):
        if model not in MODELS:
            raise ParameterError(f"model must be one of {sorted(MODELS)}, got {model!r}")
        if int(n) < 1:
            raise ParameterError(f"n must be a positive integer, got {n!r}")
        if int(substeps) < 1:
            raise ParameterError(f"substeps must be a positive integer, got {substeps!r}")
        if road_source not in ROAD_SOURCES:
            raise ParameterError(f"road_source must be one of {sorted(ROAD_SOURCES)}, got {road_source!r}")
        if not isinstance(integrator, str) or integrator not in INTEGRATORS:
            raise ParameterError(f"integrator must be one of {sorted(INTEGRATORS)}, got {integrator!r}")
        self.events = tuple(make_event(e) for e in events)
        if not random_road and not self.events:
            raise ParameterError("random_road=False needs events (a flat road without events is no test)")
        self.random_road = bool(random_road)
        self.n = int(n)
        if threads is None:
            threads = numba.get_num_threads()
        if isinstance(threads, bool) or not isinstance(threads, int | np.integer) \
                or not 1 <= threads <= numba.config.NUMBA_NUM_THREADS:
            raise ParameterError(f"threads must be an integer in [1, {numba.config.NUMBA_NUM_THREADS}] "
                                 f"(NUMBA_NUM_THREADS), got {threads!r}")
        self.threads = int(threads)
        # one thread: the serial kernel, which starts no thread pool (safe in forked worker processes)
        self._kernel = kernels.advance_threads if self.threads > 1 and self.n >= THREADED_MIN_CARS \
            else kernels.advance
        self.integrator = integrator
        self._stiff_step = INTEGRATORS[integrator]
        self._source_cls = ROAD_SOURCES[road_source]
        self.model = model
        self.kind = MODELS[model]
        self.vehicle = vehicle or VehicleParams()
        self.damper_front = damper_front or MRDamperParams()
        self.damper_rear = damper_rear or MRDamperParams()
        self.road = road or RoadParams()
        self.dt = check_real("dt", dt, 0.0, 0.01, strict_low=True)
        self.substeps = int(substeps)
        self.min_speed = check_real("min_speed", min_speed, 0.0, strict_low=True)
        self.max_lookahead = check_real("max_lookahead", max_lookahead, 0.0)
        self.max_lookbehind = check_real("max_lookbehind", max_lookbehind, 0.0, 1e4)
        self.state_bound = float(state_bound)
        self.end_stops = end_stop_params(end_stops)
        if not isinstance(unilateral_tyres, bool | np.bool_):
            raise ParameterError(f"unilateral_tyres must be True or False, got {unilateral_tyres!r}")
        self.unilateral_tyres = bool(unilateral_tyres)
        self.params = kernels.pack_params(self.vehicle, self.damper_front, self.damper_rear,
                                          self.end_stops, self.unilateral_tyres)
        #: (N, P) each car's packed parameters, the nominal :attr:`params` in every row; a row may be
        #: replaced after a reset (a mismatched car: the environments' ``randomize``), the kernel
        #: reads car n's row only
        self.car_params = np.tile(self.params, (int(n), 1))
        if self.kind == kernels.SEMI_ACTIVE:
            self.action_low = np.zeros(2)
            self.action_high = np.array([self.damper_front.current_max, self.damper_rear.current_max])
            taus = (self.damper_front.current_time_constant, self.damper_rear.current_time_constant)
            self._lag_coef = np.array([1.0 if t == 0 else -math.expm1(-self.dt / t) for t in taus])
        else:
            self.action_low = np.full(2, -np.inf)
            self.action_high = np.full(2, np.inf)
            self._lag_coef = np.ones(2)
        # road buffer: history for the rear wheel, the look-ahead, and a chunk to fill
        dx_min = self.min_speed * self.dt
        # (the road of a reset starts a wheelbase behind the front wheel, whatever max_lookbehind is, so
        # that a car's road does not depend on it; the points further back repeat the road's first one)
        self._road_hist = int(math.ceil(self.vehicle.wheelbase / dx_min)) + 2
        self._hist = max(self._road_hist, int(math.ceil(self.max_lookbehind / dx_min)) + 2)
        self._ahead = int(math.ceil(self.max_lookahead / dx_min)) + 2
        self._chunk = max(4096, 4 * self.substeps)
        self._size = self._hist + self._ahead + self._chunk + self.substeps
        n = self.n
        self.state = np.zeros((n, kernels.N_STATES))
        self.applied = np.zeros((n, 2))
        self.speeds = np.full(n, np.nan)
        self._road = np.zeros((n, self._size))
        self._lag = np.zeros(n)
        self._i0 = self._hist
        self._filled = 0
        self._sources: list = [None] * n
        self._act = np.zeros((n, 2))
        self._ms = np.zeros((n, kernels.N_METRICS))
        self._last = np.full((n, kernels.N_METRICS), np.nan)
        self._acc = np.zeros((n, kernels.N_METRICS))
        self._clipped = np.zeros(n, dtype=bool)
        self.diverged = np.zeros(n, dtype=bool)
        self.lift_off = np.zeros((n, 2)) if self.unilateral_tyres else None
        self._sub_count = 0
        self._start = np.zeros(n, dtype=np.int64)
        self._result = StepResult(self._ms, self._last, self._clipped, self.diverged)
        # the kernel's arguments besides (actions, i0, n_sub): arrays updated in place and constants,
        # bound once (a control step of one car is short enough for the look-ups to show)
        self._kernel_args = ((self.state, self.applied),
                             (self.action_low, self.action_high, self._act, self._clipped, self.car_params,
                              self.kind, self._road),
                             (self._lag,),
                             (self.dt, self._lag_coef, self._ms, self._last, self.diverged, self.state_bound,
                              self._stiff_step, kernels.NO_LIFT_OFF if self.lift_off is None else self.lift_off))

    # ------------------------------------------------------------------ set-up
    def reset(self, speeds: float | Sequence[float] | np.ndarray, rngs: Sequence[np.random.Generator],
              mask: np.ndarray | None = None) -> None:
        """Start cars (all, or those where ``mask``) on new roads drawn from ``rngs[i]``.

        Each car starts in static equilibrium on the road under its wheels, currents (or
        forces) zero.  ``speeds`` [m s^-1] may be a scalar or one per car.
        """
        idx = np.arange(self.n) if mask is None else np.flatnonzero(mask)
        sp = np.broadcast_to(np.asarray(speeds, dtype=float), (self.n,)) if np.ndim(speeds) == 0 \
            else np.asarray(speeds, dtype=float)
        if sp.shape != (self.n,):
            raise ParameterError(f"speeds must be a scalar or have shape ({self.n},), got {sp.shape}")
        if len(rngs) != self.n:
            raise ParameterError(f"rngs must hold one Generator per car ({self.n}), got {len(rngs)}")
        if mask is None or self._filled == 0:
            self._filled = self._size
            self._i0 = self._hist
        start = self._i0 - self._road_hist     # a car's road depends on its seed only, not on i0
        for i in idx:
            v = check_real("speed", sp[i], self.min_speed, 1000.0)
            src = self._source_cls(self.road, v * self.dt) if self.random_road else None
            if self.events:       # sample k at distance (k - road_hist) V dt from the front wheel's start
                src = EventRoad(src, self.events, v * self.dt, origin=self._road_hist)
            src.start(rngs[i])
            self._sources[i] = src
            self._road[i, start: self._filled] = src.take(self._filled - start)
            self._road[i, self._i0 - self._hist: start] = self._road[i, start]
            self._lag[i] = self.vehicle.wheelbase / (v * self.dt)
            self.speeds[i] = v
            self._start[i] = self._sub_count
            hf, hr = self.wheel_road(i)
            k2f = self.damper_front.k2 if self.kind == kernels.SEMI_ACTIVE else 0.0
            k2r = self.damper_rear.k2 if self.kind == kernels.SEMI_ACTIVE else 0.0
            q = static_equilibrium(self.vehicle, k2f, k2r, hf, hr)
            s = self.state[i]
            s[:] = 0.0
            s[0], s[2], s[4], s[6] = q
            s[8], s[10] = q[2], q[3]          # damper nodes at the wheels, z = 0
            self.applied[i] = 0.0
            self.diverged[i] = False
            self._last[i] = np.nan

    def _ensure(self, n_ahead: int) -> None:
        """Shift and refill the road buffers so that n_ahead points lie ahead of the front."""
        if self._i0 + n_ahead < self._filled:
            return
        keep_from = self._i0 - self._hist
        kept = self._filled - keep_from
        self._road[:, :kept] = self._road[:, keep_from: self._filled]
        for i, src in enumerate(self._sources):
            if src is not None:
                self._road[i, kept:] = src.take(self._size - kept)
        self._i0 -= keep_from
        self._filled = self._size

    def set_state(self, i: int, state) -> None:
        """Overwrite car ``i``'s 12 states (order of ``kernels``) [SI]; must be finite."""
        x = np.asarray(state, dtype=float)
        if x.shape != (kernels.N_STATES,):
            raise ValueError(f"state must have shape ({kernels.N_STATES},), got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise ValueError("state must be finite; got NaN or infinite values")
        self.state[i] = x
        self.diverged[i] = False

    # ------------------------------------------------------------------ stepping
    def run(self, actions, n_sub: int) -> np.ndarray:
        """Advance ``n_sub`` sub-steps at constant actions (N, 2) or (2,).

        Returns the mean over the sub-steps of each squared metric (N, 8), a reused array.
        Non-finite actions raise ValueError; out-of-range ones are clipped (``clipped``).
        """
        if self._filled == 0:
            raise RuntimeError("call reset() before stepping")
        a = actions if type(actions) is np.ndarray and actions.shape == self._act.shape \
            else self._as_actions(actions)
        done = 0
        if self.lift_off is not None:
            self.lift_off[:] = 0.0
        head, mid, lag, tail = self._kernel_args
        while done < n_sub:
            m = min(n_sub - done, self._chunk)
            if self._i0 + m + 1 + self._ahead >= self._filled:
                self._ensure(m + 1 + self._ahead)
            if self._kernel is not kernels.advance:
                numba.set_num_threads(self.threads)
            if compiling.ready(self._kernel):
                ok = self._kernel(*head, a, *mid, self._i0, *lag, m, *tail)
            else:
                ok = compiling.first_call(self._kernel, *head, a, *mid, self._i0, *lag, m, *tail)
            if not ok:
                raise ValueError("actions must be finite; got NaN or infinite values")
            if done:
                self._acc += self._ms * m
            elif m < n_sub:
                np.multiply(self._ms, m, out=self._acc)
            self._i0 += m
            done += m
        self._sub_count += n_sub
        if n_sub > m:
            np.multiply(self._acc, 1.0 / n_sub, out=self._ms)
        return self._ms

    def _as_actions(self, actions) -> np.ndarray:
        a = np.asarray(actions, dtype=float)
        if a.shape != (self.n, 2) and a.shape in ((2,), (1, 2), ()):
            a = np.broadcast_to(a, (self.n, 2))
        if a.shape != (self.n, 2):
            raise ValueError(f"actions must have shape ({self.n}, 2), got {np.shape(actions)}")
        # a writable C-ordered copy: one compiled variant of the kernel for every input
        return np.array(a, dtype=float, order="C")

    def step(self, actions) -> StepResult:
        """One control step (``substeps`` sub-steps) at the given actions (N, 2)."""
        self.run(actions, self.substeps)
        return self._result

    @property
    def last(self) -> np.ndarray:
        """(N, 8) the metrics at the end of the last control step (NaN for a diverged car); the
        array the next step overwrites."""
        return self._last

    @property
    def time(self) -> np.ndarray:
        """Time since each car's reset [s]."""
        return (self._sub_count - self._start) * self.dt

    # ------------------------------------------------------------------ road access
    def wheel_road(self, i: int) -> tuple[float, float]:
        """Road heights under the front and rear wheels of car ``i`` now [m]."""
        row = self._road[i]
        # as the kernel reads it (a partial reset gives bitwise the same start)
        return float(row[self._i0]), float(kernels.rear_road(row, self._i0, float(self._lag[i])))

    def road_ahead(self, distances: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Road heights at ``distances`` [m] (P,) ahead of each front wheel: (N, P) [m]."""
        d = np.asarray(distances, dtype=float)
        if d.size and (d.min() < 0 or d.max() > self.max_lookahead + 1e-12):
            raise ValueError(f"distances must lie in [0, max_lookahead={self.max_lookahead}] m")
        pos = self._i0 + d[None, :] / (self.speeds[:, None] * self.dt)
        k = np.floor(pos).astype(np.intp)
        rows = np.arange(self.n)[:, None]
        lo = self._road[rows, k]
        res = lo + (pos - k) * (self._road[rows, k + 1] - lo)
        if out is not None:
            out[...] = res
            return out
        return res

    # ------------------------------------------------------------------ compiled readers
    # Added for halfcar_gym.envs, whose compiled observation reads the preview and the wheel
    # inputs in one call per step (road_ahead costs about 10 us per call for N = 1).
    def road_buffer(self) -> tuple[np.ndarray, int, np.ndarray]:
        """``(grid, i0, lag)``: the road profiles (N, M) [m], spaced ``speeds * dt`` apart.

        The front wheel of every car is at grid point ``i0``, the rear wheel ``lag[i]`` grid
        points behind it (linear between points), as the kernel reads them; ``max_lookahead``
        metres ahead of the front and the larger of ``wheelbase`` and ``max_lookbehind`` behind
        it are valid.  The arrays are the
        live buffers (read them, never write), valid until the next step or reset.
        """
        return self._road, self._i0, self._lag
