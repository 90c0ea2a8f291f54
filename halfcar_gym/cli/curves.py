"""``halfcar-gym curves``: learning curves of trained policies as shares of the attainable improvement."""

from __future__ import annotations

from . import _args
from .benchmark import connect


def register(sub) -> None:
    p = sub.add_parser("curves", help="learning curves as shares of the attainable improvement",
                       description="For each trained policy (a shipped name or a training folder; a composed "
                                   "policy's members each), the held-out J of its learning curve "
                                   "(learning_curve.csv) put on the benchmark's scale: the same evaluation roads "
                                   "(the eval grid of its config.json) are run by el-optimal (0 %), the "
                                   "clairvoyant bound (100 %) and mpc-preview, stored as benchmark cells under "
                                   "--out/<grid>/ and resumed from there. Writes learning.csv (one row per curve "
                                   "point), learning.md and learning.png in --out; `halfcar-gym pages` rewrites "
                                   "them from the stored cells of docs/results/learning.")
    p.add_argument("policies", nargs="+", metavar="POLICY", help="shipped policy names or training folders")
    p.add_argument("--out", default="out/learning", help="output folder (default out/learning)")
    p.add_argument("--workers", type=_args.whole, default=2, help="local processes, >= 1 (default 2)")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address, e.g. tcp://host:8786")
    _args.add_figure_options(p)
    p.add_argument("--json", action="store_true", help="print the curve points as JSON records")
    p.set_defaults(func=run)


def run(args) -> int:
    _args.check(args, workers=_args.integer(1))
    from halfcar_gym.evaluation.learning import compute_references, curve_folders, learning_rows, write_learning

    for name in args.policies:
        curve_folders(name)                 # ValueError naming a policy without a held-out curve, before any run
    style = _args.figure_style(args)
    out = _args.output_folder("--out", args.out)
    client = connect(args.scheduler) if args.scheduler else None
    try:
        compute_references(args.policies, out, workers=args.workers, scheduler=client, progress=not args.json)
    finally:
        if client is not None:
            client.close()
    written = write_learning(out, args.policies, figure=style)
    if args.json:
        print(_args.dumps(learning_rows(args.policies, out)))
        return 0
    print((out / "learning.md").read_text())
    print("wrote " + ", ".join(str(p) for p in written))
    return 0
