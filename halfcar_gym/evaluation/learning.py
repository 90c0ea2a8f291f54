"""Learning curves of trained policies as shares of the attainable improvement.

A training run records in its ``learning_curve.csv`` the held-out J (Eq. 26) of the policy so
far, the mean over its configuration's evaluation speeds of the mean J on that speed's roads
(:func:`agents.common.held_out_J_of`), with the run's wall time [s].  To put a curve on the
benchmark's scale, :func:`compute_references` evaluates, on the same roads (the ``eval`` grid of
the configuration: speeds, realizations, duration, transient, seed), the best constant currents
(:data:`~halfcar_gym.evaluation.tables.SHARE_REFERENCE`, 0 %), the clairvoyant bound
(:func:`~halfcar_gym.evaluation.bound.run_bound`, 100 %) and the :data:`TEACHER`; its cells are
stored as the benchmark stores cells (``<out>/<grid>/cells/``), so a run resumes.  The share of a
curve point is ``(J_ref - J) / (J_ref - J_bound)`` with every J the mean over the grid's speeds,
as the curve's J is.  :func:`write_learning` turns the stored curves and cells into
``learning.csv``, ``learning.md`` and ``learning.png`` without simulating; the policies are
those listed in ``<out>/policies.json``.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from halfcar_gym.support.files import write_atomic

from .cells import BOUND_POLICY, load_cells
from .tables import SHARE_REFERENCE

__all__ = ["Grid", "TEACHER", "FOLDER", "POLICIES_FILE", "curve_folders", "compute_references", "learning_rows",
           "write_learning"]

#: the teacher whose share is drawn beside each curve (imitation's teacher, the benchmark's top)
TEACHER = "mpc-preview"
#: the folder under ``docs/results`` that holds the stored learning curves' references
FOLDER = "learning"
POLICIES_FILE = "policies.json"


@dataclass(frozen=True)
class Grid:
    """The held-out roads of a training configuration's ``eval`` entry."""

    speeds: tuple[float, ...]
    realizations: int
    duration: float
    transient: float
    seed: int

    @property
    def name(self) -> str:
        """The folder name of the grid's reference cells."""
        return (f"seed{self.seed}-{self.realizations}x{self.duration:g}s-after{self.transient:g}s-"
                + "-".join(f"{v:g}" for v in self.speeds))


def _grid_of(folder: Path) -> Grid | None:
    ev = json.loads((folder / "config.json").read_text()).get("eval") or {}
    if not ev.get("speeds") or not ev.get("realizations"):
        return None
    return Grid(tuple(float(v) for v in ev["speeds"]), int(ev["realizations"]), float(ev["duration"]),
                float(ev["transient"]), int(ev["seed"]))


def curve_folders(name: str) -> list[tuple[str, Path, Grid]]:
    """(label, folder, grid) of every run of policy ``name`` (a shipped name or a folder) that
    recorded a held-out learning curve: the policy itself, or each member of a composed one."""
    from halfcar_gym.agents.common import member_folders, policy_folder

    root = policy_folder(name)
    if root is None:
        raise ValueError(f"policies: no trained policy {name!r}")
    found = []
    for folder in (root, *member_folders(root)):
        grid = _grid_of(folder) if (folder / "learning_curve.csv").exists() else None
        if grid is not None:
            found.append((str(folder.relative_to(root)) if folder != root else name, folder, grid))
    if not found:
        raise ValueError(f"policies: {name!r} has no learning curve with held-out J (learning_curve.csv with an "
                         "eval grid in config.json)")
    return found


def compute_references(names: Sequence[str], out: str | os.PathLike, *, workers: int = 2, scheduler=None,
                       progress: bool = True) -> list[Path]:
    """The reference cells of every grid the curves of ``names`` were measured on, under
    ``out/<grid>/`` (resumed from the cells there), and ``out/policies.json``; returns the grid
    folders."""
    from .benchmark import run_grid
    from .bound import run_bound

    out = Path(out)
    grids = {g.name: g for name in names for _, _, g in curve_folders(name)}
    for g in grids.values():
        kw = dict(realizations=g.realizations, duration=g.duration, transient=g.transient, seed=g.seed,
                  workers=workers, scheduler=scheduler, progress=progress)
        run_bound(g.speeds, out / g.name, **kw)
        run_grid([SHARE_REFERENCE, TEACHER], g.speeds, out / g.name, **kw)
    out.mkdir(parents=True, exist_ok=True)
    write_atomic(out / POLICIES_FILE, json.dumps(list(names), indent=1) + "\n")
    return [out / n for n in grids]


def _mean_J(cells: dict[tuple[str, float], dict[str, Any]], policy: str, grid: Grid) -> float:
    missing = [v for v in grid.speeds if (policy, v) not in cells]
    if missing:
        raise ValueError(f"learning curves: no {policy} cell at {missing} m/s for grid {grid.name}: "
                         "run `halfcar-gym curves` for this policy")
    return float(np.mean([cells[policy, v]["J"] for v in grid.speeds]))


