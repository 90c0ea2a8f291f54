"""Speed of the stochastic analysis: one equivalent-linearization solve and a speed sweep.

Times (best of several repeats, seconds): one solve at 10 m/s, 0.5 / 0.5 A from the default
start; a 48-speed sweep (0.5-24 m/s) at 0 / 0 A and 1.5 / 1.5 A with warm starts; one exact
covariance (Lyapunov with the delay term) of the 14-state model; each timed in turns with
gymnasium's Pendulum-v1 step (the ratios carry over between machines).  Usage:
``python benchmarks/bench_analysis.py [--json] [--repeats N]``.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
from timing import interleaved, pendulum_stepper

from halfcar_gym.analysis.covariance import state_covariance
from halfcar_gym.analysis.linearization import equivalent_linearization, linearization_sweep

SWEEP_SPEEDS = np.linspace(0.5, 24.0, 48)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--repeats", type=int, default=7, help="repeats, best taken (default 7)")
    args = ap.parse_args(argv)

    one = equivalent_linearization(10.0, 0.5, 0.5)

    def sweep():
        return linearization_sweep(SWEEP_SPEEDS, 0.0, 0.0) + linearization_sweep(SWEEP_SPEEDS, 1.5, 1.5)

    res = sweep()
    best = interleaved({"one": (lambda: equivalent_linearization(10.0, 0.5, 0.5), 20), "sweep": (sweep, 1),
                        "cov": (lambda: state_covariance(one.model), 200),
                        "pendulum": (pendulum_stepper(), 5000)}, args.repeats)
    t_one, t_sweep, t_cov, t_pend = (best[k][1] for k in ("one", "sweep", "cov", "pendulum"))
    its = [r.iterations for r in res]
    out = {
        "one_solve_s": t_one,
        "one_solve_iterations": one.iterations,
        "sweep_48_speeds_2_current_pairs_s": t_sweep,
        "sweep_iterations_max": int(max(its)),
        "sweep_iterations_mean": float(np.mean(its)),
        "covariance_s": t_cov,
        "pendulum_step_us": t_pend * 1e6,
        "one_solve_over_pendulum": t_one / t_pend,
        "sweep_over_pendulum": t_sweep / t_pend,
    }
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"one linearization solve (10 m/s, 0.5/0.5 A): {1e3 * t_one:.2f} ms, "
          f"{one.iterations} iterations (target < 5 ms)")
    print(f"48 speeds x 2 current pairs, warm-started:   {t_sweep:.3f} s, iterations "
          f"max {max(its)}, mean {np.mean(its):.1f} (target < 0.5 s)")
    print(f"one delayed-input covariance (14 states):    {1e6 * t_cov:.0f} us")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
