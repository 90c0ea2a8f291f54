"""Benchmark every controller on identical random roads over a grid of speeds.

A *cell* is one (policy, speed, scenario) triple: :func:`halfcar_gym.evaluation.evaluate` over the
same road realisations for every policy and scenario (common random numbers; the scenarios of
:mod:`halfcar_gym.evaluation.scenarios`, ``nominal`` by default).  Each finished cell is written at
once to ``out/cells/<policy>@<speed>.json`` (``<policy>@<speed>@<scenario>.json`` for a scenario
other than ``nominal``) by an atomic rename, so an interrupted run resumes
where it stopped and never leaves a half-written file; ``out/cells.csv`` flattens them (one row per
policy, speed, scenario and metric, :func:`cell_rows`).  A cell on disk is reused only if it ran
the same roads and settings and, for a learned agent, the same policy files (a SHA-256 digest of
them is stored in the cell), so a retrained agent under the same name is evaluated again.  Cells
run in parallel over local processes or on a Dask cluster (``scheduler="tcp://host:port"`` or a
``distributed.Client``).
Results depend only on the seeds: the same grid gives the same numbers locally and on Dask.

A road on which the car diverged is left out of its cell's statistics and counted in the cell's
``diverged``; every table marks such a cell and says how many roads (or road pairs) it lost.
"""

from __future__ import annotations

import json
import math
import os
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import as_completed
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from halfcar_gym import MR_ENV, registry
from halfcar_gym.evaluation.scenarios import NOMINAL
from halfcar_gym.physics.metrics import COMFORT_METRIC_NAMES, COMFORT_METRIC_UNITS, METRIC_NAMES, METRIC_UNITS
from halfcar_gym.support.files import write_atomic, write_csv
from halfcar_gym.support.interrupt import WorkerPool, deferred, on_interrupt

__all__ = ["Cell", "check_policies", "check_scenarios", "resolve_policy", "run_cell", "run_tasks", "run_grid",
           "load_cells", "write_table", "paired_table", "cell_rows", "flat_record", "write_cells_csv",
           "share_of_improvement", "share_table", "robustness_tables", "plot_robustness"]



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


def cell_scenario(cell: Cell) -> str:
    """The scenario of a cell (``nominal`` for a plain :class:`Cell`)."""
    return getattr(cell, "scenario", NOMINAL)


def policy_env(name: str) -> tuple[str, dict[str, Any]]:
    """The environment id and options policy ``name`` was made for (:mod:`halfcar_gym.registry`)."""
    s = registry.spec(name)
    return s.env_id, dict(s.env_kwargs)


def check_policies(names: Sequence[str], flag: str = "policies", *, env_id: str | None = None) -> None:
    """ValueError (one line naming ``flag``) unless every policy of ``names`` is known, has its
    modules installed (the learned agents need the ``[rl]`` extra) and, with ``env_id``, runs on
    that environment: checked before any work starts."""
    for name in names:
        if name == BOUND_POLICY:
            continue
        try:
            s = registry.spec(name)
        except ValueError as exc:
            raise ValueError(f"{flag}: {exc}") from None
        try:
            s.require()
        except registry.MissingExtraError as exc:
            raise ValueError(f"{flag}: {exc}") from None
        if env_id is not None and s.env_id != env_id:
            raise ValueError(f"{flag}: {name!r} runs on {s.env_id}, not on {env_id}")


def check_scenarios(scenarios: Sequence[str], policies: Sequence[str], speeds: Sequence[float], *,
                    transient: float, duration: float) -> None:
    """ValueError naming the scenario if a policy's environment refuses a scenario's options, or
    if a scenario's road events lie outside the record at one of ``speeds``
    (:func:`halfcar_gym.evaluation.scenarios.check_scenario`, once per distinct environment)."""
    from halfcar_gym.evaluation.scenarios import check_scenario

    envs = {json.dumps(e, sort_keys=True, default=repr): e for e in (policy_env(p) for p in policies
                                                                     if p != BOUND_POLICY)}
    for name in scenarios:
        if name != NOMINAL:
            for env_id, kw in envs.values():
                check_scenario(name, env_id, kw, speeds=speeds, transient=transient, duration=duration)


def resolve_policy(name: str) -> tuple[Any, str, dict[str, Any]]:
    """The policy object, built on its own environment, with that environment's id and options."""
    s = registry.spec(name)
    return s.make(), s.env_id, dict(s.env_kwargs)


def policy_digest(name: str) -> str | None:
    """A hash of the policy's stored files (learned policies), None for a policy without files
    and for the clairvoyant bound (its cells come from ``halfcar-gym bound``)."""
    if name == BOUND_POLICY:
        return None
    s = registry.spec(name)
    return None if s.digest is None else s.digest()


