"""Speed of the compiled half-car kernel, as ratios to gymnasium's Pendulum-v1 step.

Measured in one process as CPU time of that process (what the code costs on one core,
whatever else the machine runs): one control step (10 RK4 sub-steps of 0.5 ms) of one car,
through the raw kernel and through HalfCarBatch.step; batch throughput in vehicle-sub-steps
per second at N = 256 (``--num-envs``), kernel alone and with road generation; all timed in turns
with Pendulum-v1 (``--repeats`` rounds, best kept).  Usage:
``python benchmarks/bench_kernels.py [--json] [--repeats R] [--num-envs N]``.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
from timing import interleaved, pendulum_stepper

from halfcar_gym.physics import kernels
from halfcar_gym.physics.params import MRDamperParams, VehicleParams
from halfcar_gym.physics.simulator import HalfCarBatch


def kernel_args(n: int, n_sub: int):
    p = kernels.pack_params(VehicleParams(), MRDamperParams(), MRDamperParams())
    road = np.random.default_rng(0).normal(scale=0.01, size=(n, 2000 + n_sub))
    return (np.zeros((n, 12)), np.zeros((n, 2)), np.full((n, 2), 0.5), np.zeros(2), np.full(2, 1.5),
            np.zeros((n, 2)), np.zeros(n, dtype=bool), np.tile(p, (n, 1)), kernels.SEMI_ACTIVE, road, 1000,
            np.full(n, 563.0), n_sub, 5e-4, np.ones(2), np.zeros((n, 8)), np.zeros((n, 8)),
            np.zeros(n, dtype=bool), 1e3, kernels.STIFF_STEP, kernels.NO_LIFT_OFF)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--repeats", type=int, default=5, help="repeats, best taken (default 5)")
    parser.add_argument("--num-envs", type=int, default=256, help="cars of the batch throughput N (default 256)")
    args = parser.parse_args()
    if args.repeats < 1:
        parser.error(f"--repeats must be at least 1, got {args.repeats}")
    if args.num_envs < 1:
        parser.error(f"--num-envs must be at least 1, got {args.num_envs}")

    one = kernel_args(1, 10)
    kernels.advance(*one)
    car = HalfCarBatch(1, min_speed=10.0)
    car.reset(10.0, [np.random.default_rng(0)])
    act = np.array([[0.5, 0.5]])
    n, n_sub = args.num_envs, 2000
    many = kernel_args(n, n_sub)
    kernels.advance(*many)
    fleet = HalfCarBatch(n, min_speed=10.0, threads=1)          # one core: the per-car cost
    fleet.reset(10.0, [np.random.default_rng(i) for i in range(n)])
    best = interleaved({"kernel": (lambda: kernels.advance(*one), 20_000),
                        "batch1": (lambda: car.step(act), 20_000),
                        "many": (lambda: kernels.advance(*many), 3),
                        "fleet": (lambda: fleet.run(0.5, n_sub), 3),
                        "pendulum": (pendulum_stepper(), 20_000)}, args.repeats)
    t_kernel, t_batch1, t_many, t_fleet, t_pend = (best[k][1] for k in ("kernel", "batch1", "many", "fleet",
                                                                          "pendulum"))
    res = {
        "pendulum_step_us": t_pend * 1e6,
        "kernel_control_step_us": t_kernel * 1e6,
        "batch1_control_step_us": t_batch1 * 1e6,
        "kernel_control_step_over_pendulum": t_kernel / t_pend,
        "batch1_control_step_over_pendulum": t_batch1 / t_pend,
        "kernel_vehicle_substeps_per_s": n * n_sub / t_many,
        "batch_with_road_vehicle_substeps_per_s": n * n_sub / t_fleet,
    }
    if args.json:
        print(json.dumps(res))
        return
    print(f"gym.make('Pendulum-v1') step           {res['pendulum_step_us']:8.2f} us")
    print(f"one control step (10 sub-steps), kernel {res['kernel_control_step_us']:8.2f} us "
          f"({res['kernel_control_step_over_pendulum']:.2f} x Pendulum)")
    print(f"one control step, HalfCarBatch.step      {res['batch1_control_step_us']:8.2f} us "
          f"({res['batch1_control_step_over_pendulum']:.2f} x Pendulum)")
    print(f"batch N={n}, kernel                     {res['kernel_vehicle_substeps_per_s']:.3g} "
          "vehicle-sub-steps/s")
    print(f"batch N={n}, with road generation       {res['batch_with_road_vehicle_substeps_per_s']:.3g} "
          "vehicle-sub-steps/s")


if __name__ == "__main__":
    main()
