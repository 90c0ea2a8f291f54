"""``halfcar-gym pages``: the stored results pages and the README's results table, rewritten from the stored cells."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("pages", help="rewrite the stored results pages from their cells (no simulation)",
                       description="Rewrite the tables and figures of the benchmark folders stored in "
                                   "docs/results/ from their cells, as `halfcar-gym benchmark --out` does, "
                                   "and fill the generated blocks (<!-- results:start NAME --> ... "
                                   "<!-- results:end -->) of README.md and docs/*.md with them. Nothing is "
                                   "simulated. With --check nothing is written: exit code 1 and the list of "
                                   "the files whose text differs from the regenerated one and of the cells "
                                   "that lack a column of their table (written before the metric existed).")
    p.add_argument("--root", default=".", help="the repository folder (default: current)")
    p.add_argument("--check", action="store_true", help="write nothing; exit code 1 if a stored text is stale")
    p.add_argument("--no-figures", dest="figures", action="store_false", help="rewrite the texts only")
    p.set_defaults(func=run)


def run(args) -> int:
    from halfcar_gym.evaluation.pages import regenerate, unfilled_cells

    changed = regenerate(args.root, check=args.check, figures=args.figures)
    for path in changed:
        print(f"{'stale' if args.check else 'rewrote'} {path}")
    unfilled = unfilled_cells(args.root)
    for line in unfilled:
        print(f"{'stale' if args.check else 'warning:'} {line}")
    if args.check and (changed or unfilled):
        if changed:
            print(f"{len(changed)} file(s) differ from their regenerated text: run `halfcar-gym pages`")
        if unfilled:
            print(f"{len(unfilled)} cell(s) cannot fill every column of their table: run their benchmark again")
        return 1
    if not changed and not unfilled:
        print("every results page matches its cells")
    return 0