def run_cell(cell: Cell) -> dict[str, Any]:
    """Evaluate one cell; returns a JSON-ready record."""
    from halfcar_gym.envs.config import at_fixed_speed
    from halfcar_gym.evaluation.evaluate import evaluate

    if cell.policy == BOUND_POLICY:
        raise ValueError(f"no stored {BOUND_POLICY!r} cell for {cell.filename}: run `halfcar-gym bound` with the "
                         "same speeds, realizations, duration, transient and seed into the same --out first")
    from halfcar_gym.evaluation.scenarios import scenario_env_kwargs
    from halfcar_gym.physics.obstacles import make_event

    pol, env_id, kw = resolve_policy(cell.policy)
    kw = at_fixed_speed(scenario_env_kwargs(cell_scenario(cell), kw, speed=cell.speed, transient=cell.transient))
    events = tuple(map(make_event, kw.get("events", ())))
    res = evaluate(pol, cell.speed, env_id=env_id, env_kwargs=kw, realizations=cell.realizations,
                   duration=cell.duration, transient=cell.transient, seed=cell.seed,
                   speed_index=cell.speed_index, record=bool(events))
    per_road = [None if np.isnan(j) else float(j) for j in res.J_per_road]
    comfort = np.full((res.valid.size, len(COMFORT_METRIC_NAMES)), np.nan)
    comfort[res.valid] = res.comfort_mean_squares
    rec = {"cell": asdict(cell), "policy_digest": policy_digest(cell.policy), "env_id": env_id,
           "rms": res.rms, "ci95": res.ci95, "J": res.J,
           "J_ci95": res.J_ci95, "realizations": res.realizations, "diverged": res.diverged,
           "J_per_road": per_road,
           "comfort_mean_squares_per_road": {k: [None if np.isnan(x) else float(x) for x in comfort[:, q]]
                                             for q, k in enumerate(COMFORT_METRIC_NAMES)}}
    if events:
        rec["transient_measures"], rec["transient_measures_ci95"] = _event_measures(res, events, kw)
    return rec


def _event_measures(res, events, env_kwargs: dict[str, Any]) -> tuple[dict[str, float], dict[str, float]]:
    """Mean over the valid roads (and 95 % half-width) of each transient measure of
    :func:`halfcar_gym.analysis.transient.transient_measures`, from the signed metrics at the end of
    every control step of the whole drive; the event ends when the rear wheel leaves the last one."""
    from halfcar_gym.analysis.montecarlo import mean_with_ci
    from halfcar_gym.analysis.transient import TRANSIENT_MEASURES, transient_measures
    from halfcar_gym.physics.params import CONTROL_PERIOD, VehicleParams

    vehicle = env_kwargs.get("vehicle") or VehicleParams()
    dt = env_kwargs.get("control_period", CONTROL_PERIOD)
    end = (max(e.end for e in events) + vehicle.wheelbase) / res.speed
    rows = [transient_measures({k: road[:, q] for q, k in enumerate(METRIC_NAMES)}, dt, vehicle, event_end=end)
            for road in res.last]
    mean, half = {}, {}
    for k in TRANSIENT_MEASURES:
        x = np.array([r[k] for r in rows])
        x = x[np.isfinite(x)]              # a settling time is NaN where the body did not settle
        if x.size >= 2:
            m, h = mean_with_ci(x)
            mean[k], half[k] = float(m), float(h)
        else:
            mean[k], half[k] = (float(x[0]) if x.size else None), None     # JSON null: no interval
    return mean, half


def run_tasks(fn: Callable[[Any], Any], tasks: Sequence[Any], finish: Callable[[Any], None], *,
              workers: int = 2, scheduler=None) -> None:
    """``finish(fn(task))`` for every task, in the order they complete: on a Dask cluster
    (``scheduler``), over ``workers`` local processes, or in this process.

    ``finish`` runs with signals held (:func:`~halfcar_gym.support.interrupt.deferred`), so a result is
    written whole or not at all; an interruption cancels the Dask futures or terminates the
    workers at once (:class:`~halfcar_gym.support.interrupt.WorkerPool`)."""
    if scheduler is not None:
        from distributed import Client
        from distributed import as_completed as dask_completed
        client = scheduler if isinstance(scheduler, Client) else Client(scheduler)
        futures = [client.submit(fn, t, pure=False) for t in tasks]
        try:
            for fut in dask_completed(futures):
                with deferred():
                    finish(fut.result())
        except BaseException:
            client.cancel(futures)
            raise
        finally:
            if client is not scheduler:
                client.close()
    elif workers > 1 and len(tasks) > 1:
        with WorkerPool(workers) as pool:        # an exception terminates the workers at once
            for fut in as_completed([pool.submit(fn, t) for t in tasks]):
                with deferred():
                    finish(fut.result())
    else:
        for t in tasks:
            res = fn(t)
            with deferred():
                finish(res)


