"""Speed of the environments, as ratios to gymnasium's Pendulum-v1, in one process on one core.

* ``gym.make`` env step at default settings (wrappers included: TimeLimit, OrderEnforcing,
  PassiveEnvChecker) against ``gym.make("Pendulum-v1")`` step, measured alternately in the same
  process (target: ratio <= 1.5);
* the native vector env at N = 256 (``gym.make_vec(..., vectorization_mode="vector_entry_point")``)
  in env-steps per second (target >= 5e5), and the stable-baselines3 adapter at N = 256.

The environments run in one thread (the compiled kernels are not parallel).  Each figure is the
best of several repeats (the least disturbed by other processes).  Usage:
``python benchmarks/bench_env.py [--json] [--repeats R] [--num-envs N] [--pin-core K]``.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import gymnasium as gym
import numpy as np

import halfcar_gym

MR = "halfcar_gym/HalfCarMR-v0"
ACTIVE = "halfcar_gym/HalfCarActive-v0"


def best_of(fn, repeats: int, inner: int) -> float:
    """Best mean time per call [s] over ``repeats`` runs of ``inner`` calls."""
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(inner):
            fn()
        best = min(best, (time.perf_counter() - t) / inner)
    return best


def single_stepper(env_id: str, action: np.ndarray):
    env = gym.make(env_id)
    env.reset(seed=0)

    def step():
        _, _, term, trunc, _ = env.step(action)
        if term or trunc:
            env.reset()
    step()
    return step


def vector_stepper(env_id: str, n: int):
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    act = np.random.default_rng(0).uniform(-1, 1, size=(n, 2)).astype(np.float32)
    venv.step(act)
    return lambda: venv.step(act)


def sb3_stepper(env_id: str, n: int, info_keys=None):
    from halfcar_gym.envs.sb3 import make_sb3_vec_env

    venv = make_sb3_vec_env(env_id, n, seed=0, info_keys=info_keys)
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
                        help="run on this CPU only (the code is single-threaded either way)")
    args = parser.parse_args()
    if args.pin_core is not None:
        os.sched_setaffinity(0, {args.pin_core})

    pendulum = single_stepper("Pendulum-v1", np.zeros(1, dtype=np.float32))
    mr = single_stepper(MR, np.array([0.2, -0.4], dtype=np.float32))
    active = single_stepper(ACTIVE, np.array([0.2, -0.4], dtype=np.float32))
    t_pend = t_mr = t_act = np.inf
    for _ in range(args.repeats):                 # interleaved: same conditions for each
        t_pend = min(t_pend, best_of(pendulum, 1, 20_000))
        t_mr = min(t_mr, best_of(mr, 1, 20_000))
        t_act = min(t_act, best_of(active, 1, 20_000))

    n = args.num_envs
    # a block of steps spans whole road-buffer refills (one per 410 steps of 10 sub-steps),
    # so that the cost of generating the road is included fairly
    block = 820
    t_vec = best_of(vector_stepper(MR, n), args.repeats, block)
    t_vec_act = best_of(vector_stepper(ACTIVE, n), args.repeats, block)
    try:
        t_sb3 = best_of(sb3_stepper(MR, n), args.repeats, block)
        t_sb3_lean = best_of(sb3_stepper(MR, n, info_keys=()), args.repeats, block)
    except ImportError:
        t_sb3 = t_sb3_lean = float("nan")

    res = {
        "version": halfcar_gym.__version__,
        "load_average_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
        "pendulum_make_step_us": t_pend * 1e6,
        "mr_make_step_us": t_mr * 1e6,
        "active_make_step_us": t_act * 1e6,
        "mr_step_over_pendulum": t_mr / t_pend,
        "active_step_over_pendulum": t_act / t_pend,
        "num_envs": n,
        "mr_vector_env_steps_per_s": n / t_vec,
        "active_vector_env_steps_per_s": n / t_vec_act,
        "mr_sb3_adapter_env_steps_per_s": n / t_sb3,
        "mr_sb3_adapter_lean_info_env_steps_per_s": n / t_sb3_lean,
    }
    if args.json:
        print(json.dumps(res))
        return
    print(f"gym.make('Pendulum-v1') step            {res['pendulum_make_step_us']:8.2f} us")
    print(f"gym.make('{MR}') step    {res['mr_make_step_us']:8.2f} us  "
          f"({res['mr_step_over_pendulum']:.2f} x Pendulum; target <= 1.5)")
    print(f"gym.make('{ACTIVE}') step {res['active_make_step_us']:8.2f} us  "
          f"({res['active_step_over_pendulum']:.2f} x Pendulum)")
    print(f"vector env HalfCarMR, N = {n}          {res['mr_vector_env_steps_per_s']:.3g} env-steps/s "
          "(target >= 5e5)")
    print(f"vector env HalfCarActive, N = {n}      {res['active_vector_env_steps_per_s']:.3g} env-steps/s")
    print(f"SB3 adapter HalfCarMR, N = {n}         {res['mr_sb3_adapter_env_steps_per_s']:.3g} env-steps/s "
          f"(info_keys=(): {res['mr_sb3_adapter_lean_info_env_steps_per_s']:.3g})")


if __name__ == "__main__":
    main()
