"""Speed of the environments, as ratios to gymnasium's Pendulum-v1, in one process on one core.

* ``gym.make`` env step at default settings (wrappers included: TimeLimit, OrderEnforcing,
  PassiveEnvChecker) against ``gym.make("Pendulum-v1")`` step, measured alternately in the same
  process (target: ratio <= 1.5);
* the native vector env at N = 256 (``gym.make_vec(..., vectorization_mode="vector_entry_point")``)
  in env-steps per second (target >= 5e5), and the stable-baselines3 adapter at N = 256, all on
  one thread (``threads=1``);
* the native vector env on every core (``threads`` = ``NUMBA_NUM_THREADS``) against one thread,
  by the wall clock (``mr_vector_threads_speedup_wall``; target >= 1.8 on 2 cores for N >= 256).

Each figure is the best of several repeats, timed both by this process's CPU time (the cost on
one core, robust to other processes sharing the machine) and by the wall clock.  Usage:
``python benchmarks/bench_env.py [--json] [--repeats R] [--num-envs N] [--pin-core K]``.
"""

from __future__ import annotations

import argparse
import json
import os

import gymnasium as gym
import numba
import numpy as np
from timing import interleaved

import halfcar_gym

MR = "halfcar_gym/HalfCarMR-v0"
ACTIVE = "halfcar_gym/HalfCarActive-v0"


def single_stepper(env_id: str, action: np.ndarray):
    env = gym.make(env_id)
    env.reset(seed=0)

    def step():
        _, _, term, trunc, _ = env.step(action)
        if term or trunc:
            env.reset()
    step()
    return step


def vector_stepper(env_id: str, n: int, threads: int = 1):
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", threads=threads)
    venv.reset(seed=0)
    act = np.random.default_rng(0).uniform(-1, 1, size=(n, 2)).astype(np.float32)
    venv.step(act)
    return lambda: venv.step(act)


def sb3_stepper(env_id: str, n: int, info_keys=None):
    from halfcar_gym.envs.sb3 import make_sb3_vec_env

    venv = make_sb3_vec_env(env_id, n, seed=0, info_keys=info_keys, threads=1)
    venv.reset()
    act = np.random.default_rng(0).uniform(-1, 1, size=(n, 2)).astype(np.float32)
    venv.step(act)
    return lambda: venv.step(act)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--repeats", type=int, default=7, help="repeats per figure (best is kept)")
    parser.add_argument("--num-envs", type=int, default=256, help="vector env size N (default 256)")
    parser.add_argument("--pin-core", type=int, default=None,
                        help="run on this CPU only (the thread-scaling figure is then left out)")
    args = parser.parse_args()
    if args.pin_core is not None:
        os.sched_setaffinity(0, {args.pin_core})

    pendulum = single_stepper("Pendulum-v1", np.zeros(1, dtype=np.float32))
    mr = single_stepper(MR, np.array([0.2, -0.4], dtype=np.float32))
    active = single_stepper(ACTIVE, np.array([0.2, -0.4], dtype=np.float32))
    # in turns: same conditions for each
    single = interleaved({"pendulum": (pendulum, 20_000), "mr": (mr, 20_000), "active": (active, 20_000)},
                         args.repeats)

    n = args.num_envs
    # a block of steps spans whole road-buffer refills (one per 410 steps of 10 sub-steps),
    # so that the cost of generating the road is included fairly
    block = 820
    vectors = {"mr_vector": (vector_stepper(MR, n), block), "active_vector": (vector_stepper(ACTIVE, n), block),
               "pendulum": (pendulum, 20_000)}
    threads = numba.config.NUMBA_NUM_THREADS
    if args.pin_core is None and threads > 1:
        vectors["mr_vector_all_threads"] = (vector_stepper(MR, n, threads), block)
    try:
        vectors["mr_sb3_adapter"] = (sb3_stepper(MR, n), block)
        vectors["mr_sb3_adapter_lean_info"] = (sb3_stepper(MR, n, info_keys=()), block)
    except ImportError:
        pass
    vec = interleaved(vectors, args.repeats)      # in turns with Pendulum-v1, as the single steps
    pend_vec = vec.pop("pendulum")
    res: dict = {"version": halfcar_gym.__version__,
                 "load_average_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
                 "num_envs": n, "threads": threads}
    for clock, k in (("cpu", 1), ("wall", 0)):
        res[f"pendulum_make_step_us_{clock}"] = single["pendulum"][k] * 1e6
        for name in ("mr", "active"):
            res[f"{name}_make_step_us_{clock}"] = single[name][k] * 1e6
            res[f"{name}_step_over_pendulum_{clock}"] = single[name][k] / single["pendulum"][k]
        for name, t in vec.items():
            res[f"{name}_env_steps_per_s_{clock}"] = n / t[k]
            res[f"{name}_env_steps_per_pendulum_step_{clock}"] = n * pend_vec[k] / t[k]
    if "mr_vector_all_threads" in vec:
        res["mr_vector_threads_speedup_wall"] = vec["mr_vector"][0] / vec["mr_vector_all_threads"][0]
    if args.json:
        print(json.dumps(res))
        return
    print(f"load average {res['load_average_1min']}; figures per CPU-second of this process "
          "(wall-clock in brackets)")

    def both(key, fmt):
        return f"{format(res[key + '_cpu'], fmt)} ({format(res[key + '_wall'], fmt)})"
    print(f"gym.make('Pendulum-v1') step          {both('pendulum_make_step_us', '6.2f')} us")
    print(f"gym.make HalfCarMR-v0 step            {both('mr_make_step_us', '6.2f')} us, "
          f"{both('mr_step_over_pendulum', '.2f')} x Pendulum (target <= 1.5)")
    print(f"gym.make HalfCarActive-v0 step        {both('active_make_step_us', '6.2f')} us, "
          f"{both('active_step_over_pendulum', '.2f')} x Pendulum")
    print(f"vector HalfCarMR-v0, N = {n}          {both('mr_vector_env_steps_per_s', '.3g')} env-steps/s "
          "(target >= 5e5)")
    print(f"vector HalfCarActive-v0, N = {n}      {both('active_vector_env_steps_per_s', '.3g')} env-steps/s")
    if "mr_vector_threads_speedup_wall" in res:
        print(f"vector HalfCarMR-v0, N = {n}, {threads} threads: {res['mr_vector_threads_speedup_wall']:.2f} x one "
              "thread by the wall clock (target >= 1.8 on 2 cores)")
    if "mr_sb3_adapter" in vec:
        print(f"SB3 adapter HalfCarMR-v0, N = {n}     {both('mr_sb3_adapter_env_steps_per_s', '.3g')} "
              f"env-steps/s; info_keys=(): {both('mr_sb3_adapter_lean_info_env_steps_per_s', '.3g')}")


if __name__ == "__main__":
    main()