def run_grid(policies: Sequence[str], speeds: Sequence[float], out: str | os.PathLike, *,
             realizations: int = 10, duration: float = 20.0, transient: float = 2.0, seed: int = 0,
             workers: int = 2, scheduler=None, progress: bool = True,
             on_done: Callable[[dict[str, Any]], None] | None = None,
             scenarios: Sequence[str] = (NOMINAL,)) -> list[dict[str, Any]]:
    """Evaluate every (policy, speed, scenario) cell not yet on disk (or on disk from other roads,
    settings or policy files, or unreadable); returns all records of the grid.

    ``scenarios``: distinct names of :data:`halfcar_gym.evaluation.scenarios.SCENARIOS`; a scenario
    whose options a policy's environment refuses, or whose road events the record of a speed
    misses, is a ValueError naming it, before any cell runs.

    Speeds [m/s] lie in the environments' range and are distinct as cell files name them
    (``f"{speed:g}"``); ``workers`` >= 1.  A cell file that is not a record is named in a warning
    on stderr and evaluated again.  Then ``out/cells.csv`` holds every cell in ``out`` as flat rows
    (:func:`write_cells_csv`)."""
    from halfcar_gym.evaluation.scenarios import scenario
    from halfcar_gym.physics.params import SPEED_LIMITS, check_real

    if not scenarios:
        raise ValueError("scenarios must name at least one scenario")
    if len(set(scenarios)) < len(scenarios):
        raise ValueError(f"scenarios must be distinct, got {list(scenarios)}")
    for name in scenarios:
        scenario(name)
    if not policies:
        raise ValueError("policies must name at least one policy")
    check_policies(policies)
    if not speeds:
        raise ValueError("speeds must hold at least one speed [m/s]")
    for v in speeds:
        check_real("speeds", v, *SPEED_LIMITS)
    if isinstance(workers, bool) or int(workers) != workers or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    check_scenarios(scenarios, policies, speeds, transient=transient, duration=duration)
    grid = [Cell(p, float(v), i, int(realizations), float(duration), float(transient), int(seed))
            if sc == NOMINAL else
            ScenarioCell(p, float(v), i, int(realizations), float(duration), float(transient), int(seed), sc)
            for sc in scenarios for p in policies for i, v in enumerate(speeds)]
    files: dict[str, Cell] = {}
    for c in grid:
        if c.filename in files:
            o = files[c.filename]
            raise ValueError(f"policies and speeds must be distinct: {o.policy}@{o.speed!r} and "
                             f"{c.policy}@{c.speed!r} would share the cell file {c.filename}")
        files[c.filename] = c
    cells_dir = Path(out) / "cells"
    cells_dir.mkdir(parents=True, exist_ok=True)
    digests = {p: policy_digest(p) for p in policies}

    def finished(c: Cell) -> bool:
        path = cells_dir / c.filename
        if not path.exists():
            return False
        try:
            rec = _read_cell(path)
        except ValueError as exc:
            print(f"warning: {exc}; evaluating it again", file=sys.stderr)
            return False
        return rec.get("cell") == asdict(c) and rec.get("policy_digest") == digests[c.policy]

    todo = [c for c in grid if not finished(c)]
    bar = None
    if progress and todo:
        from tqdm import tqdm
        bar = tqdm(total=len(grid), initial=len(grid) - len(todo), unit="cell", desc="benchmark")

    def finish(rec: dict[str, Any]) -> None:
        cell = make_cell(rec["cell"])
        write_atomic(cells_dir / cell.filename, json.dumps(rec, indent=1))
        if bar is not None:
            bar.update(1)
        if on_done is not None:
            on_done(rec)

    def saved() -> str:
        return (f"{sum(finished(c) for c in grid)} of {len(grid)} cells saved in {out}; "
                "run the same command again to resume")

    with on_interrupt(saved):          # SIGINT / SIGTERM: finished cells stay, running ones are dropped
        run_tasks(run_cell, todo, finish, workers=workers, scheduler=scheduler)
    if bar is not None:
        bar.close()
    write_cells_csv(out)
    return [json.loads((cells_dir / c.filename).read_text()) for c in grid]


def _read_cell(path: Path) -> dict[str, Any]:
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
    return [_read_cell(p) for p in sorted((Path(out) / "cells").glob("*.json"))]


#: The columns of ``cells.csv`` (:func:`cell_rows`).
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
            recs.append(_read_cell(path))
        except ValueError:             # named by the run that meets it; not a table row
            continue
    recs.sort(key=lambda r: (r["cell"]["policy"], r["cell"].get("scenario", NOMINAL), r["cell"]["speed"]))
    return write_csv(Path(out) / "cells.csv", [row for r in recs for row in cell_rows(r)], CELL_COLUMNS)


