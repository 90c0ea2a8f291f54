"""Benchmark of the vehicle family (QuarterCarMR-v0, FullCarMR-v0): policies on common random roads.

:func:`~halfcar_gym.evaluation.evaluate.evaluate_family` runs a policy on the native vector
environment of a family vehicle on the benchmark's roads
(:func:`halfcar_gym.physics.road.road_seeds`, common random numbers for every policy) and measures
J (Eq. 26 over the vehicle's metrics, :func:`halfcar_gym.physics.vehicle_simulator.metric_weights`)
on each road.  :func:`family_grid` runs policies x speeds, one cell per pair, each written
atomically to ``<out>/cells/`` as it ends, and resumes: a stored cell of the same settings is read,
not run again.  :func:`family_table` is the table of a folder's cells (J with its 95 % half-width,
the policies ordered by their mean J), which ``halfcar-gym pages`` writes into the docs from the
stored cells.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from halfcar_gym.evaluation.cells import BOUND_POLICY
from halfcar_gym.evaluation.evaluate import evaluate_family
from halfcar_gym.evaluation.scenarios import NOMINAL
from halfcar_gym.support.files import write_atomic

__all__ = ["evaluate_family", "family_grid", "family_table", "load_family_cells"]  # evaluate_family re-exported


def _cell_path(out: Path, settings: dict[str, Any]) -> Path:
    """The cell's file, named as the half car's cells are (a policy given as a folder path flattened,
    ``@<scenario>`` after the speed in a scenario other than nominal)."""
    from halfcar_gym.evaluation.cells import make_cell

    return out / "cells" / make_cell({k: v for k, v in settings.items() if k != "env_id"}).filename


def family_grid(policies: Sequence[str], speeds: Sequence[float], env_id: str, out: str | os.PathLike, *,
                realizations: int = 10, duration: float = 20.0, transient: float = 2.0, seed: int = 0,
                progress: bool = False, scenarios: Sequence[str] = (NOMINAL,)) -> list[dict[str, Any]]:
    """Every policy (registry names) at every speed in every scenario on ``env_id``; returns the
    cell records.

    The roads at a speed are drawn from its position in ``speeds`` (as the half car's benchmark
    does), the same in every scenario (:mod:`halfcar_gym.evaluation.scenarios`).  Each cell is
    written to ``<out>/cells/<policy>@<speed>[@<scenario>].json`` when it ends; a stored cell of
    the same environment, roads, scenario and record is read instead of run again."""
    from halfcar_gym import registry
    from halfcar_gym.evaluation.scenarios import check_scenario, scenario_env_kwargs

    if len(set(scenarios)) < len(scenarios) or not scenarios:
        raise ValueError(f"scenarios must name distinct scenarios, got {list(scenarios)}")
    for name in scenarios:
        check_scenario(name, env_id, {}, speeds=speeds, transient=transient, duration=duration)
    out = Path(out)
    (out / "cells").mkdir(parents=True, exist_ok=True)
    todo = [(p, i, float(v), sc) for sc in scenarios for p in policies for i, v in enumerate(speeds)]
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(todo), desc=f"benchmark {env_id.removeprefix('halfcar_gym/')}", unit="cell")
    records = []
    for name, i, v, sc in todo:
        settings = {"env_id": env_id, "policy": name, "speed": v, "speed_index": i, "realizations": int(realizations),
                    "duration": float(duration), "transient": float(transient), "seed": int(seed)}
        if sc != NOMINAL:
            settings["scenario"] = sc
        path = _cell_path(out, settings)
        rec = json.loads(path.read_text()) if path.is_file() else None
        if rec is None or rec.get("cell") != settings:
            probe = gym.make(env_id, speed=v)
            policy = registry.make(name, probe)          # the nominal controller, made for the nominal car
            probe.close()
            res = evaluate_family(policy, v, env_id, realizations=realizations, duration=duration,
                                  transient=transient, seed=seed, speed_index=i,
                                  env_kwargs=scenario_env_kwargs(sc, {}, speed=v, transient=transient))
            rec = {"cell": settings, **res}
            write_atomic(path, json.dumps(rec))
        records.append(rec)
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    return records


def load_family_cells(folder: str | os.PathLike) -> list[dict[str, Any]]:
    """The cell records stored in ``<folder>/cells``."""
    return [json.loads(p.read_text()) for p in sorted(Path(folder, "cells").glob("*.json"))]


def family_table(records: Sequence[dict[str, Any]]) -> str:
    """Markdown table of cell records: J (Eq. 26 over the vehicle's metrics) ± 95 % half-width per
    policy and speed, policies from the lowest mean J; one table per scenario (the nominal first)."""
    if not records:
        raise ValueError("family table: no cells")
    scenarios = sorted({r["cell"].get("scenario", NOMINAL) for r in records}, key=lambda s: (s != NOMINAL, s))
    if scenarios != [NOMINAL]:
        from halfcar_gym.evaluation.scenarios import scenario

        return "\n".join(f"Scenario `{s}`: {scenario(s).description}.\n\n" + _table(
            [r for r in records if r["cell"].get("scenario", NOMINAL) == s]) for s in scenarios)
    return _table(records)


def _table(records: Sequence[dict[str, Any]]) -> str:
    """The table of one scenario's cells (see :func:`family_table`)."""
    speeds = sorted({r["cell"]["speed"] for r in records})
    cells = {(r["cell"]["policy"], r["cell"]["speed"]): r for r in records}
    policies = sorted({p for p, _ in cells}, key=lambda p: np.mean([cells[p, v]["J"] for v in speeds
                                                                     if (p, v) in cells]))
    c = records[0]["cell"]
    lines = [f"`{c['env_id'].removeprefix('halfcar_gym/')}`: J (Eq. 26 over the vehicle's metrics) on "
             f"{c['realizations']} roads per speed ({c['duration']:g} s records after {c['transient']:g} s, seed "
             f"{c['seed']}, the same roads for every policy; ± 95 % half-width):", "",
             "| policy | " + " | ".join(f"J at {v:g} m/s" for v in speeds) + " |", "|---|" + "---|" * len(speeds)]
    for p in policies:
        row = [f"{cells[p, v]['J']:.3f} ± {cells[p, v]['J_ci95']:.3f}" + (" *" if cells[p, v]["diverged"] else "")
               if (p, v) in cells else "" for v in speeds]
        lines.append(f"| `{p}` | " + " | ".join(row) + " |")
    if any(r["diverged"] for r in records):
        lines += ["", "* the car diverged on some roads, left out of J"]
    if BOUND_POLICY in policies:
        lines += ["", f"`{BOUND_POLICY}`: the corners' current histories optimised with the whole road known in "
                  "advance (`halfcar-gym bound --env`), a local optimum of a non-convex problem: an upper estimate "
                  "of the clairvoyant optimum, re-measured by the environment."]
    return "\n".join(lines) + "\n"
