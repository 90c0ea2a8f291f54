"""``halfcar-gym benchmark``: every controller on identical random roads over a speed grid."""

from __future__ import annotations

from . import _args

DEFAULT_SPEEDS = (5.0, 10.0, 15.0, 20.0)
SCHEDULER_TIMEOUT = 5.0        # [s] to reach a Dask scheduler before giving up


def register(sub) -> None:
    p = sub.add_parser("benchmark", help="compare controllers on common random roads",
                       description="Evaluate policies (baselines and shipped learned agents) over "
                                   "speeds x road realisations with common random numbers; writes "
                                   "a Markdown and CSV table, cells.csv (every cell in --out, one row per "
                                   "policy, speed, scenario and metric) and PNG figures, resumes interrupted "
                                   "runs from the finished cells in --out (a cell of other roads or "
                                   "settings, or of a learned agent whose files changed, runs again). "
                                   "When `halfcar-gym bound` has written the clairvoyant cells of the "
                                   "same roads into --out and el-optimal is benchmarked, also writes "
                                   "share.md and share.csv: each policy's share of the attainable "
                                   "improvement (J_el-optimal - J) / (J_el-optimal - J_clairvoyant), "
                                   "and shades the region below the bound in the J figure.")
    _args.add_list(p, "--policies", of="names", default=None,
                   help="comma-separated policy names or training folders (default: every baseline and shipped "
                        "agent); a folder's stable-baselines3 model.zip is unpickled when loaded and can run any "
                        "code: give only folders you trust (`halfcar-gym export` writes a policy as ONNX, which "
                        "runs none)")
    _args.add_list(p, "--speeds", default=list(DEFAULT_SPEEDS),
                   help="comma-separated distinct speeds [m/s] (default 5,10,15,20); the roads at a speed are "
                        "drawn from its position in this list, so runs compare road by road only with the same list")
    p.add_argument("--realizations", type=_args.whole, default=10,
                   help="roads per speed, >= 2 for the intervals (default 10)")
    p.add_argument("--duration", type=float, default=20.0,
                   help="recorded time per road [s] (default 20)")
    p.add_argument("--transient", type=float, default=2.0,
                   help="discarded start-up time [s] (default 2)")
    p.add_argument("--seed", type=_args.whole, default=0, help="seed of the roads (default 0)")
    p.add_argument("--out", default="out/benchmark", help="output folder (default out/benchmark)")
    p.add_argument("--workers", type=_args.whole, default=2, help="local processes, >= 1 (default 2)")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address, e.g. tcp://host:8786")
    p.add_argument("--paired", default=None, metavar="POLICY",
                   help="also write paired.md: every policy's J over POLICY's on the same roads, "
                        "minus 1 in %%, with 95 %% intervals")
    _args.add_list(p, "--scenario", of="names", default=None, dest="scenarios",
                   help="comma-separated test conditions (halfcar_gym.evaluation.scenarios; default nominal only): "
                        "nominal, speed-hump, pothole, noisy-sensors, preview-error, heavy-payload, worn-damper. "
                        "nominal always runs too (the reference); with another scenario also writes robustness.md, "
                        "robustness.csv and robustness.png (J and rms heave_acc_wk per policy and scenario, each "
                        "one's paired change against nominal on the same roads) and, for road events, "
                        "robustness_transient.md")
    p.add_argument("--env", default="HalfCarMR-v0", type=lambda t: t.removeprefix("halfcar_gym/"),
                   choices=_args.VEHICLE_ENVS,
                   help="the vehicle (default HalfCarMR-v0): QuarterCarMR-v0 or FullCarMR-v0 benchmark the policies "
                        "that drive them (cells and benchmark.md in --out, a table per --scenario; no pairs, figures "
                        "or workers)")
    _args.add_figure_options(p)
    p.add_argument("--json", action="store_true",
                   help="print the cells as JSON records, one flat object per cell (J and every metric with "
                        "<name>_ci95; the per-road values are in --out/cells/*.json, all cells one row per "
                        "metric in --out/cells.csv)")
    p.set_defaults(func=run)


def default_policies(*, quiet: bool = True) -> list[str]:
    """Every registered policy (:mod:`halfcar_gym.registry`) whose modules are installed; unless
    ``quiet``, one line on stderr names those left out (networks without the [rl] extra)."""
    import sys

    from halfcar_gym import registry

    left = registry.not_installed()
    if left and not quiet:
        extras = " ".join(f"[{e}]" for e in sorted(set(left.values())))
        print(f"halfcar-gym benchmark: left out {', '.join(left)} (need the {extras} extra)", file=sys.stderr)
    return [n for n in registry.names() if n not in left]


def connect(address: str):
    """A ``distributed.Client`` of the scheduler at ``address``; ValueError naming --scheduler if
    none answers within :data:`SCHEDULER_TIMEOUT`."""
    try:
        from distributed import Client
    except ImportError:        # pragma: no cover - depends on the installation
        raise ValueError("--scheduler needs the dask 'distributed' package: pip install distributed") from None
    try:
        return Client(address, timeout=SCHEDULER_TIMEOUT)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ValueError(f"--scheduler {address!r}: no Dask scheduler answered within "
                         f"{SCHEDULER_TIMEOUT:g} s ({reason})") from None


