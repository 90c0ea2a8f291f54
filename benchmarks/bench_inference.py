"""Decision time of learned policies per car, against Pendulum-v1, in the same process.

One decision is ``policy.act(obs)`` (``policy.predict`` for a batch) on the policy's own env
(its ``env_kwargs``, at the given speed; a registry policy such as ``mpc-preview`` on its
registered env): for a structured law (``agents/structured.py``) the features from the measured
observation, the speed polynomial of the gains and the passive share of the current.  Two
cases: one car per call (the cost for one vehicle's controller), and a batch of ``--batch`` cars
per call divided by the batch (the cost per car in the vector env and the benchmark).  The car
drives a random road (the env steps between decisions are not timed).  Reported per policy: the
median and 99th percentile by this thread's CPU clock (wall clock in brackets), and the median
over a gymnasium ``Pendulum-v1`` step timed alternately in the same process.  Target: median
<= 250 us per car (5 % of the 5 ms control period).  Policies are shipped names or training
output folders (``agents.load``).  Usage: ``python benchmarks/bench_inference.py [--json]
[--decisions K] [--batch N] [--speed V] [--policies a,b] [--pin-core C]``.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import gymnasium as gym
import numpy as np
from timing import pendulum_stepper

import halfcar_gym

TARGET_US = 250.0


def time_policy(name: str, speed: float, decisions: int, batch: int, warmup: int = 100) -> dict:
    """Per-car decision times [s] of ``name`` for one car and for ``batch`` cars per call."""
    from halfcar_gym import agents, registry

    if agents.policy_folder(name) is not None:
        pol = agents.load(name)
        env_id, env_kwargs = pol.env_id, pol.env_kwargs
    else:                               # a policy of the registry (mpc-preview, ...)
        spec = registry.spec(name)
        env_id, env_kwargs, pol = spec.env_id, spec.env_kwargs, None
    kw = {k: v for k, v in env_kwargs.items() if k not in ("speed_range", "speed")}
    env = gym.make(env_id, speed=speed, **kw)
    if pol is None:
        pol = registry.make(name, env)
    pend = pendulum_stepper()
    obs, _ = env.reset(seed=0)
    rows = []
    for _ in range(warmup + batch):
        rows.append(obs)
        obs, *_ = env.step(pol.act(obs))
    many = np.array(rows[-batch:])
    out = {"policy": name, "speed": speed, "decisions": decisions, "batch": batch}
    for case in ("one", "batch"):
        t_wall, t_cpu, p_wall, p_cpu = (np.empty(decisions) for _ in range(4))
        for k in range(decisions):
            x = obs if case == "one" else many
            t, c = time.perf_counter(), time.thread_time()
            a = pol.act(x) if case == "one" else pol.predict(x)[0]
            t_wall[k], t_cpu[k] = time.perf_counter() - t, time.thread_time() - c
            t, c = time.perf_counter(), time.thread_time()
            pend()
            p_wall[k], p_cpu[k] = time.perf_counter() - t, time.thread_time() - c
            if case == "one":
                obs, _, term, trunc, _ = env.step(a)
                if term or trunc:
                    obs, _ = env.reset()
        per_car = 1 if case == "one" else batch
        for clock, x, p in (("wall", t_wall, p_wall), ("cpu", t_cpu, p_cpu)):
            out[f"{case}_median_us_{clock}"] = float(np.median(x) / per_car * 1e6)
            out[f"{case}_p99_us_{clock}"] = float(np.percentile(x, 99) / per_car * 1e6)
            out[f"{case}_over_pendulum_{clock}"] = float(np.median(x) / per_car / np.median(p))
            out[f"pendulum_step_us_{clock}"] = float(np.median(p) * 1e6)
    env.close()
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--decisions", type=int, default=2000, help="timed decisions per case (default 2000)")
    parser.add_argument("--batch", type=int, default=64, help="cars per call in the batched case (default 64)")
    parser.add_argument("--speed", type=float, default=10.0, help="car speed [m/s] (default 10)")
    parser.add_argument("--policies", default="learned-fast,mpc-preview",
                        help="comma-separated policies or folders (default learned-fast,mpc-preview)")
    parser.add_argument("--pin-core", type=int, default=None, help="run on this CPU only")
    args = parser.parse_args()
    if args.decisions < 100:
        parser.error(f"--decisions must be at least 100, got {args.decisions}")
    if args.batch < 1:
        parser.error(f"--batch must be at least 1, got {args.batch}")
    if args.pin_core is not None:
        os.sched_setaffinity(0, {args.pin_core})
    rows = [time_policy(p, args.speed, args.decisions, args.batch) for p in args.policies.split(",")]
    res = {"version": halfcar_gym.__version__,
           "load_average_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
           "control_period_ms": 5.0, "target_us_per_car": TARGET_US, "policies": rows}
    if args.json:
        print(json.dumps(res))
        return
    print(f"load average {res['load_average_1min']}; {args.speed} m/s, {args.decisions} decisions per case; "
          "CPU clock of this thread (wall clock in brackets), per car")
    for r in rows:
        for case, label in (("one", "1 car/call"), ("batch", f"{r['batch']} cars/call")):
            print(f"{r['policy']:20s} {label:12s} median {r[f'{case}_median_us_cpu']:.1f} "
                  f"({r[f'{case}_median_us_wall']:.1f}) us, p99 {r[f'{case}_p99_us_cpu']:.1f} "
                  f"({r[f'{case}_p99_us_wall']:.1f}) us; {r[f'{case}_over_pendulum_cpu']:.1f} "
                  f"({r[f'{case}_over_pendulum_wall']:.1f}) x Pendulum-v1 step [{r['pendulum_step_us_cpu']:.1f} us]"
                  f" (target <= {TARGET_US:.0f} us)")


if __name__ == "__main__":
    main()
