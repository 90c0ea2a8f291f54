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

from halfcar_gym.analysis.comfort import RowFilter, discretize
from halfcar_gym.physics import kernels
from halfcar_gym.physics.road import episode_road_rng
from halfcar_gym.physics.simulator import HalfCarBatch

from .config import EnvConfig
from .observation import ObservationLayout, observation_bounds

__all__ = ["COMFORT_FILTER_METHOD", "HalfCarCore", "core_of"]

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
def _observe(rows, state, applied, params, kind, road, i0, lag, speeds, dt, preview, full,
             low, high, obs, score, mean_sq, weights, diverged, stroke_limit, penalty,
             reward, terms, terminated):  # pragma: no cover - compiled
    """Observations (and, if ``score``, rewards, terms and terminations) of the cars in ``rows``.

    Road heights are read from the batch's grids exactly as the kernel reads them (front wheel
    at grid point i0, rear :func:`~halfcar_gym.physics.kernels.rear_road`); accelerations come from
    the kernel's right-hand side.  A diverged car keeps its previous observation, gets the
    reward ``-penalty``, NaN terms and terminates.
    """
    n_car = state.shape[0]
    n_prev = preview.shape[0]
    a = params[10]
    b = params[11]
    dx = np.empty(kernels.N_STATES)
    vals = np.empty(obs.shape[1])
    for n in range(n_car):
        if not rows[n]:
            continue
        if diverged[n]:
            if score:
                reward[n] = -penalty
                for q in range(kernels.N_METRICS):
                    terms[n, q] = np.nan
                terminated[n] = True
            continue
        x = state[n]
        row = road[n]
        if score:
            s = 0.0
            for q in range(kernels.N_METRICS):
                t = weights[q] * mean_sq[n, q]
                terms[n, q] = t
                s += t
            reward[n] = -s
            s_f, s_r = kernels.strokes(x, a, b)
            terminated[n] = abs(s_f) > stroke_limit or abs(s_r) > stroke_limit
        j = 0
        if full:
            for q in range(8):
                vals[q] = x[q]
            j = 8
        else:
            kernels.rhs(x, row[i0], kernels.rear_road(row, i0, lag[n]), params, kind, applied[n, 0],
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
        for p in range(n_prev):
            pos = preview[p] * grid
            k = int(math.floor(pos))
            f = pos - k
            k += i0
            vals[j + p] = row[k] + f * (row[k + 1] - row[k])
        for q in range(obs.shape[1]):
            v = vals[q]
            if v < low[q]:
                v = low[q]
            elif v > high[q]:
                v = high[q]
            obs[n, q] = v


# ------------------------------------------------------------------ the core
class HalfCarCore:
    """N cars of one configuration: episode draws, actions, observations, rewards.

    Used with N = 1 by :class:`HalfCarEnv` and with N = num_envs by the vector environments,
    so that both run exactly the same code (and produce bitwise identical trajectories).
    ``render`` stores more road ahead of the front wheel (beyond the preview, for the picture);
    it does not change the road a car meets.
    """

    def __init__(self, config: EnvConfig, n: int, render: bool = False):
        self.config = config
        self.n = int(n)
        self.preview = np.asarray(config.preview, dtype=np.float64)
        # the road samples the compiled observer reads: ahead (preview), then behind (memory)
        self._road_points = np.asarray(config.preview + config.memory, dtype=np.float64)
        lookahead = self.preview[-1] if self.preview.size else 0.0
        if render:
            lookahead = max(lookahead + 1.5, 3.0)
        self.batch = HalfCarBatch(self.n, model=config.model, vehicle=config.vehicle,
                                  damper_front=config.damper_front, damper_rear=config.damper_rear,
                                  road=config.road, dt=config.sub_step, substeps=config.substeps,
                                  min_speed=config.speed_low, max_lookahead=lookahead,
                                  integrator=config.integrator, events=config.events,
                                  random_road=config.random_road)
        self.layout = ObservationLayout(config)
        self.low, self.high = observation_bounds(config)
        self._low64 = self.low.astype(np.float64)
        self._high64 = self.high.astype(np.float64)
        self.obs_dim = self.low.size
        self._preview_columns = self.layout.preview
        self.obs = np.zeros((self.n, self.obs_dim), dtype=np.float32)
        self.reward = np.zeros(self.n)
        self.terms = np.zeros((self.n, kernels.N_METRICS))
        self.terminated = np.zeros(self.n, dtype=bool)
        self.clipped = np.zeros(self.n, dtype=bool)
        self.speeds = np.full(self.n, config.speed_low)
        self.weights = np.asarray(config.weights, dtype=np.float64)
        self._offset = np.asarray(config.action_offset, dtype=np.float64)
        self._scale = np.asarray(config.action_scale, dtype=np.float64)
        self._physical = np.zeros((self.n, 2))
        self._all = np.ones(self.n, dtype=bool)
        self._no_mean_sq = np.zeros((self.n, kernels.N_METRICS))
        self._road_rngs: list = [None] * self.n
        self._full = config.observation == "full"
        self._ready = False
        self._init_comfort()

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
        """Start new episodes for all cars (or those in ``mask``), drawing from ``rngs[i]``."""
        rows = self._all if mask is None else np.asarray(mask, dtype=bool)
        for i in np.flatnonzero(rows):
            self.speeds[i], self._road_rngs[i] = self.draw_episode(rngs[i])
        self.batch.reset(self.speeds, self._road_rngs, None if mask is None else rows)
        self._reset_comfort(rows)
        self._ready = True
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

    def step(self) -> None:
        """One control step at the actions last given to :meth:`set_actions`."""
        if not self._ready:
            raise gym.error.ResetNeeded("call reset() before step()")
        res = self.batch.step(self._physical)
        self._compute(self._all, True, res.mean_square)
        self._step_comfort(res.last)

    def _compute(self, rows: np.ndarray, score: bool, mean_sq: np.ndarray) -> None:
        b = self.batch
        road, i0, lag = b.road_buffer()
        c = self.config
        _observe(rows, b.state, b.applied, b.params, b.kind, road, i0, lag, self.speeds, c.sub_step,
                 self._road_points, self._full, self._low64, self._high64, self.obs, score,
                 mean_sq, self.weights, b.diverged, c.stroke_limit,
                 c.divergence_penalty, self.reward, self.terms, self.terminated)

    # -------------------------------------------------------------- ISO 2631-1 comfort
    def _init_comfort(self) -> None:
        """Per-car Wk (heave) and We (pitch) filters of ISO 2631-1, discretised at the control period."""
        period = self.config.control_period
        self._comfort_filters = (RowFilter(discretize("Wk", period, COMFORT_FILTER_METHOD), self.n),
                                 RowFilter(discretize("We", period, COMFORT_FILTER_METHOD), self.n))
        self.comfort = np.zeros((self.n, 2))
        self.last = np.full((self.n, kernels.N_METRICS), np.nan)
        self._comfort_weights = np.asarray(self.config.comfort_weights, dtype=np.float64)

    def _reset_comfort(self, rows: np.ndarray) -> None:
        for f in self._comfort_filters:
            f.state[rows] = 0.0
        self.comfort[rows] = 0.0
        self.last[rows] = np.nan

    def _step_comfort(self, last: np.ndarray) -> None:
        """Filter the body accelerations at the end of the step (``last`` (N, 8)) and store the squares
        of the weighted samples in :attr:`comfort` (N, 2); with comfort weights, charge them to the reward.

        Every car's filters run in time order from rest at its reset, one sample per control step
        (each car on its own: its bits do not depend on the batch).  A diverged car gets NaN.
        """
        self.last[:] = last
        for q, f in enumerate(self._comfort_filters):
            y = f.push(last[:, q:q + 1])
            self.comfort[:, q] = y[:, 0] * y[:, 0]
        w = self._comfort_weights
        if w[0] != 0.0 or w[1] != 0.0:
            ok = ~self.batch.diverged
            self.reward[ok] -= w[0] * self.comfort[ok, 0] + w[1] * self.comfort[ok, 1]

    def full_state(self) -> np.ndarray:
        """(N, 14) the simulator's state (12 entries, see :mod:`halfcar_gym.physics.kernels`) and the
        road heights h_f, h_r under the front and rear wheels [SI]: what the observation omits."""
        b = self.batch
        road = np.array([b.wheel_road(i) for i in range(self.n)])
        return np.concatenate([b.state, road], axis=1)

    @property
    def diverged(self) -> np.ndarray:
        """(N,) the car's numerical solution blew up (it is no longer integrated)."""
        return self.batch.diverged

    @property
    def applied(self) -> np.ndarray:
        """(N, 2) currents [A] (or forces [N]) applied at the end of the step."""
        return self.batch.applied

    # -------------------------------------------------------------- rendering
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
