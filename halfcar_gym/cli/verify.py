"""``halfcar-gym verify``: equivalent linearization against nonlinear Monte-Carlo simulation."""

from __future__ import annotations

from pathlib import Path

from . import _args


def register(sub) -> None:
    p = sub.add_parser("verify", help="linearization vs Monte-Carlo table and figure",
                       description="Compare the equivalent-linearization rms of every response with "
                                   "Monte-Carlo simulation of the nonlinear MR half car (paper "
                                   "section 7): relative error of each metric with the 95 % "
                                   "confidence interval, and a PNG of rms vs speed (SI units).  Roads "
                                   "whose solution blows up are counted per row and fail the check.  With "
                                   "--env, the quarter or the full car (table and JSON, no figure).")
    _args.add_list(p, "--speeds", default=[5.0, 10.0, 20.0], help="distinct speeds [m/s] (default 5,10,20)")
    _args.add_list(p, "--currents", default=[0.0, 1.5],
                   help="currents [A], each applied to both dampers (default 0,1.5)")
    p.add_argument("--duration", type=float, default=100.0,
                   help="recorded time per realisation [s] (default 100)")
    p.add_argument("--transient", type=float, default=40.0,
                   help="discarded start-up time [s] (default 40; the damper's slow mode is 4-7 s)")
    p.add_argument("--realizations", type=_args.whole, default=20,
                   help="independent roads per case, >= 2 for the intervals (default 20)")
    p.add_argument("--seed", type=_args.whole, default=0, help="seed (default 0)")
    p.add_argument("--out", type=Path, default=Path("."), help="directory of the figure (default: current)")
    _args.add_figure_options(p)
    _args.add_vehicle_options(p)
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.set_defaults(func=run)


def run(args) -> int:
    from halfcar_gym.analysis.verification import compare, format_table, plot_comparison

    _args.check(args, speeds=_args.speed, currents=_args.current,
                duration=_args.real(0.0, unit="s", strict_low=True), transient=_args.real(0.0, unit="s"),
                realizations=_args.integer(2), seed=_args.seed)
    _args.distinct_speeds("--speeds", args.speeds)
    _args.distinct("--currents", args.currents)
    _args.roads_in_memory(args.realizations, args.speeds)
    family = _args.family_vehicle(args)
    if family is not None:
        return _family(args, *family)
    style = _args.figure_style(args)
    out = _args.output_folder("--out", args.out)
    res = compare(args.speeds, args.currents, duration=args.duration, transient=args.transient,
                  realizations=args.realizations, seed=args.seed, progress=not args.json)
    png = plot_comparison(res, style.path(out, "verify_linearization"), dpi=style.dpi)
    if args.json:
        print(_args.dumps({
            "figure": str(png), "duration": res.duration, "transient": res.transient,
            "realizations": res.realizations, "seed": res.seed, "passed": res.passed(),
            "diverged": res.diverged(), "max_abs_rel_error": res.max_abs_error(),
            "rows": [{"speed": r.speed, "current_front": r.current_front, "current_rear": r.current_rear,
                      "linear": r.linear, "monte_carlo": r.monte_carlo, "ci95": r.ci95,
                      "rel_error": r.rel_error, "iterations": r.iterations, "J_linear": r.J_linear,
                      "J_monte_carlo": r.J_monte_carlo, "diverged": r.diverged} for r in res.rows],
        }))
        return 0
    print(format_table(res))
    print(f"wrote {png}")
    return 0


def _family(args, vehicle, tracks) -> int:
    """``verify --env`` for the quarter or the full car: each metric's relative error against the band
    of :func:`halfcar_gym.analysis.verification.acceptance` plus the 95 % interval; exit 1 if one fails."""
    from halfcar_gym.analysis.family import equivalent_linearization, monte_carlo
    from halfcar_gym.analysis.verification import acceptance

    rows = []
    for v in args.speeds:
        for i in args.currents:
            cur = (i,) * len(vehicle.corners)
            lin = equivalent_linearization(vehicle, v, cur, tracks=tracks)
            mc = monte_carlo(vehicle, v, cur, tracks=tracks, realizations=args.realizations,
                             duration=args.duration, transient=args.transient, seed=args.seed)
            err = {k: lin.rms[k] / mc.rms[k] - 1 if mc.rms[k] > 0 else 0.0 for k in lin.rms}
            ok = {k: abs(lin.rms[k] - mc.rms[k]) <= acceptance(k) * mc.rms[k] + mc.ci95[k] for k in lin.rms}
            rows.append({"speed": v, "current": i, "linear": lin.rms, "monte_carlo": mc.rms, "ci95": mc.ci95,
                         "rel_error": err, "within": ok, "iterations": lin.iterations})
    passed = all(all(r["within"].values()) for r in rows)
    if args.json:
        print(_args.dumps({"env": args.env, "tracks": tracks, "duration": args.duration, "transient": args.transient,
                           "realizations": args.realizations, "seed": args.seed, "passed": passed, "rows": rows}))
        return 0 if passed else 1
    print(f"{vehicle.name}, {tracks} tracks: linearization against Monte-Carlo ({args.realizations} roads x "
          f"{args.duration:g} s), relative error, * outside the band plus the interval")
    for r in rows:
        cells = ", ".join(f"{k} {100 * e:+.1f} %{'' if r['within'][k] else '*'}" for k, e in r["rel_error"].items())
        print(f"V = {r['speed']:g} m/s, {r['current']:g} A: {cells}")
    print("passed" if passed else "FAILED")
    return 0 if passed else 1
