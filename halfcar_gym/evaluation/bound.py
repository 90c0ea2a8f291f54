"""The clairvoyant bound: how low the benchmark's J can go for the MR semi-active car on a road.

For every benchmark road (the seeds, speed grid, transient and duration of
:mod:`halfcar_gym.evaluation.benchmark`) the two current histories (one per corner on the quarter
and the full car, ``env_id``: the roads of :mod:`halfcar_gym.evaluation.family`), one value per
control period in [0, I_max], that minimise J of Eq. (26) over the recorded window with the whole
road known in advance, on the nonlinear model (RK4 sub-steps, modified Bouc-Wen dampers of Eqs. 8-13).  The
gradient comes from the discrete adjoint of :mod:`halfcar_gym.analysis.sensitivity`; scipy's L-BFGS-B
works on the box.  The problem is not convex: the result is a local optimum, an *upper estimate*
of the true clairvoyant optimum (no policy on that road can beat the true optimum, but one may
beat this estimate).  It starts from the current histories of given policies on the same road
(so it is never worse than they are), by default from the best policy's (``mpc-preview``) and
skyhook-continuous's, and stops when J falls by less than a relative :data:`FTOL` per iteration.  Every
optimum is re-simulated by the environment exactly as :func:`halfcar_gym.evaluation.evaluate`
measures a policy; that J is the one reported.

The active car's counterpart, :func:`lq_preview_limit`, is the LQ design with full state and a
preview so long that J no longer falls, evaluated by the stationary analysis of
:mod:`halfcar_gym.control.hinf`.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from scipy.optimize import minimize
from threadpoolctl import threadpool_limits

from halfcar_gym import ACTIVE_ENV, MR_ENV
from halfcar_gym.analysis.sensitivity import RoadProblem
from halfcar_gym.envs.config import at_fixed_speed
from halfcar_gym.envs.family import family_env_config
from halfcar_gym.evaluation.benchmark import check_policies, resolve_policy, run_tasks
from halfcar_gym.evaluation.cells import Cell, write_cells_csv
from halfcar_gym.evaluation.evaluate import EvalResult, evaluate, evaluate_family, road_seeds
from halfcar_gym.physics import vehicles
from halfcar_gym.physics.metrics import METRIC_NAMES
from halfcar_gym.physics.params import CONTROL_PERIOD, MRDamperParams
from halfcar_gym.support.files import write_atomic, write_csv
from halfcar_gym.support.interrupt import on_interrupt

__all__ = ["POLICY", "ACTIVE_POLICY", "DEFAULT_STARTS", "FTOL", "road_problem", "policy_currents",
           "resimulate", "optimise_currents", "run_bound", "lq_preview_limit"]

POLICY = "clairvoyant"
ACTIVE_POLICY = "lq-preview-limit"
#: Policies whose current histories start the optimiser by default: the best policy of the
#: benchmark and skyhook-continuous, whose optimum is the lower one on some roads.  From them, 50
#: L-BFGS-B iterations each reach the J that four starts (skyhook-continuous and constant 0, 0.75
#: and 1.5 A) and 1500 iterations reach, within 0.1 % on every road measured.
DEFAULT_STARTS = ("mpc-preview", "skyhook-continuous")
#: L-BFGS-B iterations from each start before the best one continues
PROBE_ITER = 50
#: L-BFGS-B stops when J falls by less than this share of itself in an iteration (scipy's ``ftol``)
FTOL = 1e-7

_CURRENT_MAX = MRDamperParams().current_max


def _steps(duration: float, transient: float, period: float = CONTROL_PERIOD) -> tuple[int, int]:
    """(transient, recorded) control periods, rounded as evaluate() rounds them."""
    return int(round(transient / period)), int(round(duration / period))


def road_problem(speed: float, road_seed: int, n_steps: int, n_transient: int,
                 env_id: str = MR_ENV) -> RoadProblem:
    """The road met by the MR environment ``env_id`` (default options) reset with ``road_seed``, as a
    RoadProblem of its vehicle.

    The car is driven at constant currents while the profile grid under its front wheels is
    recorded from the simulator's buffer, with the stretch behind it that the rear wheels read.
    """
    env = gym.make_vec(env_id, num_envs=1, vectorization_mode="vector_entry_point",
                       max_episode_steps=n_steps + 1, speed=float(speed))
    try:
        env.reset(seed=[int(road_seed)])
        fam = family_env_config(env)
        if fam is not None:
            return _vehicle_road_problem(env, fam, n_steps, n_transient)
        batch = env.unwrapped.batch
        road, i0, lag = batch.road_buffer()
        nl = int(math.floor(lag[0]))
        x0 = batch.state[0].copy()
        pieces = [road[0, i0 - nl - 1: i0].copy()]
        sub = batch.substeps
        act = np.zeros((1, 2))
        for _ in range(n_steps):
            env.step(act)
            road, i1, _ = batch.road_buffer()
            pieces.append(road[0, i1 - sub: i1].copy())
        pieces.append(road[0, i1: i1 + 1].copy())
        return RoadProblem.half_car(road=np.concatenate(pieces), i0=nl + 1, lag=float(lag[0]), x0=x0,
                                    n_steps=n_steps, n_transient=n_transient, substeps=sub, dt=batch.dt)
    finally:
        env.close()


def _vehicle_road_problem(env, cfg, n_steps: int, n_transient: int) -> RoadProblem:
    """The road of a reset family vector env (one car) as a RoadProblem (see road_problem)."""
    batch = env.unwrapped.batch
    road, i0 = batch.road_buffer()
    lag = vehicles.lags(cfg.vehicle, float(batch.speeds[0]), batch.dt)
    nl = int(math.floor(float(lag.max())))
    x0 = batch.state[0].copy()
    pieces = [road[0, :, i0 - nl - 1: i0].copy()]
    sub = batch.substeps
    act = np.zeros((1, len(cfg.vehicle.corners)))
    for _ in range(n_steps):
        env.step(act)
        road, i1 = batch.road_buffer()
        pieces.append(road[0, :, i1 - sub: i1].copy())
    pieces.append(road[0, :, i1: i1 + 1].copy())
    return RoadProblem(vehicle=cfg.vehicle, road=np.concatenate(pieces, axis=1), i0=nl + 1, lag=lag, x0=x0,
                              n_steps=n_steps, n_transient=n_transient, substeps=sub, dt=batch.dt,
                              weights=tuple(cfg.weights))


class _Recorder:
    """A policy that passes another one's actions through and keeps them (T, N, 2)."""

    def __init__(self, policy):
        self.policy = policy
        self.actions: list[np.ndarray] = []

    def reset(self):
        self.actions.clear()
        if hasattr(self.policy, "reset"):
            self.policy.reset()

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        act, state = self.policy.predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)
        self.actions.append(np.asarray(act, dtype=np.float64).copy())
        return act, state