def learning_rows(names: Sequence[str], out: str | os.PathLike) -> list[dict[str, Any]]:
    """One row per curve point with a held-out J: ``policy``, ``run``, ``round``, ``generation``,
    ``timesteps``, ``wall_time`` [s], ``J``, ``share``, and the run's ``teacher_share`` on the
    same roads."""
    from halfcar_gym.agents.common import read_curve

    rows = []
    for name in names:
        for label, folder, grid in curve_folders(name):
            cells = {(r["cell"]["policy"], r["cell"]["speed"]): r for r in load_cells(Path(out) / grid.name)}
            j_ref, j_bound = _mean_J(cells, SHARE_REFERENCE, grid), _mean_J(cells, BOUND_POLICY, grid)
            j_teacher = _mean_J(cells, TEACHER, grid)
            for point in read_curve(folder / "learning_curve.csv"):
                if math.isnan(point.get("J", math.nan)):
                    continue
                rows.append({"policy": name, "run": label, "grid": grid.name,
                             "round": point.get("round", math.nan), "generation": point.get("generation", math.nan),
                             "timesteps": point["timesteps"], "wall_time": point["wall_time"], "J": point["J"],
                             "share": (j_ref - point["J"]) / (j_ref - j_bound),
                             "teacher_share": (j_ref - j_teacher) / (j_ref - j_bound)})
    return rows


def _table(rows: list[dict[str, Any]]) -> str:
    lines = ["Held-out share of the attainable improvement, (J_ref - J) / (J_ref - J_bound) in %, of each "
             f"training run at its first and last evaluation, with `{SHARE_REFERENCE}` as J_ref and the "
             f"clairvoyant bound as J_bound on the run's own evaluation roads, and `{TEACHER}`'s share on "
             "the same roads; training time is the run's wall time (its `learning_curve.csv`).", "",
             "| policy | run | evaluations | first | last | best | "
             f"`{TEACHER}` | training time [min] |", "|---|---|---|---|---|---|---|---|"]
    runs: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        runs.setdefault((r["policy"], r["run"]), []).append(r)
    for (policy, run), pts in runs.items():
        shares = [100 * p["share"] for p in pts]
        lines.append(f"| `{policy}` | {run} | {len(pts)} | {shares[0]:.1f} | {shares[-1]:.1f} | {max(shares):.1f} "
                     f"| {100 * pts[0]['teacher_share']:.1f} | {pts[-1]['wall_time'] / 60:.1f} |")
    return "\n".join(lines) + "\n"


def _plot(rows: list[dict[str, Any]], folder: Path, figure) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    policies = list(dict.fromkeys(r["policy"] for r in rows))
    ncols = min(3, len(policies))
    nrows = -(-len(policies) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.6 * ncols, 3.6 * nrows), squeeze=False, sharey=True)
    for ax in axes.flat[len(policies):]:
        ax.set_visible(False)
    for ax, policy in zip(axes.flat, policies):
        runs = list(dict.fromkeys(r["run"] for r in rows if r["policy"] == policy))
        for k, run in enumerate(runs):
            pts = [r for r in rows if r["policy"] == policy and r["run"] == run]
            color = f"C{k % 10}"
            ax.plot([p["wall_time"] / 60 for p in pts], [100 * p["share"] for p in pts], "o-", ms=3, color=color,
                    label=run)
            ax.axhline(100 * pts[0]["teacher_share"], color=color, ls="--", lw=0.8)
        ax.set_title(f"{policy}: held-out share")
        ax.set_xlabel("training time [min] (wall clock)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, loc="lower right")
    for row in axes:
        row[0].set_ylabel(f"share of attainable improvement [%]\n(dashed: {TEACHER} on the same roads)")
    fig.tight_layout()
    path = figure.save(fig, folder, "learning")
    plt.close(fig)
    return path


def write_learning(out: str | os.PathLike, names: Sequence[str] | None = None, *, figures: bool = True,
                   target: str | os.PathLike | None = None, figure=None) -> list[Path]:
    """``learning.csv``, ``learning.md`` (and ``learning.png``) of the policies ``names`` (default
    those of ``out/policies.json``) from their curves and the reference cells in ``out``, written
    to ``target`` (default ``out``); returns the paths."""
    import csv
    import io

    out = Path(out)
    if names is None:
        if not (out / POLICIES_FILE).is_file():
            raise ValueError(f"{out / POLICIES_FILE} is missing: run `halfcar-gym curves NAME ... --out {out}`")
        names = json.loads((out / POLICIES_FILE).read_text())
    rows = learning_rows(names, out)
    target = Path(out if target is None else target)
    target.mkdir(parents=True, exist_ok=True)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
    written = [target / "learning.csv", target / "learning.md"]
    write_atomic(written[0], buf.getvalue())
    write_atomic(written[1], _table(rows))
    if figures:
        from halfcar_gym.support.figures import FigureStyle

        written.append(_plot(rows, target, figure or FigureStyle()))
    return written
