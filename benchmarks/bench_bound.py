"""Speed of the clairvoyant bound: one adjoint gradient and one road's whole optimisation.

CPU times on one core (best of several repeats for the gradient, one run for the road) of the
benchmark's record at 10 m/s, 2 s transient + 10 s (2400 control periods, 24,000 RK4 sub-steps;
``--duration`` shortens the recorded part), and the same as ratios to one ``Pendulum-v1`` step
measured in this process.  The road is optimised as ``halfcar-gym bound`` does it (from the
history of :data:`~halfcar_gym.evaluation.bound.DEFAULT_STARTS`, until J falls by less than
:data:`~halfcar_gym.evaluation.bound.FTOL` per iteration; the start's own drive is timed apart) and,
as the reference measured in the same run, as it was done before: from skyhook-continuous and
constant 0, 0.75 and 1.5 A, 100 iterations each, the best continued to 1500 (``ftol`` 1e-13).
Targets: at most 2 s per road, J within 0.1 % of the reference's.  Usage:
``python benchmarks/bench_bound.py [--json] [--repeats N] [--duration S]``.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
from timing import best_of, pendulum_stepper

from halfcar_gym.evaluation.bound import DEFAULT_STARTS, optimise_currents, policy_currents, road_problem
from halfcar_gym.evaluation.evaluate import road_seeds


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--repeats", type=int, default=5, help="repeats of the gradient, best taken (default 5)")
    ap.add_argument("--duration", type=float, default=10.0,
                    help="recorded time after the 2 s transient [s] (default 10, the benchmark's)")
    args = ap.parse_args(argv)
    n_rec = int(round(args.duration / 0.005))                   # 5 ms control periods
    if n_rec < 1:
        ap.error(f"--duration must be at least one 5 ms control period, got {args.duration}")

    speed, n_trans = 10.0, 400
    problem = road_problem(speed, road_seeds(0, 0, 1)[0], n_trans + n_rec, n_trans)
    u = np.full((problem.n_steps, 2), 0.75)
    problem.J_and_gradient(u)                                   # compile
    t_grad = best_of(lambda: problem.J_and_gradient(u), args.repeats, 5)[1]
    def history(name):
        return policy_currents(name, speed, speed_index=0, realizations=1, duration=args.duration, transient=2.0,
                               seed=0)[0][0]

    hist = {}
    t_start = best_of(lambda: hist.update({n: history(n) for n in DEFAULT_STARTS}), 1)[1]
    res, ref = {}, {}
    t_road = best_of(lambda: res.update(optimise_currents(problem, hist)), 1)[1]
    before = {"skyhook-continuous": history("skyhook-continuous"),
              **{name: np.full((problem.n_steps, 2), c) for name, c in (("constant-0.75A", 0.75), ("soft", 0.0),
                                                                         ("hard", 1.5))}}
    t_before = best_of(lambda: ref.update(optimise_currents(problem, before, max_iter=1500, probe_iter=100,
                                                            tol=1e-13)), 1)[1]
    t_ref = best_of(pendulum_stepper(), args.repeats, 2000)[1]
    out = {"gradient_s": t_grad, "start_history_s": t_start, "road_s": t_road, "road_evaluations": res["evaluations"],
           "road_s_before": t_before, "road_evaluations_before": ref["evaluations"],
           "road_speedup_over_before": t_before / t_road,
           "gradient_over_pendulum_step": t_grad / t_ref, "road_over_pendulum_step": t_road / t_ref,
           "pendulum_step_s": t_ref, "J_start": min(res["start_J"].values()), "J_bound": res["J_exact"],
           "J_bound_before": ref["J_exact"], "J_bound_over_before": res["J_exact"] / ref["J_exact"]}
    if args.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k:30s} {v:.4g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
