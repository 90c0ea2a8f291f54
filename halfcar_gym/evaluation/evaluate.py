"""Evaluate any policy on identical random roads: stationary rms, J and confidence intervals.

A *policy* is anything with ``predict(observation, state=None, episode_start=None,
deterministic=True) -> (actions, state)`` on batched observations (stable-baselines3's
convention; the baselines and the learned agents both have it) and optionally ``reset()``.

Common random numbers: realisation k at speed index s is seeded by ``SeedSequence([seed, s,
k])`` (:func:`halfcar_gym.physics.road.road_seeds`, the benchmark's seeding scheme of roads, also
that of :func:`halfcar_gym.analysis.montecarlo.simulate_rms` with ``speed_index``), the same for every policy,
so differences between policies are not masked by road-to-road scatter. The realisations run as
one native vector environment (one kernel call per control step); each contributes one mean
square per metric after the start-up transient, and the confidence intervals come from their
spread.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from halfcar_gym import MR_ENV
from halfcar_gym.analysis.montecarlo import mean_with_ci, rms_with_ci
from halfcar_gym.envs.config import at_fixed_speed, env_config
from halfcar_gym.envs.core import core_of
from halfcar_gym.envs.family import family_env_config
from halfcar_gym.physics.metrics import COMFORT_METRIC_NAMES, METRIC_NAMES, performance_index, weight_vector
from halfcar_gym.physics.obstacles import make_event
from halfcar_gym.physics.params import CONTROL_PERIOD, check_real
from halfcar_gym.physics.road import road_seeds
from halfcar_gym.support.reproducible import weighted_sum

__all__ = ["EvalResult", "evaluate", "evaluate_family", "check_events_recorded", "road_seeds"]

_UNIT_WEIGHTS = {k: 1.0 for k in METRIC_NAMES}   # info terms are then the plain mean squares


@dataclass(frozen=True)
class EvalResult:
    """rms [SI] and 95 % half-widths of every metric, J of Eq. (26) with the paper's weights.

    ``rms`` and ``ci95`` also hold the ISO 2631-1 weighted accelerations of
    :data:`~halfcar_gym.physics.metrics.COMFORT_METRIC_NAMES` (not in J): the environment's
    ``info["heave_acc_wk"]`` / ``info["pitch_acc_we"]`` (squared weighted samples at the end of
    every control step, filtered from the start of the drive) averaged over the recorded steps;
    their per-road mean squares are ``comfort_mean_squares`` (R, 2).  ``last`` (R, T, 8): with
    ``record=True``, the signed metrics at the end of every control step of the valid roads
    (from the start of the drive, transient included), for
    :func:`halfcar_gym.analysis.transient.transient_measures`; else None.

    Roads on which the car diverged or terminated early are counted in ``diverged`` and left
    out of every statistic; ``realizations`` counts the roads that ran to the end.
    ``mean_squares`` (R, 8): the mean square of each metric on each valid road (METRIC_NAMES
    order); :attr:`rms_per_realization` their square roots, as ``per_realization`` of
    :class:`halfcar_gym.analysis.montecarlo.MonteCarloResult`."""

    speed: float
    realizations: int
    duration: float
    transient: float
    rms: dict[str, float]
    ci95: dict[str, float]
    J: float
    J_ci95: float
    diverged: int
    mean_squares: np.ndarray = field(repr=False)      # (R, 8) mean squares of the valid roads
    valid: np.ndarray | None = field(default=None, repr=False)   # (R_all,) road k ran to the end
    comfort_mean_squares: np.ndarray | None = field(default=None, repr=False)   # (R, 2)
    last: np.ndarray | None = field(default=None, repr=False)   # (R, T, 8) with record=True

    @property
    def J_per_road(self) -> np.ndarray:
        """(R_all,) J of Eq. (26) on each road in seed order, NaN where the car diverged."""
        out = np.full(self.valid.size, np.nan)
        out[self.valid] = weighted_sum(self.mean_squares, weight_vector())
        return out

    @property
    def rms_per_realization(self) -> np.ndarray:
        """(R, 8) rms of each metric on each valid road [SI] (METRIC_NAMES order)."""
        return np.sqrt(self.mean_squares)


def check_events_recorded(events, speed: float, transient: float, duration: float, wheelbase: float) -> None:
    """ValueError (one line, naming the numbers) unless the front wheel meets every road event
    after the discarded start ``transient`` [s] and the rear wheel leaves it, a ``wheelbase`` [m]
    later, before the record ends at ``transient + duration`` [s], at ``speed`` [m/s]."""
    for e in map(make_event, events):
        kind = getattr(e, "kind", type(e).__name__)
        if e.at < speed * transient:
            raise ValueError(f"events: the {kind} at {e.at:g} m is met {e.at / speed:.3g} s into the drive at "
                             f"{speed:g} m/s, inside the discarded start of {transient:g} s; place it at "
                             f">= {speed * transient:g} m or shorten the transient")
        leave = (e.end + wheelbase) / speed
        if leave > transient + duration:
            raise ValueError(f"events: the rear wheel leaves the {kind} at {e.at:g} m {leave:.3g} s into the drive at "
                             f"{speed:g} m/s, after the record ends ({transient:g} s transient + {duration:g} s); "
                             f"record at least {leave - transient:.3g} s")


def evaluate(policy, speed: float, *, env_id: str = MR_ENV,
             env_kwargs: dict[str, Any] | None = None, realizations: int = 10, duration: float = 20.0,
             transient: float = 2.0, seed: int = 0, speed_index: int = 0, record: bool = False) -> EvalResult:
    """Run ``policy`` on ``realizations`` roads at ``speed`` [m/s] for transient + duration [s].

    The roads are those of :func:`halfcar_gym.physics.road.road_seeds` ``(seed, speed_index,
    realizations)``: drawn from the speed's position in the grid, not its value, so grids that
    differ give other roads at the same speed.  Road events in ``env_kwargs`` must be met after the
    discarded start and left before the record ends (ValueError naming the numbers)."""
    speed = check_real("speed", speed, 0.0, strict_low=True)
    duration = check_real("duration", duration, 0.0, strict_low=True)
    transient = check_real("transient", transient, 0.0)
    if int(realizations) < 1:
        raise ValueError(f"realizations must be a positive integer, got {realizations!r}")
    kw = at_fixed_speed(env_kwargs or {})
    kw.pop("max_episode_steps", None)          # the evaluation sets its own episode length
    kw.update(speed=speed, reward_weights=_UNIT_WEIGHTS)
    period = kw.get("control_period", CONTROL_PERIOD)
    n_trans = int(round(transient / period))
    n_rec = int(round(duration / period))
    env = gym.make_vec(env_id, num_envs=int(realizations), vectorization_mode="vector_entry_point",
                       max_episode_steps=n_trans + n_rec + 1, **kw)
    try:
        cfg = env_config(env)
        check_events_recorded(cfg.events, speed, transient, duration, cfg.vehicle.wheelbase)
        if hasattr(policy, "check_env"):
            policy.check_env(env)      # ValueError if the policy was made for another layout or period
        obs, _ = env.reset(seed=road_seeds(seed, speed_index, int(realizations)))
        if hasattr(policy, "reset"):
            policy.reset()
        acc = np.zeros((env.num_envs, len(METRIC_NAMES)))
        comfort = np.zeros((env.num_envs, len(COMFORT_METRIC_NAMES)))
        core = core_of(env)
        last = np.empty((env.num_envs, n_trans + n_rec, len(METRIC_NAMES))) if record else None
        bad = np.zeros(env.num_envs, dtype=bool)
        state, start = None, np.ones(env.num_envs, dtype=bool)
        for t in range(n_trans + n_rec):
            act, state = policy.predict(obs, state=state, episode_start=start, deterministic=True)
            start[:] = False
            obs, _, term, _, info = env.step(act)
            bad |= info["diverged"] | term
            if t >= n_trans:
                acc += np.column_stack([info[k] for k in METRIC_NAMES])
                comfort += np.column_stack([info[k] for k in COMFORT_METRIC_NAMES])
            if record:
                last[:, t] = core.last
    finally:
        env.close()
    ok = ~bad
    if not ok.any():
        raise RuntimeError(f"every realisation ended early (diverged or terminated) at {speed} m/s")
    ms = acc[ok] / n_rec
    cms = comfort[ok] / n_rec
    rms, half = rms_with_ci(np.column_stack([ms, cms]))
    names = METRIC_NAMES + COMFORT_METRIC_NAMES
    rms_d = dict(zip(names, map(float, rms)))
    _, j_half = mean_with_ci(weighted_sum(ms, weight_vector()))   # J is linear in the mean squares
    return EvalResult(speed=speed, realizations=int(ok.sum()), duration=duration, transient=transient,
                      rms=rms_d, ci95=dict(zip(names, map(float, half))),
                      J=performance_index(rms_d), J_ci95=float(j_half), diverged=int(bad.sum()),
                      mean_squares=ms, valid=ok, comfort_mean_squares=cms,
                      last=None if last is None else last[ok])


def evaluate_family(policy, speed: float, env_id: str, *, realizations: int = 10, duration: float = 20.0,
                    transient: float = 2.0, seed: int = 0, speed_index: int = 0,
                    env_kwargs: dict[str, Any] | None = None) -> dict[str, Any]:
    """``policy`` on ``realizations`` roads of ``env_id`` at ``speed`` [m/s] for transient + duration [s]:
    J per road (NaN where the car diverged) and the rms of every metric over the valid roads [SI]."""
    speed = check_real("speed", speed, 0.0, strict_low=True, unit="m/s")
    duration = check_real("duration", duration, 0.0, strict_low=True, unit="s")
    transient = check_real("transient", transient, 0.0, unit="s")
    n_trans, n_rec = int(round(transient / CONTROL_PERIOD)), int(round(duration / CONTROL_PERIOD))
    kw = at_fixed_speed(env_kwargs or {})       # the evaluation sets its own speed and episode length
    kw.pop("max_episode_steps", None)
    env = gym.make_vec(env_id, num_envs=int(realizations), vectorization_mode="vector_entry_point",
                       max_episode_steps=n_trans + n_rec + 1, **{**kw, "speed": speed})
    try:
        cfg = family_env_config(env)
        if cfg is None:
            raise ValueError(f"env_id must be a family environment (QuarterCarMR-v0, FullCarMR-v0), got {env_id!r}")
        if hasattr(policy, "check_env"):
            policy.check_env(env)
        names = env.unwrapped.metric_names
        weights = np.array(cfg.weights)
        obs, _ = env.reset(seed=road_seeds(seed, speed_index, int(realizations)))
        if hasattr(policy, "reset"):
            policy.reset()
        terms = np.zeros((env.num_envs, len(names)))
        bad = np.zeros(env.num_envs, dtype=bool)
        state, start = None, np.ones(env.num_envs, dtype=bool)
        for t in range(n_trans + n_rec):
            act, state = policy.predict(obs, state=state, episode_start=start, deterministic=True)
            start[:] = False
            obs, _, term, _, info = env.step(act)
            bad |= info["diverged"] | term
            if t >= n_trans:
                terms += np.column_stack([info[k] for k in names])
    finally:
        env.close()
    ok = ~bad
    if not ok.any():
        raise RuntimeError(f"every road ended early (diverged) at {speed} m/s")
    terms /= n_rec
    j_road = np.where(ok, terms.sum(axis=1), np.nan)
    valid = j_road[ok]
    half = 1.96 * valid.std(ddof=1) / math.sqrt(valid.size) if valid.size > 1 else math.inf
    rms = {k: float(math.sqrt(terms[ok, q].mean() / weights[q])) for q, k in enumerate(names)}
    return {"J": float(valid.mean()), "J_ci95": float(half), "J_per_road": j_road.tolist(), "rms": rms,
            "diverged": int(bad.sum())}
