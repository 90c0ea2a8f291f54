"""Benchmark every controller on identical random roads over a grid of speeds.

A *cell* is one (policy, speed, scenario) triple: :func:`halfcar_gym.evaluation.evaluate` over the
same road realisations for every policy and scenario (common random numbers; the scenarios of
:mod:`halfcar_gym.evaluation.scenarios`, ``nominal`` by default).  Each finished cell is written at
once to ``out/cells/<policy>@<speed>.json`` (``<policy>@<speed>@<scenario>.json`` for a scenario
other than ``nominal``) by an atomic rename, so an interrupted run resumes
where it stopped and never leaves a half-written file; ``out/cells.csv`` flattens them (one row per
policy, speed, scenario and metric, :func:`~halfcar_gym.evaluation.cells.cell_rows`).  The cells'
storage is :mod:`halfcar_gym.evaluation.cells`, their tables :mod:`halfcar_gym.evaluation.tables`
and figures :mod:`halfcar_gym.evaluation.plots`.  A cell on disk is reused only if it ran
the same roads and settings and, for a learned agent, the same policy files (a SHA-256 digest of
them is stored in the cell), so a retrained agent under the same name is evaluated again.  Cells
run in parallel over local processes or on a Dask cluster (``scheduler="tcp://host:port"`` or a
``distributed.Client``).
Results depend only on the seeds: the same grid gives the same numbers locally and on Dask.

A road on which the car diverged is left out of its cell's statistics and counted in the cell's
``diverged``; every table marks such a cell and says how many roads (or road pairs) it lost.

This module runs the grid: the checks of its policies and scenarios before any work, one cell
(:func:`run_cell`), the local or Dask executors (:func:`run_tasks`) and the resumable grid
(:func:`run_grid`).
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import as_completed
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from halfcar_gym import registry
from halfcar_gym.evaluation.scenarios import NOMINAL
from halfcar_gym.physics.metrics import COMFORT_METRIC_NAMES, METRIC_NAMES
from halfcar_gym.support.files import write_atomic
from halfcar_gym.support.interrupt import WorkerPool, deferred, on_interrupt

from .cells import BOUND_POLICY, Cell, ScenarioCell, cell_scenario, make_cell, read_cell, write_cells_csv

__all__ = ["check_policies", "check_scenarios", "resolve_policy", "policy_env", "policy_digest", "run_cell",
           "run_tasks", "run_grid"]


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
            rec = read_cell(path)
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