class _Replay:
    """A policy that plays given current histories (T, N, C) [A] as normalised actions."""

    def __init__(self, currents: np.ndarray, current_max=_CURRENT_MAX):
        half = 0.5 * np.asarray(current_max, dtype=np.float64)
        self.actions = np.asarray(currents, dtype=np.float64) / half - 1.0
        self.t = 0

    def reset(self):
        self.t = 0

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        act = self.actions[self.t]
        self.t += 1
        return act, state


def _current_max(env_id: str) -> np.ndarray:
    """Each corner's largest current [A] in the MR environment ``env_id`` (default options)."""
    if env_id == MR_ENV:
        return np.full(2, _CURRENT_MAX)
    env = gym.make(env_id)
    try:
        return np.array([c.damper.current_max for c in family_env_config(env).vehicle.corners])
    finally:
        env.close()


def policy_currents(name: str, speed: float, *, speed_index: int, realizations: int, duration: float,
                    transient: float, seed: int, env_id: str = MR_ENV) -> tuple[np.ndarray, np.ndarray]:
    """Current histories (R, T, C) [A] of policy ``name`` on the benchmark's roads and its J per road.

    The policy runs through :func:`~halfcar_gym.evaluation.evaluate` (the family's
    :func:`~halfcar_gym.evaluation.evaluate.evaluate_family`) on its own environment, as in its
    benchmark cell; the currents are its actions mapped as the MR environment maps them.
    """
    if env_id == MR_ENV:
        check_policies([name], "start_from", env_id=MR_ENV)
        pol, pol_env, kw = resolve_policy(name)
        rec = _Recorder(pol)
        j_road = evaluate(rec, speed, env_id=pol_env, env_kwargs=at_fixed_speed(kw), realizations=realizations,
                          duration=duration, transient=transient, seed=seed, speed_index=speed_index).J_per_road
    else:
        from halfcar_gym import registry

        probe = gym.make(env_id, speed=float(speed))
        rec = _Recorder(registry.make(name, probe))
        probe.close()
        j_road = np.array(evaluate_family(rec, speed, env_id, realizations=realizations, duration=duration,
                                          transient=transient, seed=seed, speed_index=speed_index)["J_per_road"])
    half = 0.5 * _current_max(env_id)
    act = np.clip(np.stack(rec.actions), -1.0, 1.0)
    return np.transpose(half + half * act, (1, 0, 2)), j_road