DIVERGED_MARK = "†"      # marks a cell that lost roads in the Markdown tables


def _lost_roads(rec: dict[str, Any]) -> str | None:
    """The footnote of a cell in which the car diverged on some roads, else None."""
    if not rec.get("diverged"):
        return None
    c = rec["cell"]
    return (f"{DIVERGED_MARK} `{c['policy']}` at {c['speed']:g} m/s: the car diverged on {rec['diverged']} of "
            f"{c['realizations']} roads; its J and rms are over the other {rec['realizations']} only "
            "(the milder roads), not over the roads of the other cells")


def write_table(records: Sequence[dict[str, Any]], out: str | os.PathLike) -> tuple[Path, Path]:
    """``benchmark.csv`` and ``benchmark.md``: J and every rms with 95 % half-widths.

    Both give each cell's roads and how many of them diverged (left out of its statistics); in
    the Markdown table such a cell's J carries :data:`DIVERGED_MARK` and a line under the table."""
    out = Path(out)
    names = METRIC_NAMES + COMFORT_METRIC_NAMES
    cols = ["J", *names]
    rows = sorted(records, key=lambda r: (r["cell"]["speed"], r["J"]))
    header = ["policy", "speed", "roads", "diverged", *[f"{c}{x}" for c in cols for x in ("", "_ci95")]]
    csv_rows = []
    md = ["| speed [m/s] | policy | J | " + " | ".join(names) + " |",
          "|---|---|---|" + "---|" * len(names)]
    notes = []
    for r in rows:
        # cells written before the comfort metrics existed have none: left blank
        vals = [(r["J"], r["J_ci95"])] + [(r["rms"].get(k), r["ci95"].get(k)) for k in names]
        texts = [x for v, h in vals for x in (("", "") if v is None else (f"{v:.6g}", f"{h:.3g}"))]
        csv_rows.append(dict(zip(header, [r["cell"]["policy"], f"{r['cell']['speed']:g}", r["cell"]["realizations"],
                                          r.get("diverged", 0), *texts])))
        texts = ["" if v is None else f"{v:.4g} ± {h:.2g}" for v, h in vals]
        note = _lost_roads(r)
        if note is not None:
            texts[0] += f" {DIVERGED_MARK}"
            notes.append(note)
        md.append(f"| {r['cell']['speed']:g} | {r['cell']['policy']} | " + " | ".join(texts) + " |")
    if notes:
        md += ["", *notes]
    return (write_csv(out / "benchmark.csv", csv_rows, header),
            _write_text(out / "benchmark.md", "\n".join(md) + "\n"))


def _per_road(rec: dict[str, Any]) -> np.ndarray:
    """(R,) J of a cell on each road, NaN where the car diverged."""
    if "J_per_road" not in rec:
        c = rec["cell"]
        raise ValueError(f"cell {c['policy']}@{c['speed']:g} has no per-road J (written by an older "
                         "version); delete it from cells/ to recompute")
    return np.array([np.nan if j is None else j for j in rec["J_per_road"]], dtype=float)


def _paired(recs: Sequence[dict[str, Any]], ignore: tuple[str, ...] = ("policy",),
            per_road: Callable[[dict[str, Any]], np.ndarray] | None = None) -> tuple[list[np.ndarray], np.ndarray]:
    """The per-road J (or ``per_road(record)``) of cells that ran the same roads and settings (but
    for the ``ignore`` keys of their cells), and the mask of the roads on which every one of them
    ran to the end (ValueError if the cells' roads differ)."""
    first = {k: x for k, x in recs[0]["cell"].items() if k not in ignore}
    for r in recs[1:]:
        if {k: x for k, x in r["cell"].items() if k not in ignore} != first:
            c = r["cell"]
            raise ValueError(f"cells {recs[0]['cell']['policy']}@{c['speed']:g} and {c['policy']}@{c['speed']:g} "
                             "ran on different roads or settings")
    js = [(per_road or _per_road)(r) for r in recs]
    return js, np.logical_and.reduce([np.isfinite(j) for j in js])


def _write_text(path: Path, text: str) -> Path:
    return write_atomic(path, text)


