"""``halfcar-gym weights``: the NSGA-II search of the H-infinity weights rho3..rho8 (section 5.3)."""

from __future__ import annotations

import json
from pathlib import Path

from halfcar_gym.physics.params import PREVIEW_DISTANCE

from . import _args


def register(sub) -> None:
    p = sub.add_parser("weights", help="NSGA-II search of the H-infinity weights (paper Fig. 5)",
                       description="Search rho3..rho8 by NSGA-II on the H-infinity closed loop "
                                   "(objectives: heave acceleration, strokes, tyre deflections; "
                                   "constraints (39)-(40)), write weights.json (front, compromise, "
                                   "the paper's rho evaluated alike), weights.csv (the same, one row "
                                   "per point) and fig05_pareto.png.  The "
                                   "algorithm is saved after every generation in --out; running the "
                                   "same command again continues an interrupted search.")
    p.add_argument("--population", type=_args.whole, default=100,
                   help="population size, >= 4 (default 100, the paper's)")
    p.add_argument("--generations", type=_args.whole, default=150,
                   help="generations, >= 1 (default 150, the paper's)")
    _args.add_list(p, "--speeds", default=[10.0],
                   help="distinct design speeds [m/s], objectives summed over them (default 10)")
    p.add_argument("--preview-distance", type=float, default=PREVIEW_DISTANCE,
                   help=f"preview P_D [m] (default {PREVIEW_DISTANCE:g})")
    p.add_argument("--coding", choices=("real", "binary"), default="real",
                   help="chromosomes: real log10(rho) with SBX and polynomial mutation (default), or the "
                        "paper's binary coding with uniform crossover and bit-flip mutation")
    p.add_argument("--bits", type=_args.whole, default=None,
                   help="bits per weight of the binary coding, 2..52 (default 16; only with --coding binary)")
    p.add_argument("--seed", type=_args.whole, default=0, help="seed of the search (default 0)")
    p.add_argument("--out", type=Path, default=Path("out/weights"), help="output folder (default out/weights)")
    _args.add_figure_options(p)
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=run)


def run(args) -> int:
    from halfcar_gym.control.weights import DEFAULT_BITS, front_rows, front_summary, plot_front, select_weights
    from halfcar_gym.physics.metrics import PAPER_WEIGHTS
    from halfcar_gym.support.files import write_atomic, write_csv

    _args.check(args, population=_args.integer(4), generations=_args.integer(1), speeds=_args.speed,
                preview_distance=_args.real(0.0, unit="m"), seed=_args.seed, bits=_args.integer(2, 52))
    if args.bits is not None and args.coding != "binary":
        raise ValueError("--bits is only allowed with --coding binary")
    _args.distinct_speeds("--speeds", args.speeds)
    style = _args.figure_style(args)
    _args.output_folder("--out", args.out)
    search = select_weights(speeds=args.speeds, preview_distance=args.preview_distance,
                            population=args.population, generations=args.generations, seed=args.seed,
                            checkpoint=args.out / "checkpoint.pkl", progress=not args.json, coding=args.coding,
                            bits=DEFAULT_BITS if args.bits is None else args.bits)
    summary = {**front_summary(search), "population": args.population, "generations": args.generations,
               "seed": args.seed}
    write_atomic(args.out / "weights.json", json.dumps(summary, indent=1))
    write_csv(args.out / "weights.csv", front_rows(summary))
    png = plot_front(summary, style.path(args.out, "fig05_pareto"), dpi=style.dpi)
    if args.json:
        print(json.dumps(summary))
        return 0
    c = search.compromise
    names = summary["weight_names"]
    coding = "real-coded" if search.coding == "real" else f"{search.bits}-bit binary"
    print(f"NSGA-II {args.population} x {args.generations} {coding}, {search.evaluations} closed-loop evaluations, "
          f"front of {len(search.front_objectives)} ({int(search.front_feasible.sum())} feasible)")
    print(f"{'':>14}" + "".join(f"{n:>14}" for n in names))
    print(f"{'compromise':>14}" + "".join(f"{c.weights[n]:>14.4g}" for n in names))
    print(f"{'paper':>14}" + "".join(f"{PAPER_WEIGHTS[n]:>14.4g}" for n in names))
    print(f"objectives (J1, J3+J4, J5+J6): compromise {tuple(round(x, 6) for x in c.objectives)}"
          f"{'' if c.feasible else ' (violates 39-40)'}, paper {tuple(round(x, 6) for x in summary['paper'])}"
          f"{'' if summary['paper_feasible'] else ' (violates 39-40)'}")
    print(f"wrote {args.out / 'weights.json'}, {args.out / 'weights.csv'} and {png}")
    return 0
