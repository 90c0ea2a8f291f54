"""``halfcar-gym reproduce``: the paper's section 8, figures and a report with verdicts."""

from __future__ import annotations

import json
import time

from . import _args


def register(sub) -> None:
    p = sub.add_parser("reproduce", help="reproduce the paper's results section with verdicts",
                       description="The paper's five schemes (passive, H-infinity without / with preview, "
                                   "MR with the mean-square-equivalent currents without / with preview) "
                                   "over speed: linearization and frequency-domain curves, Monte-Carlo "
                                   "markers, PNG equivalents of Figs. 6-19, and report.md / report.html "
                                   "listing each claim of the paper with a verdict and why it differs from "
                                   "the paper (also reproduction.csv, one row per claim; summary.md in "
                                   "short), the paper's unstated choices and how each verdict depends on "
                                   "them (sensitivity.csv, paper_choices.md).")
    p.add_argument("--out", default="out/reproduce", help="output folder (default out/reproduce)")
    p.add_argument("--quick", action="store_true",
                   help="short Monte-Carlo (fewer, shorter roads at two speeds); same analysis speeds and "
                        "sensitivity table as the default")
    p.add_argument("--seed", type=_args.whole, default=0, help="seed of the Monte-Carlo roads (default 0)")
    _args.add_figure_options(p)
    p.add_argument("--json", action="store_true", help="print the verdicts as JSON")
    p.set_defaults(func=run)


def run(args) -> int:
    import numpy as np

    from halfcar_gym.paper.claims import claims
    from halfcar_gym.paper.figures import write_figures
    from halfcar_gym.paper.report import counts_line, verdict_counts, write_report
    from halfcar_gym.paper.reproduce import run as reproduce
    from halfcar_gym.support.files import write_csv

    _args.check(args, seed=_args.seed)
    style = _args.figure_style(args)
    out = _args.output_folder("--out", args.out)
    t0 = time.perf_counter()
    # both modes judge the same analysis speeds; quick shortens the Monte-Carlo only
    if args.quick:
        rep = reproduce(np.arange(2.0, 24.01, 2.0), mc_speeds=np.array([8.0, 20.0]), mode="quick",
                        realizations=6, duration=30.0, transient=10.0, seed=args.seed, progress=not args.json)
    else:
        rep = reproduce(np.arange(2.0, 24.01, 2.0), mc_speeds=np.array([4.0, 8.0, 12.0, 16.0, 20.0, 24.0]),
                        mode="default", realizations=12, duration=60.0, transient=20.0, seed=args.seed,
                        progress=not args.json)
    figs = write_figures(rep, out, figure=style)
    md, html, js = write_report(rep, out, figs)
    verdicts = claims(rep)
    rows = [{"where": c.where, "claim": c.text, "verdict": c.verdict, "reason": c.reason} for c in verdicts]
    table = write_csv(out / "reproduction.csv", rows)
    if args.json:
        print(json.dumps(rows))
        return 0
    width = max(len(c.text) for c in verdicts)
    for c in verdicts:
        print(f"{c.where:<12} {c.text:<{width}}  {c.verdict}")
    print(f"\n{counts_line(verdict_counts(verdicts))}")
    print(f"wrote {md}, {html}, {js}, {table}, summary.md and {len(figs)} figures in {time.perf_counter() - t0:.0f} s")
    return 0
