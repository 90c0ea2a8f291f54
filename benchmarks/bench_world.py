"""Cost of the world options (halfcar_gym.envs.world): env step with every option on over the
nominal step, in one process, interleaved.

* single env (``gym.make``, wrappers included) of ``HalfCarMR-v0`` and ``HalfCarActive-v0``:
  nominal, each option alone and all on (target: all on <= 1.2 x nominal);
* the native vector env at N cars: nominal and all on (env-steps per second);
* the nominal step over gymnasium's Pendulum-v1 step, to compare with ``bench_env.py``
  (the nominal path costs what it cost before the options).

Each figure is the best of several repeats, by this process's CPU time (wall clock in brackets).
Usage: ``python benchmarks/bench_world.py [--json] [--repeats R] [--num-envs N]``.
"""

from __future__ import annotations

import argparse
import json
import os

import gymnasium as gym
import numpy as np
from timing import interleaved, pendulum_stepper

import halfcar_gym

MR = "halfcar_gym/HalfCarMR-v0"
ACTIVE = "halfcar_gym/HalfCarActive-v0"
#: every option on; the rate limits are in the model's units (A/s, N/s)
ALL_ON = {
    MR: dict(sensor_noise="default", preview_error="default", action_rate_limit=20.0, computation_delay=True,
             randomize="default"),
    ACTIVE: dict(sensor_noise="default", preview_error="default", action_rate_limit=2e4, computation_delay=True,
                 randomize={"payload": (0.0, 150.0), "tire_scale": (0.9, 1.1), "road_class": ["B", "C", "D"]}),
}
ALONE = ("sensor_noise", "preview_error", "action_rate_limit", "computation_delay", "randomize")


def single_stepper(env_id: str, **kwargs):
    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    a = np.array([0.2, -0.4], dtype=np.float32)

    def step():
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    step()
    return step


def vector_stepper(env_id: str, n: int, **kwargs):
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
    venv.reset(seed=0)
    act = np.random.default_rng(0).uniform(-1, 1, size=(n, 2)).astype(np.float32)
    venv.step(act)
    return lambda: venv.step(act)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--repeats", type=int, default=7, help="repeats per figure (best is kept)")
    parser.add_argument("--num-envs", type=int, default=256, help="vector env size N (default 256)")
    parser.add_argument("--inner", type=int, default=10_000, help="single-env steps per repeat")
    args = parser.parse_args()

    steppers = {"pendulum": pendulum_stepper()}
    for env_id in (MR, ACTIVE):
        name = env_id.split("/")[1]
        steppers[f"{name} nominal"] = single_stepper(env_id)
        for opt in ALONE:
            steppers[f"{name} {opt}"] = single_stepper(env_id, **{opt: ALL_ON[env_id][opt]})
        steppers[f"{name} all on"] = single_stepper(env_id, **ALL_ON[env_id])
    best = interleaved({k: (fn, args.inner) for k, fn in steppers.items()}, args.repeats)   # same conditions
    n = args.num_envs
    block = 820
    vectors = {}
    for env_id in (MR, ACTIVE):
        name = env_id.split("/")[1]
        vectors[f"{name} vector nominal"] = (vector_stepper(env_id, n), block)
        vectors[f"{name} vector all on"] = (vector_stepper(env_id, n, **ALL_ON[env_id]), block)
    vec = interleaved(vectors, args.repeats)      # in turns too: each ratio under the same conditions

    res: dict = {"version": halfcar_gym.__version__, "num_envs": n,
                 "load_average_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None}
    for clock, j in (("cpu", 1), ("wall", 0)):
        for k, t in best.items():
            res[f"{k} step_us_{clock}"] = t[j] * 1e6
        for env_id in (MR, ACTIVE):
            name = env_id.split("/")[1]
            nominal = best[f"{name} nominal"][j]
            res[f"{name} nominal over pendulum_{clock}"] = nominal / best["pendulum"][j]
            for opt in (*ALONE, "all on"):
                res[f"{name} {opt} over nominal_{clock}"] = best[f"{name} {opt}"][j] / nominal
            res[f"{name} vector all on over nominal_{clock}"] = vec[f"{name} vector all on"][j] / \
                vec[f"{name} vector nominal"][j]
        for k, t in vec.items():
            res[f"{k} env_steps_per_s_{clock}"] = n / t[j]
    if args.json:
        print(json.dumps(res))
        return
    print(f"load average {res['load_average_1min']}; CPU time of this process (wall clock in brackets)")
    for key in sorted({k.rsplit("_", 1)[0] for k in res if k.endswith("_cpu")}):
        print(f"{key:45s} {res[key + '_cpu']:10.4g} ({res[key + '_wall']:.4g})")


if __name__ == "__main__":
    main()