def resimulate(currents: np.ndarray, speed: float, *, speed_index: int, duration: float, transient: float,
               seed: int, env_id: str = MR_ENV) -> EvalResult | dict[str, Any]:
    """Play current histories (R, T, C) [A] on the first R benchmark roads of the speed in the MR
    environment ``env_id`` and measure them exactly as the benchmark measures a policy (an
    EvalResult for the half car, :func:`~halfcar_gym.evaluation.evaluate.evaluate_family`'s record
    for the family)."""
    currents = np.asarray(currents, dtype=np.float64)
    replay = _Replay(np.transpose(currents, (1, 0, 2)), _current_max(env_id))
    if env_id != MR_ENV:
        return evaluate_family(replay, speed, env_id, realizations=currents.shape[0], duration=duration,
                               transient=transient, seed=seed, speed_index=speed_index)
    return evaluate(replay, speed, env_id=MR_ENV, realizations=currents.shape[0],
                    duration=duration, transient=transient, seed=seed, speed_index=speed_index)


def optimise_currents(problem: RoadProblem, starts: dict[str, np.ndarray], *, max_iter: int = 1500,
                      probe_iter: int = PROBE_ITER, tol: float = FTOL) -> dict[str, Any]:
    """Minimise the smoothed J over the box [0, I_max] from several starting histories (T, 2) [A].

    Each start gets ``probe_iter`` L-BFGS-B iterations (a single start: ``max_iter``); the best
    then continues up to ``max_iter`` in all, until J falls by less than ``tol`` of itself in an
    iteration.  Returns the best currents, their smoothed and exact J, the J of every
    start (exact model) and of every probe, the iterations and function evaluations.
    """
    cmax = np.asarray(problem.current_max, dtype=np.float64)
    nc = cmax.size
    bounds = [(0.0, float(cmax[k % nc])) for k in range(nc * problem.n_steps)]

    def fun(u):
        j, g = problem.J_and_gradient(u)
        if not math.isfinite(j):
            return 1e30, np.zeros_like(u)
        return j, g.ravel()

    def run(u0, iters):
        # one BLAS thread: on vectors of a few thousand entries more threads only add CPU time (x2 measured)
        with threadpool_limits(limits=1, user_api="blas"):
            return minimize(fun, u0, jac=True, method="L-BFGS-B", bounds=bounds,
                            options={"maxiter": iters, "ftol": tol, "gtol": 1e-12, "maxcor": 20})

    probe_iter = max_iter if len(starts) == 1 else min(probe_iter, max_iter)
    start_J = {name: problem.J(u, smooth=False) for name, u in starts.items()}
    probes = {}
    n_fev = 0
    for name, u in starts.items():
        r = run(np.clip(np.asarray(u, dtype=np.float64), 0.0, cmax).ravel(), probe_iter)
        probes[name] = r
        n_fev += r.nfev
    best = min(probes, key=lambda k: probes[k].fun)
    r = probes[best]
    n_it = sum(p.nit for p in probes.values())
    if max_iter > probe_iter and r.nit >= probe_iter:
        r2 = run(r.x, max_iter - probe_iter)
        n_fev += r2.nfev
        n_it += r2.nit
        if r2.fun <= r.fun:
            r = r2
    u = r.x.reshape(problem.n_steps, nc)
    # never worse than the best start on the exact model
    j_exact = problem.J(u, smooth=False)
    first = min(start_J, key=start_J.get)
    if not j_exact <= start_J[first]:
        u, j_exact = np.clip(np.asarray(starts[first], dtype=np.float64), 0.0, cmax), start_J[first]
    return {"currents": u, "J_smoothed": float(problem.J(u)), "J_exact": float(j_exact), "best_start": best,
            "start_J": start_J, "probe_J": {k: float(v.fun) for k, v in probes.items()}, "iterations": int(n_it),
            "evaluations": int(n_fev), "message": str(r.message)}