def paired_table(records: Sequence[dict[str, Any]], reference: str, out: str | os.PathLike) -> Path:
    """``paired.md``: every policy against ``reference`` on the same roads.

    The table gives ``J_policy / J_reference - 1`` in %, J being the mean over the roads on
    which both cars ran to the end (the benchmark table's J, an estimate of the stationary
    index of Eq. 26), with the 95 % half-width of :func:`~halfcar_gym.analysis.montecarlo.ratio_with_ci`.
    Common random numbers make it far narrower than either J's interval.
    """
    from halfcar_gym.analysis.montecarlo import ratio_with_ci

    cells = {(r["cell"]["policy"], r["cell"]["speed"]): r for r in records}
    speeds = sorted({r["cell"]["speed"] for r in records})
    policies = sorted({r["cell"]["policy"] for r in records} - {reference},
                      key=lambda p: np.mean([cells[p, v]["J"] for v in speeds if (p, v) in cells]))
    if not any(p == reference for p, _ in cells):
        raise ValueError(f"reference {reference!r} is not among the benchmarked policies")

    lines = [f"J ratio to `{reference}` minus 1 (J over the same roads; ± 95 % half-width)", "",
             "| policy | " + " | ".join(f"{v:g} m/s" for v in speeds) + " |",
             "|---|" + "---|" * len(speeds)]
    notes = []
    for p in policies:
        row = []
        for v in speeds:
            a, b = cells.get((p, v)), cells.get((reference, v))
            if a is None or b is None:
                row.append("")
                continue
            (ja, jb), both = _paired([a, b])
            kept, dropped = int(both.sum()), int(both.size - both.sum())
            if kept < 2:
                row.append(f"– {DIVERGED_MARK}")
                notes.append(f"{DIVERGED_MARK} `{p}` at {v:g} m/s: only {kept} of {both.size} road pairs ran to "
                             "the end in both cars, too few for a ratio with an interval")
                continue
            ratio, h = ratio_with_ci(ja[both], jb[both])
            text = f"{100 * (ratio - 1):+.2f} ± {100 * h:.2f} %"
            if dropped:
                text += f" {DIVERGED_MARK}"
                notes.append(f"{DIVERGED_MARK} `{p}` at {v:g} m/s: {dropped} of {both.size} road pairs dropped "
                             f"(a car diverged); the ratio is over the other {kept} pairs")
            row.append(text)
        lines.append(f"| `{p}` | " + " | ".join(row) + " |")
    if notes:
        lines += ["", *notes]
    return _write_text(Path(out) / "paired.md", "\n".join(lines) + "\n")


SHARE_REFERENCE = "el-optimal"     # the best constant currents: 0 % of the attainable improvement
BOUND_POLICY = "clairvoyant"       # halfcar_gym.evaluation.bound: 100 %


def share_of_improvement(records: Sequence[dict[str, Any]], *, reference: str = SHARE_REFERENCE,
                         bound: str = BOUND_POLICY) -> list[dict[str, Any]]:
    """Each policy's share of the attainable improvement, road by road paired, per speed.

    ``share = (J_ref - J) / (J_ref - J_bound)`` with J the mean over the roads on which the
    policy, the reference (the best constant currents) and the clairvoyant bound all ran to the
    end: 0 for the reference, 1 for the bound (an upper estimate of the optimum, so the share of
    the true attainable improvement is at most this).  The 95 % half-width is the delta method's
    of :func:`~halfcar_gym.analysis.montecarlo.ratio_with_ci` on the paired differences.  Records with the
    MR car only (the active car's J is not bounded by the MR optimum).  Returns one row per
    (policy, speed): ``policy``, ``speed``, ``share``, ``share_ci95``, ``J``, ``roads``, ``dropped``.
    """
    from halfcar_gym.analysis.montecarlo import ratio_with_ci

    cells = {(r["cell"]["policy"], r["cell"]["speed"]): r for r in records}
    rows = []
    for (p, v), rec in sorted(cells.items(), key=lambda kv: (kv[0][1], kv[1]["J"])):
        ref, low = cells.get((reference, v)), cells.get((bound, v))
        if ref is None or low is None or rec.get("env_id", MR_ENV) != MR_ENV:
            continue
        (j, jr, jb), ok = _paired([rec, ref, low])
        kept = int(ok.sum())
        share, half = (ratio_with_ci(jr[ok] - j[ok], jr[ok] - jb[ok]) if kept >= 2 else (math.nan, math.nan))
        rows.append({"policy": p, "speed": v, "share": share, "share_ci95": half, "J": float(j[ok].mean()),
                     "roads": kept, "dropped": int(ok.size - kept)})
    return rows


