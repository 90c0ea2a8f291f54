"""Cost of one rendered frame of the half car (``render_mode="rgb_array"``, 800 x 320).

Reports the CPU time per frame (best of several repeats) and its ratio to one
``gym.make("Pendulum-v1")`` step in the same process (target: at most 10 ms a frame).
Usage: ``python benchmarks/bench_render.py [--json] [--repeats R] [--frames N]``.
"""

from __future__ import annotations

import argparse
import json

import gymnasium as gym
from timing import best_of, pendulum_stepper

import halfcar_gym  # noqa: F401


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--frames", type=int, default=40)
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    out = {}
    for env_id in ("halfcar_gym/HalfCarMR-v0", "halfcar_gym/HalfCarActive-v0"):
        env = gym.make(env_id, render_mode="rgb_array", speed=15.0)
        env.reset(seed=0)
        for _ in range(200):
            env.step(env.action_space.sample())
        _, cpu = best_of(env.render, args.repeats, args.frames)
        out[env_id.split("/")[1] + "_frame_ms_cpu"] = cpu * 1e3
    _, pend = best_of(pendulum_stepper(), args.repeats, 2000)
    out["pendulum_step_us_cpu"] = pend * 1e6
    out["frame_over_pendulum_step"] = out["HalfCarMR-v0_frame_ms_cpu"] * 1e-3 / pend
    if args.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k:32s} {v:10.3f}")


if __name__ == "__main__":
    main()