# ---------------------------------------------------------------------------- one road
def _road_task(task: dict[str, Any]) -> dict[str, Any]:
    """Optimise one road (a task of :func:`run_bound`); returns its JSON-ready record."""
    t0, c0 = time.perf_counter(), time.process_time()
    cell = Cell(**task["cell"])
    env_id = task.get("env_id", MR_ENV)
    n_trans, n_rec = _steps(cell.duration, cell.transient)
    k = task["road"]
    problem = road_problem(cell.speed, task["road_seed"], n_trans + n_rec, n_trans, env_id)
    starts = {name: np.asarray(u, dtype=np.float64) for name, u in task["starts"].items()}
    res = optimise_currents(problem, starts, max_iter=task["max_iter"], probe_iter=task["probe_iter"],
                            tol=task["ftol"])
    t_opt, c_opt = time.perf_counter() - t0, time.process_time() - c0
    # the benchmark's measurement: the environment on roads 0..k, the others at constant currents
    cur = np.broadcast_to(0.5 * problem.current_max, (k + 1, problem.n_steps, problem.current_max.size)).copy()
    cur[k] = res["currents"]
    j_env = float(_J_per_road(resimulate(cur, cell.speed, speed_index=cell.speed_index, duration=cell.duration,
                                         transient=cell.transient, seed=cell.seed, env_id=env_id))[k])
    return {"cell": asdict(cell), "road": k, "road_seed": task["road_seed"], "starts": sorted(starts),
            "iteration_limits": [task["max_iter"], task["probe_iter"]], "ftol": task["ftol"],
            "J": j_env, "J_optimiser": res["J_smoothed"], "J_optimiser_exact_model": res["J_exact"],
            "optimiser_vs_env": res["J_smoothed"] / j_env - 1.0, "best_start": res["best_start"],
            "start_J": {**res["start_J"], **task["start_J_env"]}, "probe_J": res["probe_J"],
            "iterations": res["iterations"], "evaluations": res["evaluations"], "message": res["message"],
            "seconds_optimiser": t_opt, "seconds": time.perf_counter() - t0, "cpu_seconds_optimiser": c_opt,
            "cpu_seconds": time.process_time() - c0, "currents": res["currents"].tolist()}


def _J_per_road(res) -> np.ndarray:
    """J per road of :func:`resimulate`'s result (an EvalResult or the family's record)."""
    return np.asarray(res["J_per_road"] if isinstance(res, dict) else res.J_per_road, dtype=np.float64)


# ---------------------------------------------------------------------------- the grid
def _road_path(out: Path, cell: Cell, k: int) -> Path:
    return out / "bound" / cell.filename.removesuffix(".json") / f"road_{k:04d}.json"


