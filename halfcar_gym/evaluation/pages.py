"""The stored results pages: rewritten from the stored benchmark cells, never typed.

A benchmark folder kept in the repository (``docs/results/<name>/``, :data:`STORED`) holds its
cells (``cells/*.json``) and the tables and figures that ``halfcar-gym benchmark --out`` writes
from them.  :func:`write_results` is that writing step alone (no simulation), shared by the
benchmark command and by :func:`regenerate`.  Pages that show a result (the README's headline
table, the tables quoted in ``docs/*.md``) hold it in a generated block::

    <!-- results:start top/headline -->
    ...
    <!-- results:end -->

whose name is ``<folder>/<what>``: ``headline`` (:func:`headline_table`), ``bound``
(:func:`bound_table`) or the name of a file
the folder's tables are written to (``share.md``, ``paired.md``, ...), copied in whole; or
``performance/table`` and ``performance/summary``, written from the stored outputs of the
benchmark scripts (:mod:`halfcar_gym.evaluation.performance`); or ``learning/learning.md``, the
learning curves' table (:mod:`halfcar_gym.evaluation.learning`); or ``reproduction/summary.md`` and
``reproduction/paper_choices.md``, files that ``halfcar-gym reproduce --out docs/results/reproduction``
wrote, copied without their title; or ``vehicles/<env>`` (``QuarterCarMR-v0``, ``FullCarMR-v0``), the
table of a family vehicle's stored benchmark cells (:func:`~halfcar_gym.evaluation.family.family_table`).
:func:`regenerate` rewrites the folders and fills the blocks; with ``check=True`` it writes
nothing and returns the files whose stored text differs from the regenerated one.
:func:`unfilled_cells` names the stored cells that lack a column of the benchmark table.
"""

from __future__ import annotations

import math
import os
import re
import tempfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from halfcar_gym.evaluation import learning, performance, studies
from halfcar_gym.evaluation.cells import BOUND_POLICY, load_cells, make_cell, write_cells_csv
from halfcar_gym.evaluation.family import family_table, load_family_cells
from halfcar_gym.evaluation.plots import plot_grid, plot_robustness
from halfcar_gym.evaluation.scenarios import NOMINAL
from halfcar_gym.evaluation.tables import (
    DIVERGED_MARK,
    SHARE_REFERENCE,
    bound_cells,
    paired_table,
    robustness_tables,
    share_of_improvement,
    share_table,
    write_table,
)
from halfcar_gym.support.figures import PNG, FigureStyle
from halfcar_gym.support.files import write_atomic

__all__ = ["STORED", "RESULTS_DIR", "PAGES", "write_results", "headline_table", "bound_table", "fill_blocks",
           "regenerate", "unfilled_cells"]

#: the stored benchmark folders under :data:`RESULTS_DIR` and the ``halfcar-gym benchmark``
#: options (beyond the grid, which the cells give) their tables were written with
STORED: dict[str, dict[str, Any]] = {
    "top": {"paired": "skyhook-continuous"},
    "robustness": {},
    "classical": {},
    "learned": {"paired": "skyhook-continuous"},
}
RESULTS_DIR = Path("docs") / "results"          # relative to the repository root
#: the stored output of ``halfcar-gym reproduce`` under :data:`RESULTS_DIR`, and its files that
#: pages may show (copied without their title)
REPRODUCTION = "reproduction"
REPRODUCTION_FILES = ("summary.md", "paper_choices.md")
#: the stored benchmarks of the vehicle family under :data:`RESULTS_DIR`, one folder per environment
VEHICLES = "vehicles"
#: the pages that may hold generated blocks (globs relative to the repository root)
PAGES = ("README.md", "docs/*.md")

#: a generated block; inside a list item its markers are indented, and so is its body
BLOCK = re.compile(r"(?P<indent>[ \t]*)(<!-- results:start (?P<name>[^ ]+) -->\n)(?P<body>.*?)[ \t]*"
                   r"(<!-- results:end -->)", re.S)