def run(args) -> int:
    client = connect(args.scheduler) if args.scheduler else None   # first: the heavy imports come after
    try:
        return _run(args, client)
    finally:
        if client is not None:
            client.close()


def _family(args) -> int:
    """``benchmark --env`` for the quarter or the full car (:mod:`halfcar_gym.evaluation.family`)."""
    from halfcar_gym.baselines import support_matrix
    from halfcar_gym.evaluation.family import family_grid, family_table
    from halfcar_gym.support.files import write_atomic

    for flag, given in (("--paired", args.paired), ("--scheduler", args.scheduler)):
        if given:
            raise ValueError(f"{flag} applies to --env HalfCarMR-v0 only")
    env_id = f"halfcar_gym/{args.env}"
    drives = [n for n, envs in support_matrix().items() if env_id in envs]
    policies = args.policies or drives
    _args.distinct("--policies", policies)
    from halfcar_gym import registry

    for name in policies:
        if name not in drives and registry.spec(name).env_id != env_id:     # a training folder of this vehicle
            raise ValueError(f"--policies: {name!r} does not drive {args.env}; those that do: {', '.join(drives)} "
                             "and training folders of its environment")
    out = _args.output_folder("--out", args.out)
    recs = family_grid(policies, args.speeds, env_id, out, realizations=args.realizations, duration=args.duration,
                       transient=args.transient, seed=args.seed, progress=not args.json,
                       scenarios=["nominal"] + [s for s in dict.fromkeys(args.scenarios or ()) if s != "nominal"])
    table = family_table(recs)
    write_atomic(out / "benchmark.md", table)
    if args.json:
        print(_args.dumps(recs))
    else:
        print(table)
        print(f"wrote {out / 'benchmark.md'} and {len(recs)} cells in {out / 'cells'}")
    return 0


def _run(args, client) -> int:
    from halfcar_gym.evaluation.benchmark import check_policies, check_scenarios, run_grid
    from halfcar_gym.evaluation.cells import flat_record
    from halfcar_gym.evaluation.pages import write_results
    from halfcar_gym.evaluation.tables import DIVERGED_MARK

    _args.check(args, speeds=_args.speed, realizations=_args.integer(2),
                duration=_args.real(0.0, unit="s", strict_low=True), transient=_args.real(0.0, unit="s"),
                seed=_args.seed, workers=_args.integer(1))
    _args.distinct_speeds("--speeds", args.speeds)
    if args.env != "HalfCarMR-v0":
        return _family(args)
    policies = args.policies or default_policies(quiet=False)
    _args.distinct("--policies", policies)
    check_policies(policies, "--policies")
    if args.paired is not None and args.paired not in policies:
        raise ValueError(f"--paired {args.paired!r} must be one of the benchmarked policies {policies}")
    from halfcar_gym.evaluation.scenarios import NOMINAL, scenario

    scenarios = [NOMINAL] + [s for s in dict.fromkeys(args.scenarios or ()) if s != NOMINAL]
    for name in scenarios:
        try:
            scenario(name)
        except ValueError as exc:
            raise ValueError(f"--scenario: {exc}") from None
    check_scenarios(scenarios, policies, args.speeds, transient=args.transient, duration=args.duration)
    _args.roads_in_memory(args.realizations, args.speeds)
    style = _args.figure_style(args)
    out = _args.output_folder("--out", args.out)
    recs = run_grid(policies, args.speeds, out, realizations=args.realizations, duration=args.duration,
                    transient=args.transient, seed=args.seed, workers=args.workers, scheduler=client,
                    progress=not args.json, scenarios=scenarios)
    every = recs
    recs = [r for r in every if r["cell"].get("scenario", NOMINAL) == NOMINAL]
    files = write_results(every, out, paired=args.paired, figure=style)
    csv_path, md_path, figs = files["benchmark.csv"], files["benchmark.md"], files["figures"]
    paired, share = files.get("paired.md"), files.get("share.md")
    robust = None
    if len(scenarios) > 1:
        robust = tuple(files.get(n) for n in ("robustness.md", "robustness.csv", "robustness_transient.md",
                                              "robustness.png"))
    if args.json:
        print(_args.dumps([flat_record(r) for r in every]))
    else:
        print(md_path.read_text())
        for extra in (paired, share):
            if extra is not None:
                print(extra.read_text())
        lost = [r for r in recs if r.get("diverged")]
        if lost:
            print(f"{len(lost)} of {len(recs)} cells lost roads to divergence ({sum(r['diverged'] for r in lost)} "
                  f"roads), marked {DIVERGED_MARK} above")
        if robust is not None:
            print(robust[0].read_text())
        written = "".join(f", {x}" for x in (paired, share, *(robust or ())) if x is not None)
        print(f"wrote {csv_path}, {md_path}, {out / 'cells.csv'}{written} and {len(figs)} figures in {args.out}")
    return 0
