"""``halfcar-gym benchmark``: every controller on identical random roads over a speed grid."""

from __future__ import annotations

import json

DEFAULT_SPEEDS = (5.0, 10.0, 15.0, 20.0)


def _floats(text: str) -> list[float]:
    return [float(x) for x in text.replace(",", " ").split()]


def _names(text: str) -> list[str]:
    return [x for x in text.replace(",", " ").split() if x]


def register(sub) -> None:
    p = sub.add_parser("benchmark", help="compare controllers on common random roads",
                       description="Evaluate policies (baselines and shipped learned agents) over "
                                   "speeds x road realisations with common random numbers; writes "
                                   "a Markdown and CSV table and PNG figures, resumes interrupted "
                                   "runs from the finished cells in --out (a cell of other roads or "
                                   "settings, or of a learned agent whose files changed, runs again).")
    p.add_argument("--policies", type=_names, default=None,
                   help="comma-separated policy names (default: every baseline and shipped agent)")
    p.add_argument("--speeds", type=_floats, default=list(DEFAULT_SPEEDS),
                   help="comma-separated speeds [m/s] (default 5,10,15,20); the roads at a speed are drawn "
                        "from its position in this list, so runs compare road by road only with the same list")
    p.add_argument("--realizations", type=int, default=10, help="roads per speed (default 10)")
    p.add_argument("--duration", type=float, default=20.0, help="recorded time per road [s] (default 20)")
    p.add_argument("--transient", type=float, default=2.0, help="discarded start-up time [s] (default 2)")
    p.add_argument("--seed", type=int, default=0, help="seed of the roads (default 0)")
    p.add_argument("--out", default="out/benchmark", help="output folder (default out/benchmark)")
    p.add_argument("--workers", type=int, default=2, help="local processes (default 2)")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address, e.g. tcp://host:8786")
    p.add_argument("--paired", default=None, metavar="POLICY",
                   help="also write paired.md: every policy's J over POLICY's on the same roads, "
                        "minus 1 in %%, with 95 %% intervals")
    p.add_argument("--json", action="store_true", help="print the records as JSON")
    p.set_defaults(func=run)


def default_policies() -> list[str]:
    """Every registered baseline, and every shipped learned policy when the [rl] extra is installed."""
    import importlib.util

    import agents
    import baselines
    names = list(baselines.available())
    if importlib.util.find_spec("stable_baselines3") is not None:
        names += agents.available()
    return names


def run(args) -> int:
    from ..benchmark import paired_table, plot_grid, run_grid, write_table

    if args.realizations < 2:
        raise ValueError(f"realizations must be >= 2 for confidence intervals, got {args.realizations}")
    if not args.speeds or min(args.speeds) <= 0:
        raise ValueError(f"speeds must be positive [m/s], got {args.speeds}")
    policies = args.policies or default_policies()
    if args.paired is not None and args.paired not in policies:
        raise ValueError(f"--paired {args.paired!r} must be one of the benchmarked policies {policies}")
    recs = run_grid(policies, args.speeds, args.out, realizations=args.realizations,
                    duration=args.duration, transient=args.transient, seed=args.seed,
                    workers=args.workers, scheduler=args.scheduler, progress=not args.json)
    csv_path, md_path = write_table(recs, args.out)
    figs = plot_grid(recs, args.out)
    paired = paired_table(recs, args.paired, args.out) if args.paired else None
    if args.json:
        print(json.dumps(recs))
    else:
        print(md_path.read_text())
        if paired is not None:
            print(paired.read_text())
        print(f"wrote {csv_path}, {md_path}{f', {paired}' if paired else ''} and {len(figs)} figures in {args.out}")
    return 0