def write_results(records: Sequence[dict[str, Any]], out: str | os.PathLike, *, paired: str | None = None,
                  cells: str | os.PathLike | None = None, figures: bool = True,
                  figure: FigureStyle = PNG) -> dict[str, Path | list[Path]]:
    """Every table (and, with ``figures``, every figure) of a benchmark folder from its cell records.

    ``records`` are the benchmarked cells (every scenario; clairvoyant cells are left out and found
    by :func:`~halfcar_gym.evaluation.tables.bound_cells` in ``cells``, default ``out``).  Writes
    ``benchmark.md``/``.csv``; ``paired.md`` against ``paired``; ``share.md``/``.csv`` when the
    bound's and :data:`~halfcar_gym.evaluation.tables.SHARE_REFERENCE`'s cells are there; the
    robustness tables when a scenario other than nominal is; ``cells.csv``, every cell flat.  Returns name
    -> path (``figures``:
    the list of the grid's PNGs)."""
    every = [r for r in records if r["cell"]["policy"] != BOUND_POLICY]
    recs = [r for r in every if r["cell"].get("scenario", NOMINAL) == NOMINAL]
    written: dict[str, Path | list[Path]] = {}
    figs: list[Path] = []
    if any(r["cell"].get("scenario", NOMINAL) != NOMINAL for r in every):
        for p in robustness_tables(every, out):
            if p is not None:
                written[p.name] = p
        if figures:
            written["robustness.png"] = plot_robustness(every, out, figure=figure)
    for p in write_table(recs, out):
        written[p.name] = p
    bounds = bound_cells(out if cells is None else cells, recs)
    if figures:
        figs += plot_grid(recs, out, bounds=bounds, figure=figure)
    if paired is not None:
        written["paired.md"] = paired_table(recs, paired, out)
    if bounds and any(r["cell"]["policy"] == SHARE_REFERENCE for r in recs):
        for p in share_table(recs + bounds, out):
            written[p.name] = p
    written["cells.csv"] = write_cells_csv(out, out if cells is None else cells)
    if figures:
        written["figures"] = figs
    return written


def headline_table(records: Sequence[dict[str, Any]]) -> str:
    """The README's results table: J (Eq. 26) of every policy at every speed with its 95 %
    half-width, and, where the folder holds the clairvoyant bound's cells, its share of the
    attainable improvement (the range over the speeds)."""
    recs = [r for r in records if r["cell"].get("scenario", NOMINAL) == NOMINAL]
    if not recs:
        raise ValueError("headline table: no nominal cells")
    speeds = sorted({r["cell"]["speed"] for r in recs})
    cells = {(r["cell"]["policy"], r["cell"]["speed"]): r for r in recs}
    policies = sorted({p for p, _ in cells}, key=lambda p: np.mean([cells[p, v]["J"] for v in speeds
                                                                    if (p, v) in cells]))
    shares: dict[str, list[float]] = {}
    if any(p == BOUND_POLICY for p, _ in cells) and any(p == SHARE_REFERENCE for p, _ in cells):
        for row in share_of_improvement(recs):
            if not math.isnan(row["share"]):
                shares.setdefault(row["policy"], []).append(100 * row["share"])
    first = recs[0]["cell"]
    share_text = (f" and the share of the attainable improvement between `{SHARE_REFERENCE}` (0 %) and the "
                  f"clairvoyant bound `{BOUND_POLICY}` (100 %, an upper estimate), lowest to highest over the "
                  "speeds" if shares else "")
    lines = [f"J (Eq. 26) on {first['realizations']} roads per speed ({first['duration']:g} s records after "
             f"{first['transient']:g} s, seed {first['seed']}, the same roads for every policy; ± 95 % half-width)"
             f"{share_text}:", "", "| policy | " + " | ".join(f"J at {v:g} m/s" for v in speeds) +
             (" | share |" if shares else " |"), "|---|" + "---|" * (len(speeds) + bool(shares))]
    lost = []
    for p in policies:
        row = []
        for v in speeds:
            r = cells.get((p, v))
            if r is None:
                row.append("")
                continue
            text = f"{r['J']:.2f} ± {r['J_ci95']:.2f}"
            if r.get("diverged"):
                text += f" {DIVERGED_MARK}"
                lost.append(f"`{p}` at {v:g} m/s")
            row.append(text)
        s = shares.get(p)
        share = "" if not s else (f"{min(s):.0f} %" if round(min(s)) == round(max(s))
                                  else f"{min(s):.0f} to {max(s):.0f} %")
        lines.append(f"| `{p}` | " + " | ".join(row) + (f" | {share} |" if shares else " |"))
    if lost:
        lines += ["", f"{DIVERGED_MARK} the car diverged on some roads, left out of J: " + ", ".join(lost)]
    return "\n".join(lines) + "\n"