def run_bound(speeds: Sequence[float], out: str | os.PathLike, *, realizations: int = 10, duration: float = 20.0,
              transient: float = 2.0, seed: int = 0, start_from: Sequence[str] = DEFAULT_STARTS, workers: int = 2,
              scheduler=None, progress: bool = True, max_iter: int = 1500,
              probe_iter: int = PROBE_ITER, ftol: float = FTOL, env_id: str = MR_ENV) -> list[dict[str, Any]]:
    """The clairvoyant bound on every benchmark road of the grid, and the active car's limit per speed.

    ``env_id``: the half car (default) or a family MR vehicle (QuarterCarMR-v0, FullCarMR-v0: its
    cells in the family's format, :mod:`halfcar_gym.evaluation.family`, and no active-car limit).

    Each road's optimum is written to ``out/bound/clairvoyant@<speed>/road_<k>.json`` as soon as
    it is found (atomic rename); a run resumes from the roads on disk computed for the same
    cell, starting policies, iteration limits and ``ftol``.  Roads run in parallel like the benchmark's cells (local
    processes or Dask).  When every road of a speed is done, all optimal histories are played
    together by the environment (the benchmark's measurement) into ``out/cells/clairvoyant@<speed>.json``,
    a benchmark cell record (plus the optimiser's J, the starts and the timings per road); the
    LQ preview limit goes to ``out/limits/lq-preview-limit@<speed>.json``.  The flat tables:
    ``out/cells.csv`` (:func:`~halfcar_gym.evaluation.cells.write_cells_csv`) and
    ``out/bound.csv``, one row per road (:func:`road_row`).  Returns the clairvoyant records,
    then the limit records.
    """
    family = env_id != MR_ENV
    if not family:
        check_policies(start_from, "start_from", env_id=MR_ENV)
    out = Path(out)
    (out / "cells").mkdir(parents=True, exist_ok=True)
    (out / "limits").mkdir(parents=True, exist_ok=True)
    starts_req = names = sorted({*DEFAULT_STARTS, *start_from})
    cells = [Cell(POLICY, float(v), i, int(realizations), float(duration), float(transient), int(seed))
             for i, v in enumerate(speeds)]

    def finished(cell: Cell, k: int) -> bool:
        path = _road_path(out, cell, k)
        if not path.exists():
            return False
        rec = json.loads(path.read_text())
        return (rec.get("cell") == asdict(cell) and rec.get("starts") == names
                and rec.get("iteration_limits") == [max_iter, probe_iter] and rec.get("ftol") == ftol)

    tasks = []
    for cell in cells:
        seeds = road_seeds(cell.seed, cell.speed_index, cell.realizations)
        todo = [k for k in range(cell.realizations) if not finished(cell, k)]
        _road_path(out, cell, 0).parent.mkdir(parents=True, exist_ok=True)
        if not todo:
            continue
        hist = {name: policy_currents(name, cell.speed, speed_index=cell.speed_index, realizations=cell.realizations,
                                      duration=cell.duration, transient=cell.transient, seed=cell.seed, env_id=env_id)
                for name in starts_req}
        tasks += [{"cell": asdict(cell), "env_id": env_id, "road": k, "road_seed": seeds[k], "max_iter": max_iter,
                   "ftol": ftol, "probe_iter": probe_iter, "starts": {n: h[0][k] for n, h in hist.items()},
                   "start_J_env": {n: float(h[1][k]) for n, h in hist.items()}} for k in todo]
    bar = None
    if progress and tasks:
        from tqdm import tqdm
        total = sum(c.realizations for c in cells)
        bar = tqdm(total=total, initial=total - len(tasks), unit="road", desc="bound")

    def finish(rec: dict[str, Any]) -> None:
        write_atomic(_road_path(out, Cell(**rec["cell"]), rec["road"]), json.dumps(rec, indent=1))
        if bar is not None:
            bar.update(1)

    def saved() -> str:
        n = sum(finished(c, k) for c in cells for k in range(c.realizations))
        return (f"{n} of {sum(c.realizations for c in cells)} roads' optima saved in {out}; "
                "run the same command again to resume")

    with on_interrupt(saved):          # SIGINT / SIGTERM: finished roads stay, running ones are dropped
        run_tasks(_road_task, tasks, finish, workers=workers, scheduler=scheduler)
    if bar is not None:
        bar.close()
    records = [_cell_record(out, cell, env_id) for cell in cells]
    if family:
        write_csv(out / "bound.csv", [road_row(json.loads(_road_path(out, c, k).read_text()))
                                      for c in cells for k in range(c.realizations)])
        return records
    limits = []
    for cell in cells:
        lim = lq_preview_limit(cell.speed)
        lim["cell"] = {**asdict(cell), "policy": ACTIVE_POLICY}
        write_atomic(out / "limits" / Cell(**lim["cell"]).filename, json.dumps(lim, indent=1))
        limits.append(lim)
    write_cells_csv(out)
    write_csv(out / "bound.csv", [road_row(json.loads(_road_path(out, c, k).read_text()))
                                  for c in cells for k in range(c.realizations)])
    return records + limits


#: The scalar fields of a road's record that ``bound.csv`` keeps (the currents stay in the JSON).
ROAD_FIELDS = ("road", "road_seed", "J", "J_optimiser", "J_optimiser_exact_model", "optimiser_vs_env",
               "best_start", "iterations", "evaluations", "message", "seconds_optimiser", "seconds",
               "cpu_seconds_optimiser", "cpu_seconds")


