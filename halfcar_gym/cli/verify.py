"""``halfcar-gym verify``: equivalent linearization against nonlinear Monte-Carlo simulation."""

from __future__ import annotations

import json
from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser("verify", help="linearization vs Monte-Carlo table and figure",
                       description="Compare the equivalent-linearization rms of every response with "
                                   "Monte-Carlo simulation of the nonlinear MR half car (paper "
                                   "section 7): relative error of each metric with the 95%% "
                                   "confidence interval, and a PNG of rms vs speed (SI units).")
    p.add_argument("--speeds", type=float, nargs="+", default=[5.0, 10.0, 20.0],
                   help="speeds [m/s] (default 5 10 20)")
    p.add_argument("--currents", type=float, nargs="+", default=[0.0, 1.5],
                   help="currents [A], each applied to both dampers (default 0 1.5)")
    p.add_argument("--duration", type=float, default=100.0,
                   help="recorded time per realisation [s] (default 100)")
    p.add_argument("--transient", type=float, default=40.0,
                   help="discarded start-up time [s] (default 40; the damper's slow mode is 4-7 s)")
    p.add_argument("--realizations", type=int, default=20, help="independent roads per case (default 20)")
    p.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    p.add_argument("--out", type=Path, default=Path("."), help="directory of the PNG (default: current)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..verification import compare, format_table, plot_comparison

    res = compare(args.speeds, args.currents, duration=args.duration, transient=args.transient,
                  realizations=args.realizations, seed=args.seed, progress=not args.json)
    args.out.mkdir(parents=True, exist_ok=True)
    png = plot_comparison(res, args.out / "verify_linearization.png")
    if args.json:
        print(json.dumps({
            "png": str(png), "duration": res.duration, "transient": res.transient,
            "realizations": res.realizations, "seed": res.seed, "passed": res.passed(),
            "max_abs_rel_error": res.max_abs_error(),
            "rows": [{"speed": r.speed, "current_front": r.current_front, "current_rear": r.current_rear,
                      "linear": r.linear, "monte_carlo": r.monte_carlo, "ci95": r.ci95,
                      "rel_error": r.rel_error, "iterations": r.iterations, "J_linear": r.J_linear,
                      "J_monte_carlo": r.J_monte_carlo} for r in res.rows],
        }))
        return 0
    print(format_table(res))
    print(f"wrote {png}")
    return 0
