"""Decision time of the MPC policies (``mpc-preview``, ``mpc``) on one car, against Pendulum-v1.

One decision is ``policy.act(obs)`` on ``HalfCarMR-v0`` at default settings (5 m preview,
10 points, measured observation, 5 ms control period): Kalman filter, damper observer, force
bands along the horizon, one warm-started OSQP solve and the inverse damper model.  The car
drives a random road (the decisions are timed, the environment steps between them are not)
after a warm-up that compiles and builds the design.  Reported per policy: the median and
99th percentile of the decision time by the wall clock and by this thread's CPU clock (robust
to other processes sharing the core), the median over gymnasium's ``Pendulum-v1`` step timed
alternately in the same process, and OSQP's iteration counts.  Targets: median <= 1 ms and
99th percentile < 5 ms (the control period).  Usage:
``python benchmarks/bench_mpc.py [--json] [--decisions K] [--speed V] [--policies a,b] [--pin-core C]``.

The OSQP iterations are not published by the policy (``MPCController`` keeps one OSQP solver per
car in a private list and reports only each solve's status), and its controllers are rebuilt,
with new solvers, at every episode start.  They are therefore counted at the solver's own public
API: ``osqp.OSQP.solve`` is wrapped, for the timed decisions only, so that every solve the policy
makes in a decision (whichever controller and solver it uses) records ``info.iter``; the
wrapper adds one Python call to each timed decision.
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
from halfcar_gym import registry

MR = "halfcar_gym/HalfCarMR-v0"


def counting_osqp_solves():
    """Wrap ``osqp.OSQP.solve`` to record each result's ``info.iter`` while ``counting[0]`` is true.

    Returns (iterations, counting, restore): the list the counts go to, the switch and the
    function that puts the original method back.
    """
    import osqp

    solve = osqp.OSQP.solve
    iters: list[int] = []
    counting = [False]

    def counted(self, *args, **kw):
        res = solve(self, *args, **kw)
        if counting[0]:
            iters.append(int(res.info.iter))
        return res
    osqp.OSQP.solve = counted

    def restore():
        osqp.OSQP.solve = solve
    return iters, counting, restore


def time_policy(name: str, speed: float, decisions: int, warmup: int = 200) -> dict:
    """Per-decision wall and CPU times [s] of ``name`` and of Pendulum-v1 steps between them."""
    env = gym.make(MR, speed=speed)
    pol = registry.make(name, env)
    pend = pendulum_stepper()
    obs, _ = env.reset(seed=0)
    for _ in range(warmup):
        obs, *_ = env.step(pol.act(obs))
    iters, counting, restore = counting_osqp_solves()
    wall, cpu, p_wall, p_cpu = (np.empty(decisions) for _ in range(4))
    try:
        for k in range(decisions):
            counting[0] = True
            t, c = time.perf_counter(), time.thread_time()
            a = pol.act(obs)
            wall[k], cpu[k] = time.perf_counter() - t, time.thread_time() - c
            counting[0] = False
            t, c = time.perf_counter(), time.thread_time()
            pend()
            p_wall[k], p_cpu[k] = time.perf_counter() - t, time.thread_time() - c
            obs, _, term, trunc, _ = env.step(a)
            if term or trunc:
                obs, _ = env.reset()
                pol.reset()
    finally:
        restore()
    if not iters:
        raise RuntimeError(f"{name}: no OSQP solve seen in {decisions} decisions")
    out = {"policy": name, "speed": speed, "decisions": decisions, "horizon": pol.horizon,
           "osqp_iterations_median": float(np.median(iters)), "osqp_iterations_max": int(max(iters))}
    for clock, x, p in (("wall", wall, p_wall), ("cpu", cpu, p_cpu)):
        out[f"median_ms_{clock}"] = float(np.median(x) * 1e3)
        out[f"p99_ms_{clock}"] = float(np.percentile(x, 99) * 1e3)
        out[f"max_ms_{clock}"] = float(x.max() * 1e3)
        out[f"pendulum_step_us_{clock}"] = float(np.median(p) * 1e6)
        out[f"median_over_pendulum_{clock}"] = float(np.median(x) / np.median(p))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--decisions", type=int, default=4000, help="timed decisions per policy (default 4000)")
    parser.add_argument("--speed", type=float, default=10.0, help="car speed [m/s] (default 10)")
    parser.add_argument("--policies", default="mpc-preview,mpc", help="comma-separated MPC policies")
    parser.add_argument("--pin-core", type=int, default=None, help="run on this CPU only")
    args = parser.parse_args()
    if args.decisions < 100:
        parser.error(f"--decisions must be at least 100, got {args.decisions}")
    if args.pin_core is not None:
        os.sched_setaffinity(0, {args.pin_core})
    rows = [time_policy(p, args.speed, args.decisions) for p in args.policies.split(",")]
    res = {"version": halfcar_gym.__version__,
           "load_average_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
           "control_period_ms": 5.0, "targets": {"median_ms": 1.0, "p99_ms": 5.0}, "policies": rows}
    if args.json:
        print(json.dumps(res))
        return
    print(f"load average {res['load_average_1min']}; one car, {args.speed} m/s, {args.decisions} decisions; "
          "CPU clock of this thread (wall clock in brackets)")
    for r in rows:
        print(f"{r['policy']:12s} median {r['median_ms_cpu']:.3f} ({r['median_ms_wall']:.3f}) ms, "
              f"p99 {r['p99_ms_cpu']:.3f} ({r['p99_ms_wall']:.3f}) ms, max {r['max_ms_cpu']:.2f} "
              f"({r['max_ms_wall']:.2f}) ms; {r['median_over_pendulum_cpu']:.0f} "
              f"({r['median_over_pendulum_wall']:.0f}) x Pendulum-v1 step "
              f"[{r['pendulum_step_us_cpu']:.1f} us]; OSQP iterations median {r['osqp_iterations_median']:.0f}, "
              f"max {r['osqp_iterations_max']} (targets: median <= 1 ms, p99 < 5 ms)")


if __name__ == "__main__":
    main()
