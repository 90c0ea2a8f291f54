"""Timing helpers shared by the benchmark scripts (run them as ``python benchmarks/<script>.py``)."""

from __future__ import annotations

import time

import numpy as np


def best_of(fn, repeats: int, inner: int = 1) -> tuple[float, float]:
    """Best mean (wall-clock, CPU) time per call [s] over ``repeats`` runs of ``inner`` calls.

    The CPU time of this process is what the code costs on one core; the wall-clock time is
    the same on an idle machine and longer when other processes compete for the core.
    """
    wall = cpu = np.inf
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        for _ in range(inner):
            fn()
        wall = min(wall, (time.perf_counter() - t) / inner)
        cpu = min(cpu, (time.process_time() - c) / inner)
    return wall, cpu


def interleaved(subjects: dict, repeats: int) -> dict[str, tuple[float, float]]:
    """Best mean (wall-clock, CPU) time per call [s] of each ``name: (fn, inner)`` in ``subjects``,
    timed in turns (one run of each per repeat), so that a ratio between two of them compares
    times taken under the same conditions of the machine."""
    best = {name: (np.inf, np.inf) for name in subjects}
    for _ in range(repeats):
        for name, (fn, inner) in subjects.items():
            w, c = best_of(fn, 1, inner)
            best[name] = (min(best[name][0], w), min(best[name][1], c))
    return best


def turn_times(subjects: dict, repeats: int) -> dict[str, list[float]]:
    """CPU time per call [s] of each ``name: (fn, inner)`` in ``subjects`` in every one of
    ``repeats`` turns (one run of each per turn): the ratio of two subjects within a turn compares
    times taken moments apart, and its median over the turns is robust to a busy spell of the
    machine that a ratio of two best times is not."""
    out: dict[str, list[float]] = {name: [] for name in subjects}
    for _ in range(repeats):
        for name, (fn, inner) in subjects.items():
            out[name].append(best_of(fn, 1, inner)[1])
    return out


def median_ratio(times: dict[str, list[float]], name: str, reference: str) -> float:
    """The median over the turns of ``times[name] / times[reference]`` (:func:`turn_times`)."""
    return float(np.median(np.asarray(times[name]) / np.asarray(times[reference])))


def pendulum_stepper():
    """One ``gym.make("Pendulum-v1")`` step per call: the reference of every ratio."""
    import gymnasium as gym

    env = gym.make("Pendulum-v1")
    env.reset(seed=0)
    a = np.zeros(1, dtype=np.float32)

    def step():
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return step
