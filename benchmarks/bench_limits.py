"""Cost of the physical limits: step time with end stops and unilateral tyres on, over the step
with both off (the paper's model), measured alternately in one process on one core.

* the single env step (``gym.make``, wrappers included), semi-active and active model;
* the native vector env step at N = 256;

target: ratio <= 1.2.  The nominal path itself is the paper's code, unchanged; its cost against
gymnasium's Pendulum-v1 step is printed too (as in bench_env.py).  Each figure is the best of
several repeats by CPU time.  Usage: ``python benchmarks/bench_limits.py [--json] [--repeats R]``.
"""

from __future__ import annotations

import argparse
import json

import gymnasium as gym
import numpy as np
from timing import best_of, pendulum_stepper

import halfcar_gym  # noqa: F401  (registers the envs)

MR = "halfcar_gym/HalfCarMR-v0"
ACTIVE = "halfcar_gym/HalfCarActive-v0"
LIMITS = {"end_stops": True, "unilateral_tyres": True}


def single_stepper(env_id: str, **kwargs):
    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    action = np.full(2, 0.3, dtype=np.float32)

    def step():
        _, _, term, trunc, _ = env.step(action)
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


def ratio(make, repeats: int, inner: int) -> dict[str, float]:
    """CPU time per call with the limits on and off (alternating repeats) and their ratio."""
    off, on = make(), make(**LIMITS)
    t_off = t_on = np.inf
    for _ in range(repeats):
        t_off = min(t_off, best_of(off, 1, inner)[1])
        t_on = min(t_on, best_of(on, 1, inner)[1])
    return {"off_us": t_off * 1e6, "on_us": t_on * 1e6, "ratio": t_on / t_off}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--num-envs", type=int, default=256)
    args = ap.parse_args()
    pend = pendulum_stepper()
    pend()
    t_pend = min(best_of(pend, 1, 5000)[1] for _ in range(args.repeats))
    res = {
        "single MR": ratio(lambda **kw: single_stepper(MR, **kw), args.repeats, 5000),
        "single active": ratio(lambda **kw: single_stepper(ACTIVE, **kw), args.repeats, 5000),
        "vector MR": ratio(lambda **kw: vector_stepper(MR, args.num_envs, **kw), args.repeats, 20),
        "num_envs": args.num_envs,
    }
    res["single MR"]["off_over_pendulum"] = res["single MR"]["off_us"] * 1e-6 / t_pend
    if args.json:
        print(json.dumps(res))
        return
    print(f"Pendulum-v1 step: {t_pend * 1e6:.2f} us (CPU)")
    for name, r in res.items():
        if name == "num_envs":
            continue
        print(f"{name:22s} off {r['off_us']:9.2f} us  on {r['on_us']:9.2f} us  on/off {r['ratio']:.3f}"
              f"  (target <= 1.2)")
    print(f"single MR step (limits off) / Pendulum-v1: {res['single MR']['off_over_pendulum']:.2f}")


if __name__ == "__main__":
    main()