def road_row(rec: dict[str, Any]) -> dict[str, Any]:
    """A road's optimum (``out/bound/.../road_<k>.json``) as one flat row of ``bound.csv``: the
    cell, :data:`ROAD_FIELDS` and each start's J as ``start_J_<start>``."""
    c = rec["cell"]
    return {"policy": c["policy"], "speed": c["speed"], "duration": c["duration"], "transient": c["transient"],
            "seed": c["seed"], **{k: rec[k] for k in ROAD_FIELDS},
            **{f"start_J_{name}": j for name, j in sorted(rec["start_J"].items())}}


def _cell_record(out: Path, cell: Cell, env_id: str = MR_ENV) -> dict[str, Any]:
    """The benchmark cell of the clairvoyant histories of a speed, measured by the environment."""
    roads = [json.loads(_road_path(out, cell, k).read_text()) for k in range(cell.realizations)]
    cur = np.array([r["currents"] for r in roads])
    res = resimulate(cur, cell.speed, speed_index=cell.speed_index, duration=cell.duration,
                     transient=cell.transient, seed=cell.seed, env_id=env_id)
    if env_id == MR_ENV:
        rec = {"cell": asdict(cell), "policy_digest": None, "env_id": MR_ENV, "rms": res.rms, "ci95": res.ci95,
               "J": res.J, "J_ci95": res.J_ci95, "realizations": res.realizations, "diverged": res.diverged,
               "J_per_road": [None if np.isnan(j) else float(j) for j in res.J_per_road]}
    else:                                        # the family's cell (halfcar_gym.evaluation.family)
        rec = {"cell": {"env_id": env_id, **asdict(cell)}, **res}
    rec |= {"J_optimiser_per_road": [r["J_optimiser"] for r in roads],
            "start_J_per_road": {n: [r["start_J"][n] for r in roads] for n in roads[0]["start_J"]},
            "best_start_per_road": [r["best_start"] for r in roads],
            "seconds_per_road": [r["seconds"] for r in roads],
            "cpu_seconds_per_road": [r["cpu_seconds"] for r in roads],
            "note": "local optimum of a non-convex problem: an upper estimate of the clairvoyant optimum"}
    write_atomic(out / "cells" / cell.filename, json.dumps(rec, indent=1))
    return rec


# ---------------------------------------------------------------------------- the active car
def lq_preview_limit(speed: float, *, start: float = 1.0, rtol: float = 1e-3,
                     max_distance: float = 1000.0) -> dict[str, Any]:
    """J of the active car's LQ design (Gamma = inf, full state) as the preview grows.

    The preview distance doubles from ``start`` [m] until J falls by less than ``rtol`` per
    doubling (stationary closed-loop analysis of :func:`halfcar_gym.control.hinf.closed_loop_rms`, no
    measurement noise): the J of the longest preview is the limit of previewing active control
    on this road model.  Returns a record with J, the rms, the preview distance [m] and the
    sequence of (distance, J).
    """
    from halfcar_gym.control import hinf

    ctrl = hinf.design(speed, gamma=math.inf, with_filter=False)
    seq = []
    d = float(start)
    prev = hinf.closed_loop_rms(ctrl, d, feedback="state", measurement_noise=False)
    seq.append((d, prev.J))
    while True:
        if 2.0 * d > max_distance:
            raise RuntimeError(f"J still falls by more than {rtol:g} per doubling at {d:g} m preview ({speed} m/s)")
        cur = hinf.closed_loop_rms(ctrl, 2.0 * d, feedback="state", measurement_noise=False)
        d *= 2.0
        seq.append((d, cur.J))
        if prev.J - cur.J < rtol * prev.J:
            break
        prev = cur
    rms = {k: float(cur.rms[k]) for k in METRIC_NAMES}
    return {"policy_digest": None, "env_id": ACTIVE_ENV, "J": float(cur.J), "rms": rms,
            "ci95": {k: 0.0 for k in METRIC_NAMES}, "J_ci95": 0.0, "realizations": 0, "diverged": 0,
            "preview_distance": d, "J_by_preview": seq,
            "note": "stationary analysis (no roads): LQ state feedback with preview, J falls < "
                    f"{100 * rtol:g} % per doubling of the preview distance"}
