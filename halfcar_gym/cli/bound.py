"""``halfcar-gym bound``: the clairvoyant optimum of J on the benchmark's roads, and the active car's limit."""

from __future__ import annotations

from . import _args
from .benchmark import DEFAULT_SPEEDS, connect


def register(sub) -> None:
    p = sub.add_parser("bound", help="the clairvoyant optimum of J (an upper estimate) on the benchmark's roads",
                       description="For every benchmark road (same seeds and settings as `benchmark`) the two "
                                   "current histories that minimise J (Eq. 26) with the whole road known in "
                                   "advance, on the nonlinear MR car: L-BFGS-B with an adjoint gradient, started "
                                   "from policies' histories on the same road (mpc-preview's and "
                                   "skyhook-continuous's by default), until J falls by less than --ftol of itself "
                                   "in an iteration. A local "
                                   "optimum of a non-convex problem, hence an upper estimate of the true clairvoyant "
                                   "optimum; its J is re-measured by the environment. Written as benchmark cells of "
                                   "policy 'clairvoyant' (out/cells/), each road as soon as it is done "
                                   "(out/bound/), resuming from finished roads; plus the active car's LQ preview "
                                   "limit per speed (out/limits/, policy 'lq-preview-limit', stationary analysis). "
                                   "Flat tables: cells.csv (one row per cell and metric) and bound.csv (one row "
                                   "per road).")
    _args.add_list(p, "--speeds", default=list(DEFAULT_SPEEDS),
                   help="comma-separated speeds [m/s] (default 5,10,15,20); the roads follow a speed's position "
                        "in the list, as in `benchmark`")
    p.add_argument("--realizations", type=_args.whole, default=10, help="roads per speed (default 10)")
    p.add_argument("--duration", type=float, default=20.0, help="recorded time per road [s] (default 20)")
    p.add_argument("--transient", type=float, default=2.0, help="discarded start-up time [s] (default 2)")
    p.add_argument("--seed", type=_args.whole, default=0, help="seed of the roads (default 0)")
    _args.add_list(p, "--start-from", of="names", default=[], metavar="POLICIES",
                   help="comma-separated MR policies whose current histories also start the optimiser "
                        "(mpc-preview and skyhook-continuous always do; soft and hard are the constant 0 and 1.5 A)")
    p.add_argument("--max-iter", type=_args.whole, default=1500,
                   help="L-BFGS-B iterations per road, at most (default 1500; with several starts 50 from each, "
                        "then the best one continues)")
    p.add_argument("--ftol", type=float, default=None,
                   help="stop when J falls by less than this share of itself in an iteration (default 1e-7)")
    p.add_argument("--env", default="HalfCarMR-v0", type=lambda t: t.removeprefix("halfcar_gym/"),
                   choices=_args.VEHICLE_ENVS,
                   help="the vehicle (default HalfCarMR-v0): QuarterCarMR-v0 or FullCarMR-v0 optimise their corners' "
                        "currents on the roads of `benchmark --env` (cells in the family's format, no active limit)")
    p.add_argument("--out", default="out/benchmark", help="output folder (default out/benchmark)")
    p.add_argument("--workers", type=_args.whole, default=2, help="local processes, >= 1 (default 2)")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address, e.g. tcp://host:8786")
    p.add_argument("--json", action="store_true",
                   help="print the cells as JSON records, one flat object per cell (as benchmark --json)")
    p.set_defaults(func=run)


def run(args) -> int:
    _args.check(args, speeds=_args.speed, realizations=_args.integer(2),
                duration=_args.real(0.0, unit="s", strict_low=True), transient=_args.real(0.0, unit="s"),
                seed=_args.seed, workers=_args.integer(1), max_iter=_args.integer(1),
                ftol=_args.real(0.0, 0.1, strict_low=True))
    _args.distinct_speeds("--speeds", args.speeds)
    from halfcar_gym import MR_ENV
    from halfcar_gym.evaluation.benchmark import check_policies

    env_id = f"halfcar_gym/{args.env}"
    if env_id == MR_ENV:
        check_policies(args.start_from, "--start-from", env_id=MR_ENV)
    else:
        from halfcar_gym.baselines import support_matrix

        drives = [n for n, envs in support_matrix().items() if env_id in envs]
        for name in args.start_from:
            if name not in drives:
                raise ValueError(f"--start-from: {name!r} does not drive {args.env}; those that do: "
                                 f"{', '.join(drives)}")
    out = _args.output_folder("--out", args.out)
    client = connect(args.scheduler) if args.scheduler else None
    try:
        from halfcar_gym.evaluation.bound import FTOL, run_bound

        recs = run_bound(args.speeds, out, realizations=args.realizations, duration=args.duration,
                         transient=args.transient, seed=args.seed, start_from=args.start_from,
                         workers=args.workers, scheduler=client, progress=not args.json, max_iter=args.max_iter,
                         ftol=FTOL if args.ftol is None else args.ftol, env_id=env_id)
    finally:
        if client is not None:
            client.close()
    if args.json:
        from halfcar_gym.evaluation.cells import flat_record

        print(_args.dumps([flat_record(r) if env_id == MR_ENV else r for r in recs]))
        return 0
    for r in recs:
        c = r["cell"]
        extra = (f", preview {r['preview_distance']:g} m (stationary analysis)" if "preview_distance" in r
                 else f" ± {r['J_ci95']:.2g}, per road " + ", ".join(f"{j:.4g}" for j in r["J_per_road"]))
        print(f"{c['policy']} @ {c['speed']:g} m/s: J = {r['J']:.4g}{extra}")
    if env_id == MR_ENV:
        print(f"wrote {out}/cells, {out}/bound, {out}/limits, {out}/cells.csv and {out}/bound.csv")
    else:
        print(f"wrote {out}/cells, {out}/bound and {out}/bound.csv")
    return 0
