"""Step time of the vehicle family against the half car, timed in turns in one process (CPU time).

* ``gym.make`` step (wrappers included) of HalfCarMR-v0, QuarterCarMR-v0 and FullCarMR-v0 on each
  two-track model (isotropic, the default; independent; identical), default settings otherwise;
* the native vector envs at N cars: env-steps per second.

Targets: the full car's step <= 1.5 x the half car's, the quarter car's <= the half car's.
Gymnasium's Pendulum-v1 step is timed in the same turns.  A ratio is the median over the turns of
the two times taken in the same turn; a time is the best over the turns.  Usage:
``python benchmarks/bench_family.py [--json] [--repeats R] [--inner K] [--num-envs N]``.
"""

from __future__ import annotations

import argparse
import json

import gymnasium as gym
import numpy as np
from timing import median_ratio, pendulum_stepper, turn_times

from halfcar_gym import FULL_MR_ENV, MR_ENV, QUARTER_MR_ENV

CASES = {"half": (MR_ENV, {}), "quarter": (QUARTER_MR_ENV, {}),
         **{f"full {t}": (FULL_MR_ENV, {"tracks": t}) for t in ("isotropic", "independent", "identical")}}


def single_stepper(env_id: str, **kwargs):
    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    action = np.full(env.action_space.shape, 0.3, dtype=np.float32)

    def step():
        _, _, term, trunc, _ = env.step(action)
        if term or trunc:
            env.reset()
    step()
    return step


def vector_stepper(env_id: str, n: int, **kwargs):
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
    venv.reset(seed=0)
    act = np.random.default_rng(0).uniform(-1, 1, size=venv.action_space.shape).astype(np.float32)
    venv.step(act)
    return lambda: venv.step(act)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--inner", type=int, default=4000, help="steps per timed run of a single env")
    ap.add_argument("--num-envs", type=int, default=64)
    args = ap.parse_args()
    subjects = {"pendulum": (pendulum_stepper(), args.inner)}
    subjects |= {name: (single_stepper(eid, **kw), args.inner) for name, (eid, kw) in CASES.items()}
    vec_inner = max(1, args.inner // args.num_envs)
    subjects |= {f"vector {name}": (vector_stepper(eid, args.num_envs, **kw), vec_inner)
                 for name, (eid, kw) in CASES.items()}
    times = turn_times(subjects, args.repeats)
    cpu = {name: min(t) for name, t in times.items()}
    res = {"num_envs": args.num_envs, "pendulum_step_us_cpu": 1e6 * cpu["pendulum"]}
    for name in CASES:
        res[f"{name}_step_us_cpu"] = 1e6 * cpu[name]
        res[f"{name}_over_half_cpu"] = median_ratio(times, name, "half")
        res[f"{name}_over_pendulum_cpu"] = median_ratio(times, name, "pendulum")
        res[f"vector {name}_env_steps_per_s_cpu"] = args.num_envs / cpu[f"vector {name}"]
    if args.json:
        print(json.dumps(res))
        return
    print(f"Pendulum-v1 step: {res['pendulum_step_us_cpu']:.2f} us (CPU)")
    for name in CASES:
        print(f"{name:18s} step {res[f'{name}_step_us_cpu']:8.2f} us  over half {res[f'{name}_over_half_cpu']:.2f}  "
              f"vector N={args.num_envs}: {res[f'vector {name}_env_steps_per_s_cpu']:.3g} env-steps/s")


if __name__ == "__main__":
    main()