def bound_table(folder: str | os.PathLike) -> str:
    """The clairvoyant bound of a folder, per speed: its J with the 95 % half-width, the CPU time
    per road (median, largest), the largest gap between the optimiser's J and the environment's
    re-measured J on a road, and the active car's LQ preview limit where ``limits/`` holds it."""
    folder = Path(folder)
    bound = sorted((r for r in load_cells(folder) if r["cell"]["policy"] == BOUND_POLICY),
                   key=lambda r: r["cell"]["speed"])
    if not bound:
        raise ValueError(f"bound table: no {BOUND_POLICY} cells in {folder / 'cells'}")
    limits = {r["cell"]["speed"]: r for r in (_read_limit(p) for p in sorted((folder / "limits").glob("*.json")))}
    lines = ["| speed [m/s] | J (clairvoyant) | CPU s per road, median | max | optimiser vs environment, largest "
             "| active car: LQ preview limit (preview) |", "|---|---|---|---|---|---|"]
    for r in bound:
        v = r["cell"]["speed"]
        cpu = np.asarray(r["cpu_seconds_per_road"], dtype=float)
        gap = np.max(np.abs(np.asarray(r["J_optimiser_per_road"]) / np.asarray(r["J_per_road"]) - 1.0))
        lim = limits.get(v)
        limit = "" if lim is None else f"{lim['J']:.3f} ({lim['preview_distance']:g} m)"
        lines.append(f"| {v:g} | {r['J']:.3f} ± {r['J_ci95']:.3f} | {np.median(cpu):.1f} | {cpu.max():.1f} "
                     f"| {100 * gap:.4f} % | {limit} |")
    return "\n".join(lines) + "\n"


def _read_limit(path: Path) -> dict[str, Any]:
    import json

    return json.loads(path.read_text())


def fill_blocks(text: str, render: Callable[[str], str]) -> str:
    """``text`` with the body of every generated block replaced by ``render(name)``."""
    def fill(m: re.Match) -> str:
        pad = m.group("indent")
        body = "".join(pad + line if line.strip() else line for line in render(m.group("name")).splitlines(True))
        return pad + m.group(2) + body + pad + m.group(5)

    return BLOCK.sub(fill, text)


def _block_renderer(results: Path, tables: Path) -> Callable[[str], str]:
    """``render(name)`` for :func:`fill_blocks`: the cells of the folders under ``results``, their
    regenerated tables under ``tables``."""
    loaded: dict[str, list[dict[str, Any]]] = {}

    def render(name: str) -> str:
        folder, _, what = name.partition("/")
        if folder == performance.FOLDER and what in performance.BLOCKS:
            return performance.BLOCKS[what](results / folder)
        if what in studies.BLOCKS.get(folder, {}):
            return studies.BLOCKS[folder][what](results / folder)
        if folder == VEHICLES:
            cells = results / folder / what
            if not (cells / "cells").is_dir():
                raise ValueError(f"generated block {name!r}: {cells / 'cells'} is missing (run `halfcar-gym "
                                 f"benchmark --env {what} --out {cells}`)")
            return family_table(load_family_cells(cells))
        if folder == REPRODUCTION and what in REPRODUCTION_FILES:
            path = results / folder / what
            if not path.is_file():
                raise ValueError(f"generated block {name!r}: {path} is missing (run `halfcar-gym reproduce "
                                 f"--out {results / folder}`)")
            text = path.read_text()
            return text.split("\n", 1)[1].lstrip("\n") if text.startswith("# ") else text
        if folder == learning.FOLDER and what == "learning.md":
            if not (tables / folder / what).is_file():
                raise ValueError(f"generated block {name!r}: {results / folder} holds no learning curves "
                                 "(run `halfcar-gym curves ... --out` there)")
            return (tables / folder / what).read_text()
        if folder not in STORED or not what:
            raise ValueError(f"generated block {name!r}: the name must be <folder>/<what> with folder one of "
                             f"{sorted(STORED)}, {performance.FOLDER}/<what> with what one of "
                             f"{sorted(performance.BLOCKS)}, {learning.FOLDER}/learning.md, {REPRODUCTION}/<what> "
                             f"with what one of {list(REPRODUCTION_FILES)}, or {VEHICLES}/<env id>")
        if what == "headline":
            if folder not in loaded:
                loaded[folder] = load_cells(results / folder)
            return headline_table(loaded[folder])
        if what == "bound":
            return bound_table(results / folder)
        path = tables / folder / what
        if not path.is_file():
            raise ValueError(f"generated block {name!r}: {folder} writes no file {what!r}")
        return path.read_text()

    return render


