"""Cost of one decision of the speed-scheduled policy ``sac-scheduled-average`` for N cars.

Each car is acted for by the member of its speed band only (three bands, each the mean of three
SAC networks); the former way, every member on the whole batch and each car taking its band's
action, is timed in the same process for comparison (``ScheduledPolicy`` falls back to it for
members that cannot act for a subset of cars).  Both as ratios to gymnasium's Pendulum-v1 step.
Usage: ``python benchmarks/bench_scheduled.py [--num-envs N] [--speed V] [--repeats R] [--json]``.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch
from timing import best_of, pendulum_stepper

from halfcar_gym import agents


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--num-envs", type=int, default=20, help="cars per decision (default 20)")
    ap.add_argument("--repeats", type=int, default=5, help="repeats, best taken (default 5)")
    ap.add_argument("--speed", type=float, default=None,
                    help="every car at this speed [m/s] (the benchmark's cells); default: 4.5-23.5 m/s spread")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = ap.parse_args()
    torch.set_num_threads(1)
    pol = agents.load("sac-scheduled-average")
    speeds = np.linspace(4.5, 23.5, args.num_envs) if args.speed is None else np.full(args.num_envs, args.speed)
    kw = dict(pol.env_kwargs, speed_range=None)
    obs = np.stack([pol.make_env(**dict(kw, speed=float(v))).reset(seed=i)[0] for i, v in enumerate(speeds)])
    start = np.zeros(len(obs), dtype=bool)
    out = {"num_envs": args.num_envs, "speeds_m_s": [float(speeds[0]), float(speeds[-1])]}
    ref_wall, ref_cpu = best_of(pendulum_stepper(), args.repeats, 2000)
    for label, by_rows in (("own_band_only", True), ("every_member", False)):
        pol.by_rows = by_rows
        pol.predict(obs, episode_start=start)
        wall, cpu = best_of(lambda: pol.predict(obs, episode_start=start), args.repeats, 20)
        out[label] = {"wall_ms": 1e3 * wall, "cpu_ms": 1e3 * cpu, "ratio_to_pendulum_step_cpu": cpu / ref_cpu}
    out["speed_up_cpu"] = out["every_member"]["cpu_ms"] / out["own_band_only"]["cpu_ms"]
    if args.json:
        print(json.dumps(out, indent=1))
        return
    for label in ("own_band_only", "every_member"):
        r = out[label]
        print(f"{label:>14}: {r['cpu_ms']:.2f} ms CPU ({r['wall_ms']:.2f} ms wall) per decision of "
              f"{args.num_envs} cars = {r['ratio_to_pendulum_step_cpu']:.0f} Pendulum-v1 steps")
    print(f"speed-up {out['speed_up_cpu']:.2f}x")


if __name__ == "__main__":
    main()
