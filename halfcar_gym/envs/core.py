"""The compiled core shared by the single and the vector half-car environments.

Nothing here integrates the vehicle: :class:`HalfCarCore` drives one
:class:`halfcar_gym.physics.simulator.HalfCarBatch` (N = 1 for a single environment, N for a vector
environment) and turns its state into observations, rewards and terminations with two compiled
helpers, so that a control step costs one call of the batch kernel plus two small compiled calls.
:func:`core_of` finds the core behind an environment and its wrappers (gymnasium wrappers,
:mod:`halfcar_gym.envs.sb3` adapters and stable-baselines3 ``VecEnv`` wrappers).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from numba import njit

from halfcar_gym.analysis.comfort import discretize, filter_sample
from halfcar_gym.physics import kernels
from halfcar_gym.physics.metrics import COMFORT_METRIC_NAMES, METRIC_NAMES
from halfcar_gym.physics.road import episode_road_rng
from halfcar_gym.physics.simulator import HalfCarBatch, static_equilibrium
from halfcar_gym.support import compiling

from .config import EnvArgumentError, EnvConfig
from .observation import ObservationLayout, observation_bounds
from .world import draw_car

__all__ = ["COMFORT_FILTER_METHOD", "HalfCarCore", "core_of", "NOISE_BLOCK"]

#: Control steps of noise draws taken from a car's generator at once (one call per block, not per
#: step); a reset starts a new block, so a seed still fixes every draw.
NOISE_BLOCK = 64
#: The discretisation of the ISO 2631-1 weightings the environments filter with, at the control period.
COMFORT_FILTER_METHOD = "foh"


@njit(cache=True)
def _map_actions(a, offset, scale, out, clipped):  # pragma: no cover - compiled
    """Normalised actions a (N, 2) -> physical out = offset + scale * clip(a, -1, 1).

    Returns False (and writes nothing) if any entry is not finite.
    """
    n = a.shape[0]
    for i in range(n):
        for k in range(2):
            if not math.isfinite(a[i, k]):
                return False
    for i in range(n):
        c = False
        for k in range(2):
            v = float(a[i, k])
            if v > 1.0:
                v = 1.0
                c = True
            elif v < -1.0:
                v = -1.0
                c = True
            out[i, k] = offset[k] + scale[k] * v
        clipped[i] = c
    return True


@njit(cache=True)
def _actuate(physical, pending, command, delay, max_change):  # pragma: no cover - compiled
    """The actuator as it is, in place on ``physical`` (N, C) (the commands of this step, one per corner).

    With ``delay`` the command of the previous step takes effect (``pending`` holds it; the
    first step applies the reset command 0); then, if ``max_change`` > 0, the command moves at
    most ``max_change`` = rate limit x control period from the last one (``command``).  The
    current driver's first-order lag then acts in the kernel on the limited command: a lag has a
    positive impulse response of unit gain, so the applied current's change per control period
    obeys the same bound.
    """
    for i in range(physical.shape[0]):
        for k in range(physical.shape[1]):
            u = physical[i, k]
            if delay:
                u, pending[i, k] = pending[i, k], u
            if max_change > 0.0:
                du = u - command[i, k]
                if du > max_change:
                    u = command[i, k] + max_change
                elif du < -max_change:
                    u = command[i, k] - max_change
            command[i, k] = u
            physical[i, k] = u


# the absent noise of the nominal path (read-only compile-time constants)
_NO_COLUMNS = np.zeros(0, dtype=np.int64)
_NO_STD = np.zeros(0)
_NO_DRAWS = np.zeros((0, 0, 0))


@njit(cache=True)
def _observe(rows, score, mean_sq, i0, state, applied, params, kind, road, lag, speeds, dt, preview, full,
             bounds, obs, weights, diverged, stroke_limit, penalty, reward, info, terminated, comfort_in, wk,
             we, comfort_state):  # pragma: no cover - compiled
    """:func:`_observe_world` in the paper's ideal world (no world options): fewer arguments to
    pass from Python on the nominal path (numba's dispatch costs about 0.15 us per argument)."""
    _observe_world(rows, score, mean_sq, i0, state, applied, params, kind, road, lag, speeds, dt, preview, full,
                   bounds, obs, weights, diverged, stroke_limit, penalty, reward, info, terminated, comfort_in,
                   wk, we, comfort_state,
                   False, _NO_COLUMNS, _NO_STD, _NO_DRAWS, np.empty(0, np.int64), 0, False, 0.0, 0.0, 0.0)


@njit(cache=True)
def _observe_world(rows, score, mean_sq, i0, state, applied, params, kind, road, lag, speeds, dt, preview, full,
                   bounds, obs, weights, diverged, stroke_limit, penalty, reward, info, terminated, comfort_in,
                   wk, we, comfort_state, noisy, noise_cols, noise_std, noise_z, noise_pos, n_road0, perr,
                   p_range, p_res, p_latency):  # pragma: no cover - compiled
    """Observations (and, if ``score``, rewards, info values and terminations) of the cars in ``rows``.

    ``mean_sq`` (N, 8) the step's mean squares of the metrics, ``i0`` the front wheel's grid point
    (the arguments that change between calls come first; the rest are the core's arrays, updated
    in place).  Road heights are read from the batch's grids exactly as the kernel reads them (front wheel
    at grid point i0, rear :func:`~halfcar_gym.physics.kernels.rear_road`); accelerations come from
    the kernel's right-hand side; observations are clipped to ``bounds`` (2, n_obs), the lows then
    the highs.  ``info`` (N, 10) gets the reward's terms ``weights[q] * mean_sq[:, q]`` (q < 8),
    then the comfort channels.  A diverged car keeps its previous observation, gets the reward
    ``-penalty``, NaN terms and terminates.  ``params`` (N, P) holds each car's parameters.

    Comfort (ISO 2631-1, if ``score``): the body's heave and pitch accelerations at the end of the
    step (``comfort_in[:, 0]``, ``comfort_in[:, 1]``) pass the Wk and We filters (``wk``, ``we``:
    packed systems, :meth:`~halfcar_gym.analysis.comfort.DiscreteWeighting.packed`), each car's
    states carried in ``comfort_state`` (N, n_k + n_e), Wk's then We's; the comfort columns of
    ``info`` get the squares of the weighted samples, the reward ``- weights[8:] . info[:, 8:]``
    more.  Car by car: a car's bits do not depend on its batch.

    The world options (:mod:`halfcar_gym.envs.world`): if ``noisy``, column ``noise_cols[c]`` gets
    ``noise_std[c] * noise_z[n, t, c]`` (standard normal draws, t = ``noise_pos[n]``, then advanced;
    a car whose block is used up gets none: it is being reset), before clipping; on the road
    samples (columns from ``n_road0``) the noise is the preview's height noise.  If ``perr``, the
    road samples are read ``V * p_latency`` behind their points, samples beyond ``p_range`` ahead
    read 0 and heights are rounded to multiples of ``p_res`` (if > 0), after the noise.
    Returns whether a car has used its block of noise draws up.
    """
    n_car = state.shape[0]
    n_prev = preview.shape[0]
    dx = np.empty(kernels.N_STATES)
    vals = np.empty(obs.shape[1])
    add = np.zeros(obs.shape[1] if noisy else 0)
    used_up = False
    n_k = wk.shape[0] - 1
    n_e = we.shape[0] - 1
    tmp = np.empty(max(n_k, n_e))
    m = kernels.N_METRICS
    charge = weights[m] != 0.0 or weights[m + 1] != 0.0
    for n in range(n_car):
        if not rows[n]:
            continue
        if score:
            yk = filter_sample(wk, comfort_state[n, :n_k], comfort_in[n, 0], tmp)
            ye = filter_sample(we, comfort_state[n, n_k:n_k + n_e], comfort_in[n, 1], tmp)
            info[n, m] = yk * yk
            info[n, m + 1] = ye * ye
        if diverged[n]:
            if score:
                reward[n] = -penalty
                for q in range(m):
                    info[n, q] = np.nan
                terminated[n] = True
            continue
        x = state[n]
        row = road[n]
        a = params[n, 10]
        b = params[n, 11]
        if score:
            s = 0.0
            for q in range(m):
                t = weights[q] * mean_sq[n, q]
                info[n, q] = t
                s += t
            reward[n] = -s
            if charge:
                reward[n] -= weights[m] * info[n, m] + weights[m + 1] * info[n, m + 1]
            s_f, s_r = kernels.strokes(x, a, b)
            terminated[n] = abs(s_f) > stroke_limit or abs(s_r) > stroke_limit
        j = 0
        if full:
            for q in range(8):
                vals[q] = x[q]
            j = 8
        else:
            kernels.rhs(x, row[i0], kernels.rear_road(row, i0, lag[n]), params[n], kind, applied[n, 0],
                        applied[n, 1], dx)
            vals[0], vals[1] = kernels.strokes(x, a, b)
            vals[2], vals[3] = kernels.stroke_rates(x, a, b)
            vals[4] = x[1]
            vals[5] = x[3]
            vals[6] = dx[1]
            vals[7] = dx[3]
            vals[8] = dx[5]
            vals[9] = dx[7]
            j = 10
        vals[j] = applied[n, 0]
        vals[j + 1] = applied[n, 1]
        vals[j + 2] = speeds[n]
        j += 3
        grid = 1.0 / (speeds[n] * dt)
        if noisy:
            t = noise_pos[n]
            if t < noise_z.shape[1]:
                for c in range(noise_cols.shape[0]):
                    add[noise_cols[c]] = noise_std[c] * noise_z[n, t, c]
                noise_pos[n] = t + 1
                used_up |= t + 1 == noise_z.shape[1]
            else:
                add[:] = 0.0
            for q in range(n_road0):
                vals[q] += add[q]
        for p in range(n_prev):
            d = preview[p]
            if perr:
                d -= speeds[n] * p_latency
            pos = d * grid
            k = int(math.floor(pos))
            f = pos - k
            k += i0
            h = row[k] + f * (row[k + 1] - row[k])
            if perr:
                if preview[p] > p_range:
                    h = 0.0
                else:
                    if noisy:
                        h += add[j + p]
                    if p_res > 0.0:
                        h = p_res * math.floor(h / p_res + 0.5)
            elif noisy:
                h += add[j + p]
            vals[j + p] = h
        for q in range(obs.shape[1]):
            v = vals[q]
            if v < bounds[0, q]:
                v = bounds[0, q]
            elif v > bounds[1, q]:
                v = bounds[1, q]
            obs[n, q] = v
    return used_up


# ------------------------------------------------------------------ the core
class HalfCarCore:
    """N cars of one configuration: episode draws, actions, observations, rewards.

    Used with N = 1 by :class:`HalfCarEnv` and with N = num_envs by the vector environments,
    so that both run exactly the same code (and produce bitwise identical trajectories).
    ``render`` stores more road ahead of the front wheel (beyond the preview, for the picture);
    it does not change the road a car meets.
    """

    def __init__(self, config: EnvConfig, n: int, render: bool = False, threads: int | None = None):
        self.config = config
        self.n = int(n)
        self.preview = np.asarray(config.preview, dtype=np.float64)
        # the road samples the compiled observer reads: ahead (preview), then behind (memory)
        self._road_points = np.asarray(config.preview + config.memory, dtype=np.float64)
        lookahead = self.preview[-1] if self.preview.size else 0.0
        # the stored road, read V * latency further back by a late preview sensor
        latency = config.preview_error.latency if config.preview_error is not None else 0.0
        lookbehind = (-config.memory[-1] if config.memory else 0.0) + latency * config.speed_high
        if render:
            lookahead = max(lookahead + 1.5, 3.0)
        self.batch = HalfCarBatch(self.n, model=config.model, vehicle=config.vehicle,
                                  damper_front=config.damper_front, damper_rear=config.damper_rear,
                                  road=config.road, dt=config.sub_step, substeps=config.substeps,
                                  min_speed=config.speed_low, max_lookahead=lookahead, max_lookbehind=lookbehind,
                                  integrator=config.integrator, events=config.events,
                                  random_road=config.random_road, end_stops=config.end_stops,
                                  unilateral_tyres=config.unilateral_tyres, threads=threads)
        self.layout = ObservationLayout(config)
        self.low, self.high = observation_bounds(config)
        self._bounds = np.array([self.low, self.high], dtype=np.float64)
        self.obs_dim = self.low.size
        self._preview_columns = self.layout.preview
        self.obs = np.zeros((self.n, self.obs_dim), dtype=np.float32)
        self.reward = np.zeros(self.n)
        # a step's info values, one row per car: the reward's terms (METRIC_NAMES), then the comfort
        # channels (COMFORT_METRIC_NAMES); ``terms`` and ``comfort`` are views of it
        self.info_names = METRIC_NAMES + COMFORT_METRIC_NAMES
        self.info_values = np.zeros((self.n, len(self.info_names)))
        self.terms = self.info_values[:, :kernels.N_METRICS]
        self.terminated = np.zeros(self.n, dtype=bool)
        self.clipped = np.zeros(self.n, dtype=bool)
        self.speeds = np.full(self.n, config.speed_low)
        self.weights = np.asarray(config.weights, dtype=np.float64)
        # the reward's weights of the info columns (the terms', then the comfort channels')
        self._info_weights = np.concatenate([self.weights, np.asarray(config.comfort_weights, dtype=np.float64)])
        self._offset = np.asarray(config.action_offset, dtype=np.float64)
        self._scale = np.asarray(config.action_scale, dtype=np.float64)
        self._physical = np.zeros((self.n, 2))
        self._all = np.ones(self.n, dtype=bool)
        self._no_mean_sq = np.zeros((self.n, kernels.N_METRICS))
        self._road_rngs: list = [None] * self.n
        self._full = config.observation == "full"
        self._ready = False
        self._setup_world(config)
        self._init_comfort()
        b = self.batch
        road, _, lag = b.road_buffer()
        # what the observer reads and writes besides (rows, score, mean_sq, i0): arrays updated in
        # place, bound once (a step passes them on without looking them up)
        self._observer_args = (b.state, b.applied, self._car_params, b.kind, road, lag,
                               self.speeds, config.sub_step, self._road_points, self._full, self._bounds,
                               self.obs, self._info_weights, b.diverged, config.stroke_limit,
                               config.divergence_penalty, self.reward, self.info_values, self.terminated,
                               b.last, *self._comfort_packed, self._comfort_state)

    # -------------------------------------------------------------- the world options
    def _setup_world(self, config: EnvConfig) -> None:
        """The state of the options of :mod:`halfcar_gym.envs.world` (all off: the nominal path)."""
        n = self.n
        b = self.batch
        # per-car parameters: the nominal ones, replaced per episode by randomize
        self._car_params = b.car_params
        self.randomized: list[dict] = [{} for _ in range(n)]
        self._rngs: Sequence[np.random.Generator] = ()
        layout = self.layout
        self._n_road0 = layout.preview.start
        cols, std = [], []
        for key, sd in config.sensor_noise:
            if key in ("preview", "memory") or key not in layout:
                allowed = [e.key for e in layout.entries if e.key not in ("preview", "memory")]
                raise EnvArgumentError(f"sensor_noise: unknown key {key!r} (the preview's errors are "
                                       f"preview_error); allowed {allowed}")
            if sd > 0:
                cols.append(layout.column(key))
                std.append(sd)
        perr = config.preview_error
        if perr is not None and perr.height_noise > 0:
            road_cols = range(layout.preview.start, layout.size)
            cols += list(road_cols)
            std += [perr.height_noise] * len(road_cols)
        self._noise_cols = np.asarray(cols, dtype=np.int64)
        self._noise_std = np.asarray(std, dtype=np.float64)
        # standard normal draws for NOISE_BLOCK steps per car, drawn at once from the car's generator
        self._noise_z = np.zeros((n, NOISE_BLOCK, len(cols)))
        self._noise_pos = np.full(n, NOISE_BLOCK, dtype=np.int64)
        self._noisy = bool(cols)
        self._refill = False
        self._perr = perr is not None
        self._p_range = perr.range if perr is not None else np.inf
        self._p_res = perr.resolution if perr is not None else 0.0
        self._p_latency = perr.latency if perr is not None else 0.0
        self._delay = config.computation_delay
        self._max_change = (config.action_rate_limit * config.control_period
                            if config.action_rate_limit is not None else 0.0)
        self._actuated = self._delay or self._max_change > 0.0
        self._pending = np.zeros((n, 2))
        self._command = np.zeros((n, 2))
        self._randomize = config.randomize
        self._world = self._noisy or self._perr or self._actuated or self._randomize is not None
        # the world observer's further arguments (arrays updated in place, constants), bound once
        self._world_args = (self._noisy, self._noise_cols, self._noise_std, self._noise_z, self._noise_pos,
                            self._n_road0, self._perr, self._p_range, self._p_res, self._p_latency)

    def _draw_noise(self, rows: np.ndarray) -> None:
        """New blocks of standard normal draws for the cars in ``rows``, each from its own generator
        (at reset, and when a car has used its block up)."""
        z = self._noise_z
        for i in np.flatnonzero(rows):
            self._rngs[i].standard_normal(out=z[i])
        self._noise_pos[rows] = 0

    def _reset_world(self, rngs, rows: np.ndarray, road_rows: list) -> None:
        """Draw the randomized cars of ``rows`` (after the speed and road draws) and reset them."""
        c = self.config
        b = self.batch
        if self._randomize is None:
            b.reset(self.speeds, self._road_rngs, None if rows is self._all else rows)
            return
        roads, cars = {}, {}
        for i in road_rows:
            cars[i], (df, dr), roads[i], self.randomized[i] = draw_car(
                self._randomize, rngs[i], c.vehicle, (c.damper_front, c.damper_rear), c.road)
            self._car_params[i] = kernels.pack_params(cars[i], df, dr)
        nominal_road = b.road
        try:
            if self._randomize.road_class:      # one road class per car: reset them one by one
                for i in road_rows:
                    b.road = roads[i]
                    b.reset(self.speeds, self._road_rngs, np.arange(self.n) == i)
            else:
                b.reset(self.speeds, self._road_rngs, None if rows is self._all else rows)
        finally:
            b.road = nominal_road
        kind_k2 = b.kind == kernels.SEMI_ACTIVE
        for i in road_rows:                     # static equilibrium of the drawn car
            hf, hr = b.wheel_road(i)
            q = static_equilibrium(cars[i], c.damper_front.k2 if kind_k2 else 0.0,
                                   c.damper_rear.k2 if kind_k2 else 0.0, hf, hr)
            s = b.state[i]
            s[0], s[2], s[4], s[6] = q
            s[8], s[10] = q[2], q[3]

    @property
    def ready(self) -> bool:
        """Whether :meth:`reset` has been called (stepping and rendering need it)."""
        return self._ready

    # -------------------------------------------------------------- episodes
    def draw_episode(self, rng: np.random.Generator) -> tuple[float, np.random.Generator]:
        """Draw an episode's speed and road generator from ``rng`` (a fixed number of draws).

        The road gets its own generator (:func:`halfcar_gym.physics.road.episode_road_rng`), drawn
        after the speed.
        """
        c = self.config
        if c.speed_choices:
            speed = float(c.speed_choices[int(rng.integers(len(c.speed_choices)))])
        else:
            speed = c.speed_low if c.speed_low == c.speed_high else float(rng.uniform(c.speed_low, c.speed_high))
        return speed, episode_road_rng(rng)

    def reset(self, rngs: Sequence[np.random.Generator], mask: np.ndarray | None = None) -> None:
        """Start new episodes for all cars (or those in ``mask``), drawing from ``rngs[i]``.

        The speed and the road's generator are drawn first, then (``randomize``) the car, then
        (noise options) the first observation's noise, so the nominal draws are those of the
        paper's world.
        """
        rows = self._all if mask is None else np.asarray(mask, dtype=bool)
        idx = np.flatnonzero(rows)
        for i in idx:
            self.speeds[i], self._road_rngs[i] = self.draw_episode(rngs[i])
        self._rngs = rngs
        self._reset_world(rngs, rows, list(idx))
        self._pending[rows] = 0.0
        self._command[rows] = 0.0
        self._reset_comfort(rows)
        self._ready = True
        if self._noisy:
            self._draw_noise(rows)
        self._compute(rows, False, self._no_mean_sq)

    # -------------------------------------------------------------- stepping
    def set_actions(self, actions: np.ndarray) -> np.ndarray:
        """Map normalised actions (N, 2) in [-1, 1] to currents [A] or forces [N].

        Non-finite entries raise ValueError; entries outside [-1, 1] are clipped and their rows
        flagged in :attr:`clipped`.
        """
        if not _map_actions(actions, self._offset, self._scale, self._physical, self.clipped):
            raise ValueError(f"actions must be finite; got {np.asarray(actions).tolist()!r}")
        return self._physical

    def step(self, skip: np.ndarray | None = None) -> None:
        """One control step at the actions last given to :meth:`set_actions`.

        ``skip``: cars about to be reset (vector autoreset), which draw no sensor noise, so their
        generators continue as a single environment's would.
        """
        if not self._ready:
            raise gym.error.ResetNeeded("call reset() before step()")
        if not self._world:
            self._compute(self._all, True, self.batch.step(self._physical).mean_square)
            return
        if self._actuated:
            _actuate(self._physical, self._pending, self._command, self._delay, self._max_change)
        mean_sq = self.batch.step(self._physical).mean_square
        if self._noisy and self._refill:
            used = self._noise_pos >= NOISE_BLOCK
            self._draw_noise(used if skip is None else used & ~skip)
            self._refill = False
        self._compute(self._all, True, mean_sq)

    def _compute(self, rows: np.ndarray, score: bool, mean_sq: np.ndarray) -> None:
        i0 = self.batch.road_buffer()[1]
        if not self._world:
            if compiling.ready(_observe):
                _observe(rows, score, mean_sq, i0, *self._observer_args)
            else:
                compiling.first_call(_observe, rows, score, mean_sq, i0, *self._observer_args)
            return
        if compiling.ready(_observe_world):
            self._refill |= _observe_world(rows, score, mean_sq, i0, *self._observer_args, *self._world_args)
        else:
            self._refill |= compiling.first_call(_observe_world, rows, score, mean_sq, i0, *self._observer_args,
                                                 *self._world_args)

    # -------------------------------------------------------------- ISO 2631-1 comfort
    def _init_comfort(self) -> None:
        """Per-car Wk (heave) and We (pitch) filters of ISO 2631-1, discretised at the control period
        (run by the compiled observer, one sample per control step, from rest at each reset)."""
        period = self.config.control_period
        self._comfort_filters = tuple(discretize(name, period, COMFORT_FILTER_METHOD) for name in ("Wk", "We"))
        self._comfort_packed = tuple(d.packed() for d in self._comfort_filters)
        # each car's filter states, Wk's then We's
        self._comfort_state = np.zeros((self.n, sum(d.A.shape[0] for d in self._comfort_filters)))
        self.comfort = self.info_values[:, kernels.N_METRICS:]

    def _reset_comfort(self, rows: np.ndarray) -> None:
        self._comfort_state[rows] = 0.0
        self.comfort[rows] = 0.0

    def full_state(self) -> np.ndarray:
        """(N, 14) the simulator's state (12 entries, see :mod:`halfcar_gym.physics.kernels`) and the
        road heights h_f, h_r under the front and rear wheels [SI]: what the observation omits."""
        b = self.batch
        road = np.array([b.wheel_road(i) for i in range(self.n)])
        return np.concatenate([b.state, road], axis=1)

    @property
    def last(self) -> np.ndarray:
        """(N, 8) the metrics at the end of the last control step (NaN after a reset and for a diverged
        car): the batch's array, which the next step overwrites."""
        return self.batch.last

    @property
    def diverged(self) -> np.ndarray:
        """(N,) the car's numerical solution blew up (it is no longer integrated)."""
        return self.batch.diverged

    @property
    def applied(self) -> np.ndarray:
        """(N, 2) currents [A] (or forces [N]) applied at the end of the step."""
        return self.batch.applied

    # -------------------------------------------------------------- rendering
    def limit_info(self, i: int | slice) -> dict[str, Any]:
        """Step info of the physical limits for car ``i`` (a float each) or cars ``i`` (a slice:
        copies of (N,) arrays): seconds each wheel spent off the ground during the last step
        (``lift_off_front``, ``lift_off_rear``), with unilateral tyres only."""
        lift = self.batch.lift_off
        if lift is None:
            return {}
        if isinstance(i, slice):
            return {"lift_off_front": lift[i, 0].copy(), "lift_off_rear": lift[i, 1].copy()}
        return {"lift_off_front": float(lift[i, 0]), "lift_off_rear": float(lift[i, 1])}

    def scene(self, i: int) -> dict[str, Any]:
        """What :mod:`halfcar_gym.envs.render` draws of car ``i`` (SI units)."""
        b = self.batch
        road, i0, lag = b.road_buffer()
        dx = self.speeds[i] * b.dt
        behind = int(math.floor(lag[i]))
        ahead = int(math.floor(b.max_lookahead / dx))
        k = np.arange(i0 - behind, i0 + ahead + 1)
        return {
            "state": b.state[i].copy(), "a": self.config.vehicle.a, "b": self.config.vehicle.b,
            "road_x": (k - i0) * dx, "road_h": road[i, k].copy(),
            "preview_x": self.preview.copy(), "preview_h": self.obs[i, self._preview_columns]
            .astype(np.float64), "applied": b.applied[i].copy(), "model": self.config.model,
            "speed": float(self.speeds[i]), "time": float(b.time[i]),
            "diverged": bool(b.diverged[i]),
            "applied_max": tuple(np.asarray(self.config.action_offset) + self.config.action_scale),
        }


def core_of(env) -> HalfCarCore:
    """The :class:`HalfCarCore` behind ``env``: a half-car environment, single or vector, under any
    chain of gymnasium wrappers (``.env`` / ``.unwrapped``), :class:`halfcar_gym.envs.sb3` adapters
    or stable-baselines3 ``VecEnv`` wrappers (``.venv``).

    Read-only access for observers (privileged critics, shaping, tests): stepping it directly
    desynchronises the environment.  ValueError if there is no half-car environment inside.
    """
    seen = 0
    inner = env
    while inner is not None and seen < 100:
        core = getattr(inner, "core", None)
        if isinstance(core, HalfCarCore):
            return core
        nxt = getattr(inner, "venv", None)
        if nxt is None:
            nxt = getattr(inner, "env", None)
        if nxt is None:
            unwrapped = getattr(inner, "unwrapped", None)
            nxt = unwrapped if unwrapped is not inner else None
        inner = nxt
        seen += 1
    raise ValueError(f"env must be a halfcar_gym environment (possibly wrapped), got {type(env).__name__}")
