"""Benchmark cells: what one (policy, speed, scenario) evaluation is, and how it is stored.

A cell is one triple (:class:`Cell`, :class:`ScenarioCell`); its record, the evaluation's
statistics with the cell's settings, is written once to ``out/cells/<policy>@<speed>.json``
(``<policy>@<speed>@<scenario>.json`` for a scenario other than ``nominal``) by an atomic rename.
:func:`load_cells` reads a folder's records; :func:`cell_rows` and :func:`write_cells_csv` flatten
them (one row per policy, speed, scenario and metric).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from halfcar_gym.evaluation.scenarios import NOMINAL
from halfcar_gym.physics.metrics import COMFORT_METRIC_UNITS, METRIC_UNITS
from halfcar_gym.support.files import write_csv

#: the policy name of the clairvoyant bound's cells (:mod:`halfcar_gym.evaluation.bound`)
BOUND_POLICY = "clairvoyant"

__all__ = ["BOUND_POLICY", "Cell", "ScenarioCell", "make_cell", "cell_scenario", "read_cell", "record_scenario",
           "load_cells", "CELL_COLUMNS", "cell_rows", "flat_record", "write_cells_csv"]


@dataclass(frozen=True)
class Cell:
    """One evaluation: ``policy`` at ``speed`` [m/s] (index ``speed_index`` in the grid), nominal scenario."""

    policy: str
    speed: float
    speed_index: int
    realizations: int
    duration: float
    transient: float
    seed: int

    @property
    def filename(self) -> str:
        name = self.policy.replace("/", "_").replace("\\", "_")     # a policy given as a folder path
        return f"{name}@{self.speed:g}.json"


@dataclass(frozen=True)
class ScenarioCell(Cell):
    """A cell in a scenario other than ``nominal`` (:mod:`halfcar_gym.evaluation.scenarios`); the
    nominal cells stay plain :class:`Cell` objects, so their files and records are those of before."""

    scenario: str = NOMINAL

    @property
    def filename(self) -> str:
        return f"{super().filename[:-len('.json')]}@{self.scenario}.json"


def make_cell(record: dict[str, Any]) -> Cell:
    """The cell of a stored ``record["cell"]`` mapping."""
    return ScenarioCell(**record) if "scenario" in record else Cell(**record)


def record_scenario(rec: dict[str, Any]) -> str:
    """The scenario of a cell record (``nominal`` when it names none)."""
    return rec["cell"].get("scenario", NOMINAL)


def cell_scenario(cell: Cell) -> str:
    """The scenario of a cell (``nominal`` for a plain :class:`Cell`)."""
    return getattr(cell, "scenario", NOMINAL)


def read_cell(path: Path) -> dict[str, Any]:
    """The record in a cell file; ValueError naming the file if it is not one."""
    try:
        rec = json.loads(path.read_text())
    except (ValueError, UnicodeDecodeError) as exc:      # JSONDecodeError is a ValueError
        raise ValueError(f"cell file {path} is not valid JSON ({exc})") from None
    if not isinstance(rec, dict) or not isinstance(rec.get("cell"), dict):
        raise ValueError(f"cell file {path} is not a cell record (no 'cell' object)")
    return rec


def load_cells(out: str | os.PathLike) -> list[dict[str, Any]]:
    """Every finished cell record under ``out`` (ValueError naming a file that is not one)."""
    return [read_cell(p) for p in sorted((Path(out) / "cells").glob("*.json"))]


CELL_COLUMNS = ("policy", "speed", "scenario", "metric", "statistic", "value", "ci95", "unit",
                "roads", "valid_roads", "diverged", "duration", "transient", "seed")


def _cell_head(rec: dict[str, Any]) -> dict[str, Any]:
    c = rec["cell"]
    return {"policy": c["policy"], "speed": c["speed"], "scenario": c.get("scenario", NOMINAL)}


def cell_rows(rec: dict[str, Any]) -> list[dict[str, Any]]:
    """The flat rows of a cell record: one per metric, its value and 95 % half-width ``ci95``.

    ``statistic`` says what ``value`` is: ``mean`` over the roads for J (Eq. 26) and the
    transient measures of a road event, ``rms`` over the roads for the eight metrics and the
    ISO 2631 weighted accelerations (in ``unit``).  ``roads`` is the cell's number of roads,
    ``valid_roads`` those in the statistics (the others ``diverged``)."""
    c = rec["cell"]
    common = {"roads": c["realizations"], "valid_roads": rec.get("realizations"), "diverged": rec.get("diverged", 0),
              "duration": c["duration"], "transient": c["transient"], "seed": c["seed"]}
    units = {**METRIC_UNITS, **COMFORT_METRIC_UNITS}
    rows = [{"metric": "J", "statistic": "mean", "value": rec["J"], "ci95": rec["J_ci95"], "unit": ""}]
    rows += [{"metric": k, "statistic": "rms", "value": v, "ci95": rec["ci95"].get(k), "unit": units.get(k, "")}
             for k, v in rec["rms"].items()]
    half = rec.get("transient_measures_ci95", {})
    rows += [{"metric": k, "statistic": "mean", "value": v, "ci95": half.get(k), "unit": ""}
             for k, v in rec.get("transient_measures", {}).items()]
    return [{**_cell_head(rec), **row, **common} for row in rows]


def flat_record(rec: dict[str, Any]) -> dict[str, Any]:
    """A cell record as one flat object (``--json``): the cell, J and every metric with its
    ``<name>_ci95``, as in :func:`cell_rows` but side by side; the per-road lists are in the cell file."""
    c = rec["cell"]
    out = {**_cell_head(rec), "roads": c["realizations"], "valid_roads": rec.get("realizations"),
           "diverged": rec.get("diverged", 0), "J": rec["J"], "J_ci95": rec["J_ci95"]}
    for row in cell_rows(rec)[1:]:
        out[row["metric"]], out[f"{row['metric']}_ci95"] = row["value"], row["ci95"]
    if "preview_distance" in rec:       # the active car's limit (halfcar_gym.evaluation.bound)
        out["preview_distance"] = rec["preview_distance"]
    return out


def write_cells_csv(out: str | os.PathLike, source: str | os.PathLike | None = None) -> Path:
    """``out/cells.csv``: the rows of :func:`cell_rows` of every readable cell in ``source/cells``
    and ``source/limits`` (the benchmark's, the bound's and the limits; ``source`` default ``out``),
    by policy, scenario and speed."""
    src = Path(out if source is None else source)
    recs = []
    for path in sorted((src / "cells").glob("*.json")) + sorted((src / "limits").glob("*.json")):
        try:
            recs.append(read_cell(path))
        except ValueError:             # named by the run that meets it; not a table row
            continue
    recs.sort(key=lambda r: (r["cell"]["policy"], r["cell"].get("scenario", NOMINAL), r["cell"]["speed"]))
    return write_csv(Path(out) / "cells.csv", [row for r in recs for row in cell_rows(r)], CELL_COLUMNS)