def unfilled_cells(root: str | os.PathLike = ".", stored: Mapping[str, Mapping[str, Any]] = STORED) -> list[str]:
    """One line for each stored benchmark cell (the clairvoyant bound's aside, which the benchmark
    table does not show) that lacks a metric of the benchmark table's columns, a cell written
    before the metric existed: its column would stay blank until the cell is evaluated again."""
    from halfcar_gym.physics.metrics import COMFORT_METRIC_NAMES, METRIC_NAMES

    lines = []
    for name in stored:
        cells = Path(root) / RESULTS_DIR / name / "cells"
        for rec in load_cells(cells.parent):
            missing = [k for k in METRIC_NAMES + COMFORT_METRIC_NAMES if k not in rec["rms"]]
            if missing and rec["cell"]["policy"] != BOUND_POLICY:
                lines.append(f"{cells / make_cell(rec['cell']).filename} has no {', '.join(missing)} (written "
                             "before the metric existed): evaluate it again")
    return lines


def regenerate(root: str | os.PathLike = ".", *, check: bool = False, figures: bool = True,
               stored: Mapping[str, Mapping[str, Any]] = STORED) -> list[Path]:
    """Rewrite the tables (and ``figures``) of every stored folder of the repository at ``root``
    from its cells and fill the generated blocks of its pages; returns the files changed.

    With ``check``, nothing is written: the folders are regenerated into a temporary copy and
    the files whose stored text differs from the regenerated one are returned."""
    root = Path(root)
    results = root / RESULTS_DIR
    if not (root / "README.md").is_file() or not results.is_dir():
        raise ValueError(f"--root {str(root)!r} must be the repository (README.md and {RESULTS_DIR}/ in it)")
    changed: list[Path] = []
    with tempfile.TemporaryDirectory() as tmp:
        target = Path(tmp) if check else results
        for name, options in stored.items():
            src, out = results / name, target / name
            out.mkdir(parents=True, exist_ok=True)
            before = {p.name: p.read_text() for p in src.iterdir() if p.suffix in (".md", ".csv")}
            written = write_results(load_cells(src), out, paired=options.get("paired"), cells=src,
                                    figures=figures and not check)
            texts = {n: p for n, p in written.items() if isinstance(p, Path) and p.suffix in (".md", ".csv")}
            changed += [src / n for n, p in texts.items() if p.read_text() != before.get(n)]
        src = results / learning.FOLDER
        if (src / learning.POLICIES_FILE).is_file():
            before = {p.name: p.read_text() for p in src.iterdir() if p.suffix in (".md", ".csv")}
            for p in learning.write_learning(src, target=target / learning.FOLDER, figures=figures and not check):
                if p.suffix in (".md", ".csv") and p.read_text() != before.get(p.name):
                    changed.append(src / p.name)
        render = _block_renderer(results, target)
        for page in sorted({p for pattern in PAGES for p in root.glob(pattern)}):
            text = page.read_text()
            new = fill_blocks(text, render)
            if new != text:
                changed.append(page)
                if not check:
                    write_atomic(page, new)
    return changed