def bound_cells(out: str | os.PathLike, records: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The clairvoyant cells (``halfcar-gym bound``) in ``out/cells`` that ran the same roads and
    settings as some cell of ``records``."""
    settings = [{k: x for k, x in r["cell"].items() if k != "policy"} for r in records
                if "scenario" not in r["cell"]]       # the bound runs on the nominal roads only
    found = []
    for s in {json.dumps(x, sort_keys=True): x for x in settings}.values():
        path = Path(out) / "cells" / Cell(BOUND_POLICY, **s).filename
        if path.exists():
            rec = _read_cell(path)
            if {k: x for k, x in rec["cell"].items() if k != "policy"} == s:
                found.append(rec)
    return found


def share_table(records: Sequence[dict[str, Any]], out: str | os.PathLike, **kw) -> tuple[Path, Path]:
    """``share.md`` (policies x speeds, in %) and ``share.csv`` (one row per policy and speed) of
    :func:`share_of_improvement`."""
    rows = share_of_improvement(records, **kw)
    if not rows:
        raise ValueError(f"share of improvement needs cells of {kw.get('reference', SHARE_REFERENCE)!r} and "
                         f"{kw.get('bound', BOUND_POLICY)!r} at a common speed")
    speeds = sorted({r["speed"] for r in rows})
    by = {(r["policy"], r["speed"]): r for r in rows}
    policies = sorted({r["policy"] for r in rows}, key=lambda p: -np.nanmean([by[p, v]["share"] for v in speeds
                                                                              if (p, v) in by]))
    md = [f"Share of the attainable improvement, (J_ref - J) / (J_ref - J_bound) in %, with J_ref the "
          f"best constant currents (`{kw.get('reference', SHARE_REFERENCE)}`) and J_bound the clairvoyant "
          f"optimum (`{kw.get('bound', BOUND_POLICY)}`, an upper estimate), on the same roads; ± 95 % half-width",
          "", "| policy | " + " | ".join(f"{v:g} m/s" for v in speeds) + " |", "|---|" + "---|" * len(speeds)]
    notes = []
    for p in policies:
        cols = []
        for v in speeds:
            r = by.get((p, v))
            if r is None:
                cols.append("")
                continue
            text = "–" if math.isnan(r["share"]) else f"{100 * r['share']:.1f} ± {100 * r['share_ci95']:.1f}"
            if r["dropped"]:
                text += f" {DIVERGED_MARK}"
                notes.append(f"{DIVERGED_MARK} `{p}` at {v:g} m/s: {r['dropped']} roads dropped (a car diverged); "
                             f"the share is over the other {r['roads']}")
            cols.append(text)
        md.append(f"| `{p}` | " + " | ".join(cols) + " |")
    if notes:
        md += ["", *notes]
    csv = [{"policy": r["policy"], "speed": f"{r['speed']:g}", "share": f"{r['share']:.6g}",
            "share_ci95": f"{r['share_ci95']:.3g}", "J": f"{r['J']:.6g}", "roads": r["roads"],
            "dropped": r["dropped"]} for r in rows]
    out = Path(out)
    return (_write_text(out / "share.md", "\n".join(md) + "\n"),
            write_csv(out / "share.csv", csv, ["policy", "speed", "share", "share_ci95", "J", "roads", "dropped"]))


def plot_grid(records: Sequence[dict[str, Any]], out: str | os.PathLike, *,
              bounds: Sequence[dict[str, Any]] = ()) -> list[Path]:
    """PNG figures of J and of every metric against speed, one line per policy, 95 % bands;
    ``bounds`` (clairvoyant cells, :func:`bound_cells`) shade the region of J below the bound."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from halfcar_gym.physics.metrics import COMFORT_METRIC_UNITS, METRIC_UNITS

    out = Path(out)
    by_policy: dict[str, list[dict[str, Any]]] = {}
    for r in records:
        by_policy.setdefault(r["cell"]["policy"], []).append(r)
    paths = []
    for key, unit in [("J", "-"), *METRIC_UNITS.items(), *COMFORT_METRIC_UNITS.items()]:
        if key != "J" and not any(key in r["rms"] for r in records):
            continue                    # comfort metrics of cells written before they existed
        fig, ax = plt.subplots(figsize=(6.4, 4.2))
        colors = plt.get_cmap("tab20").colors
        for k, (name, recs) in enumerate(sorted(by_policy.items())):
            recs = sorted((r for r in recs if key == "J" or key in r["rms"]), key=lambda r: r["cell"]["speed"])
            v = np.array([r["cell"]["speed"] for r in recs])
            y = np.array([r["J"] if key == "J" else r["rms"][key] for r in recs])
            h = np.array([r["J_ci95"] if key == "J" else r["ci95"][key] for r in recs])
            line, = ax.plot(v, y, marker="os^Dv"[k % 5], ms=3, ls=("-", "--", "-.")[k % 3],
                            color=colors[(2 * k) % 20 + (k // 10) % 2], label=name)
            ax.fill_between(v, y - h, y + h, color=line.get_color(), alpha=0.2, lw=0)
        if key == "J" and bounds:
            b = sorted(bounds, key=lambda r: r["cell"]["speed"])
            v = np.array([r["cell"]["speed"] for r in b])
            y, h = np.array([r["J"] for r in b]), np.array([r["J_ci95"] for r in b])
            ax.fill_between(v, 0.0, y, color="0.85", lw=0, label="below the clairvoyant bound")
            ax.fill_between(v, y - h, y + h, color="0.55", alpha=0.5, lw=0)
            ax.plot(v, y, color="k", lw=1.2, label=f"{BOUND_POLICY} (upper estimate of the optimum)")
            ax.set_ylim(bottom=0.0)
        ax.set_xlabel("speed V [m/s]")
        ax.set_ylabel("J (Eq. 26) [-]" if key == "J" else f"rms {key} [{unit}]")
        ax.set_title("Performance index J" if key == "J" else f"rms {key}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
        fig.tight_layout()
        path = out / f"benchmark_{key}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths


# ---------------------------------------------------------------- robustness over scenarios
ROBUSTNESS_METRICS = ("J", "heave_acc_wk")     # what the robustness tables and figure compare


def _scenario_of(rec: dict[str, Any]) -> str:
    return rec["cell"].get("scenario", NOMINAL)


def _comfort_per_road(key: str) -> Callable[[dict[str, Any]], np.ndarray]:
    def per_road(rec: dict[str, Any]) -> np.ndarray:
        c = rec["cell"]
        vals = rec.get("comfort_mean_squares_per_road", {}).get(key)
        if vals is None:
            raise ValueError(f"cell {c['policy']}@{c['speed']:g} has no per-road {key} (written by an older "
                             "version); delete it from cells/ to recompute")
        return np.array([np.nan if x is None else x for x in vals], dtype=float)
    return per_road


def _paired_change(rec: dict[str, Any], ref: dict[str, Any], key: str) -> tuple[float, float, int]:
    """``key``'s relative change of ``rec`` against ``ref`` (the same policy, speed and roads in
    another scenario), its 95 % half-width and the number of road pairs dropped.

    J: ratio of the mean per-road J minus 1 (:func:`~halfcar_gym.analysis.montecarlo.ratio_with_ci`);
    an rms: square root of the ratio of the mean per-road mean squares minus 1, the half-width
    carried by the delta method (``h / (2 sqrt(q))``).  NaN where fewer than 2 pairs ran to the end.
    """
    from halfcar_gym.analysis.montecarlo import ratio_with_ci

    (a, b), both = _paired([rec, ref], ignore=("scenario",),
                           per_road=None if key == "J" else _comfort_per_road(key))
    dropped = int(both.size - both.sum())
    if both.sum() < 2:
        return math.nan, math.nan, dropped
    q, h = ratio_with_ci(a[both], b[both])
    if key == "J":
        return q - 1.0, h, dropped
    return math.sqrt(q) - 1.0, h / (2.0 * math.sqrt(q)), dropped


def robustness_tables(records: Sequence[dict[str, Any]], out: str | os.PathLike) -> tuple[Path, Path, Path | None]:
    """``robustness.md`` / ``robustness.csv``: J and the rms of heave_acc_wk of every policy in every
    scenario and speed (± 95 % half-widths) and each one's paired change against the policy's own
    ``nominal`` cell on the same roads (± 95 % half-width); ``robustness_transient.md`` (None if no
    scenario has road events): the transient measures over the events, mean over the roads."""
    from halfcar_gym.analysis.transient import TRANSIENT_MEASURES

    cells = {(r["cell"]["policy"], r["cell"]["speed"], _scenario_of(r)): r for r in records}
    speeds = sorted({k[1] for k in cells})
    scen = sorted({k[2] for k in cells}, key=lambda n: (n != NOMINAL, n))
    policies = sorted({k[0] for k in cells})
    md = ["J of Eq. (26) and rms heave_acc_wk [m/s^2] (ISO 2631-1 Wk) per policy and scenario (± 95 % "
          "half-width), and in brackets the paired change against the same policy's `nominal` cell on the same "
          "roads, in % (± 95 % half-width)", ""]
    header = ["scenario", "policy", "speed", "roads", "diverged",
              *[f"{k}{x}" for k in ROBUSTNESS_METRICS for x in ("", "_ci95", "_change", "_change_ci95")]]
    csv = []
    notes = []
    for v in speeds:
        md += [f"### {v:g} m/s", "", "| policy | " + " | ".join(f"{s} J | {s} heave_acc_wk" for s in scen) + " |",
               "|---|" + "---|---|" * len(scen)]
        for p in policies:
            row = []
            for sc in scen:
                r, ref = cells.get((p, v, sc)), cells.get((p, v, NOMINAL))
                if r is None:
                    row += ["", ""]
                    continue
                vals = []
                for key in ROBUSTNESS_METRICS:
                    val = r["J"] if key == "J" else r["rms"].get(key, math.nan)
                    half = r["J_ci95"] if key == "J" else r["ci95"].get(key, math.nan)
                    text = f"{val:.4g} ± {half:.2g}"
                    ch = hc = math.nan
                    if sc != NOMINAL and ref is not None:
                        ch, hc, dropped = _paired_change(r, ref, key)
                        text += f" ({100 * ch:+.1f} ± {100 * hc:.1f} %)" if math.isfinite(ch) else " (–)"
                        if dropped:
                            text += f" {DIVERGED_MARK}"
                            notes.append(f"{DIVERGED_MARK} `{p}` at {v:g} m/s in {sc}: {dropped} road pairs dropped "
                                         "(a car diverged); the change is over the other pairs")
                    row.append(text)
                    vals += [f"{val:.6g}", f"{half:.3g}", f"{ch:.6g}", f"{hc:.3g}"]
                csv.append(dict(zip(header, [sc, p, f"{v:g}", r["cell"]["realizations"], r.get("diverged", 0), *vals])))
            md.append(f"| `{p}` | " + " | ".join(row) + " |")
        md.append("")
    if notes:
        md += sorted(set(notes))
    out = Path(out)
    paths = (_write_text(out / "robustness.md", "\n".join(md).rstrip() + "\n"),
             write_csv(out / "robustness.csv", csv, header))
    events = [r for r in records if "transient_measures" in r]
    if not events:
        return (*paths, None)
    measures = [k for k in TRANSIENT_MEASURES if k != "settling_time"]
    tm = ["Transient measures (analysis/transient.py) of the drives with road events, mean over the roads "
          "(± 95 % half-width), over the whole drive: the random road under the event counts too (the peaks "
          "and lift-off times of the same policy's `nominal` cells are those of the road alone).  The settling "
          "time is left out: on top of the random road the body never stays below 5 % of the peak.", ""]
    for sc in sorted({_scenario_of(r) for r in events}):
        for v in speeds:
            rows = sorted((r for r in events if _scenario_of(r) == sc and r["cell"]["speed"] == v),
                          key=lambda r: r["cell"]["policy"])
            if not rows:
                continue
            tm += [f"### {sc}, {v:g} m/s", "", "| policy | " + " | ".join(measures) + " |",
                   "|---|" + "---|" * len(measures)]
            for r in rows:
                m, h = r["transient_measures"], r["transient_measures_ci95"]
                tm.append(f"| `{r['cell']['policy']}` | " + " | ".join(
                    "–" if m[k] is None else (f"{m[k]:.4g}" + ("" if h[k] is None else f" ± {h[k]:.2g}"))
                    for k in measures) + " |")
            tm.append("")
    return (*paths, _write_text(out / "robustness_transient.md", "\n".join(tm).rstrip() + "\n"))


def plot_robustness(records: Sequence[dict[str, Any]], out: str | os.PathLike) -> Path:
    """``robustness.png``: bars of J and of the rms heave_acc_wk per policy (groups) and scenario
    (colours), one row of panels per speed, 95 % intervals as error bars."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cells = {(r["cell"]["policy"], r["cell"]["speed"], _scenario_of(r)): r for r in records}
    speeds = sorted({k[1] for k in cells})
    scen = sorted({k[2] for k in cells}, key=lambda n: (n != NOMINAL, n))
    policies = sorted({k[0] for k in cells})
    fig, axes = plt.subplots(len(speeds), 2, figsize=(11.0, 3.2 * len(speeds)), squeeze=False)
    width = 0.8 / len(scen)
    colors = plt.get_cmap("tab10").colors
    for i, v in enumerate(speeds):
        for j, key in enumerate(ROBUSTNESS_METRICS):
            ax = axes[i, j]
            for k, sc in enumerate(scen):
                x, y, h = [], [], []
                for n, p in enumerate(policies):
                    r = cells.get((p, v, sc))
                    if r is None:
                        continue
                    x.append(n + (k - (len(scen) - 1) / 2) * width)
                    y.append(r["J"] if key == "J" else r["rms"].get(key, math.nan))
                    h.append(r["J_ci95"] if key == "J" else r["ci95"].get(key, math.nan))
                ax.bar(x, y, width, yerr=h, color=colors[k % 10], label=sc, capsize=1.5)
            ax.set_xticks(range(len(policies)), policies, rotation=30, ha="right", fontsize=7)
            ax.set_ylabel("J (Eq. 26) [-]" if key == "J" else "rms heave_acc_wk [m/s^2]")
            ax.set_title(f"{'J' if key == 'J' else 'Wk-weighted heave acceleration'} at {v:g} m/s", fontsize=9)
            ax.grid(axis="y", alpha=0.3)
            if i == 0 and j == 0:
                ax.legend(fontsize=7)
    fig.tight_layout()
    path = Path(out) / "robustness.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
