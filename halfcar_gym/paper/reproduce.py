"""Reproduction of the paper's section 8: the five schemes over speed, figures and verdicts.

:func:`run` computes the numbers (:class:`~halfcar_gym.paper.claims.Reproduction`) of the schemes of
:mod:`halfcar_gym.paper.claims`: analytic curves from the equivalent linearization (a, d, e) and the
closed-loop frequency-domain rms (b, c), Monte-Carlo markers of the nonlinear car (a, d, e), the
road PSD, the NSGA-II weight front and, with ``sensitivity``, every claim judged again under each
unstated choice.  The verdicts are :func:`~halfcar_gym.paper.claims.claims`, the figures
:func:`~halfcar_gym.paper.figures.write_figures`, the report
:func:`~halfcar_gym.paper.report.write_report`; their names are offered here too.
"""

from __future__ import annotations

import math
from dataclasses import asdict, replace
from typing import Any

import numpy as np
from scipy.signal import welch

from halfcar_gym.analysis.covariance import response_psd
from halfcar_gym.analysis.linear import COMBINED_FORCE_NAMES
from halfcar_gym.analysis.linearization import equivalent_linearization
from halfcar_gym.analysis.montecarlo import simulate_rms
from halfcar_gym.control import equivalence, hinf
from halfcar_gym.control.weights import evaluate_weights, select_weights
from halfcar_gym.paper.claims import (
    CHOICES,
    FAVOURABLE,
    MC_ONLY_CHOICES,
    PREVIEW_DISTANCE,
    SCHEMES,
    Choices,
    Claim,
    Reproduction,
    claims,
    favourable_choices,
    sensitivity_table,
    variants,
)
from halfcar_gym.paper.figures import write_figures
from halfcar_gym.paper.report import write_report
from halfcar_gym.physics.metrics import METRIC_NAMES, PAPER_WEIGHTS, performance_index
from halfcar_gym.physics.params import MRDamperParams, RoadParams
from halfcar_gym.physics.road import ou_profile
from halfcar_gym.support.interrupt import on_interrupt

__all__ = ["Reproduction", "Choices", "Claim", "run", "analyse", "claims", "write_figures", "write_report", "SCHEMES",
           "CHOICES", "FAVOURABLE", "PREVIEW_DISTANCE", "variants"]


def _stack(dicts: list[dict[str, float]], keys) -> dict[str, np.ndarray]:
    return {k: np.array([d[k] for d in dicts]) for k in keys}


def _printed_sign(ctrl):
    """``ctrl`` whose combined-force outputs carry the printed sign, CF = u + C x stroke rate."""
    m = ctrl.model
    c = m.C.copy()
    for name in COMBINED_FORCE_NAMES:
        c[m.output_index(name)] *= -1.0        # the row holds -C x stroke rate; u enters through D
    return replace(ctrl, model=replace(m, C=c))


def analyse(speeds, choices: Choices | None = None, psd_speed: float = 20.0, *, progress: bool = False,
            _bounds: dict | None = None) -> dict[str, Any]:
    """The analytic part of the reproduction (no Monte-Carlo) under ``choices`` (None: the defaults).

    ``_bounds``: a cache shared between calls (MR force ranges, designs, loops, currents).

    Returns rms, J, currents, clipped, target_force, gamma, constraints, omega, psd (see
    :class:`Reproduction`), at ``speeds`` [m/s] and the PSDs at ``psd_speed`` [m/s].
    """
    ch = Choices() if choices is None else choices
    speeds = np.asarray(speeds, dtype=float)
    grid = np.unique(np.append(speeds, psd_speed))
    bounds = {} if _bounds is None else _bounds
    rows = {s: [] for s in (*SCHEMES, "b0")}
    cur, clip, target = ({"d": [], "e": []} for _ in range(3))
    gam, cons, lin_models = [], [], {}
    share: dict[str, list] = {"b": [], "c": []}
    psd_loops: dict[str, Any] = {}
    imax = MRDamperParams().current_max
    it = grid
    if progress:
        from tqdm import tqdm
        it = tqdm(grid, desc="analysis", unit="speed")
    for v in it:
        on_grid = bool(np.any(np.abs(speeds - v) < 1e-9))
        if v not in bounds:                        # MR force range of (39)-(40): 0 A and I_max
            bounds[v] = (equivalent_linearization(v, 0.0, 0.0), equivalent_linearization(v, imax, imax))
        lin_a, lin_hi = bounds[v]
        key = (v, ch.margin, ch.adjoint, ch.noise, ch.filter_noise, ch.combined_sign)
        if key not in bounds:
            ctrl = hinf.design(v, gamma=math.inf if math.isinf(ch.margin) else None,
                               margin=1.1 if math.isinf(ch.margin) else ch.margin, adjoint=ch.adjoint,
                               noise=ch.noise, filter_noise=ch.filter_noise)
            bounds[key] = _printed_sign(ctrl) if ch.combined_sign == "printed" else ctrl
        ctrl = bounds[key]
        loops = {"b": (0.0, ch.rear_preview_at_zero), "c": (ch.preview_distance, True), "b0": (0.0, False)}
        cl = {}
        for s, (pd, rp) in loops.items():              # variants share designs and loops
            if (key, pd, rp, ch.feedback) not in bounds:
                bounds[key, pd, rp, ch.feedback] = hinf.closed_loop_rms(ctrl, pd, rear_preview=rp,
                                                                        feedback=ch.feedback)
            cl[s] = bounds[key, pd, rp, ch.feedback]
        if abs(v - psd_speed) < 1e-9:
            lin_models["a"] = lin_a.model
            psd_loops = {"ctrl": ctrl, "loops": loops}
        row = []
        for s, b in (("d", "b"), ("e", "c")):
            eq_key = ("currents", id(cl[b]), ch.matched_force, ch.matched_share)
            if eq_key not in bounds:
                bounds[eq_key] = equivalence.equivalent_currents(v, closed_loop=cl[b], matched_force=ch.matched_force,
                                                                 matched_share=ch.matched_share)
            eq = bounds[eq_key]
            if abs(v - psd_speed) < 1e-9:
                lin_models[s] = eq.linearization.model
            if not on_grid:
                continue
            rows[s].append(eq.linearization.rms)
            cur[s].append(eq.currents)
            clip[s].append(eq.clipped)
            target[s].append(eq.target_rms)
            row.append([lin_a.rms[f"force_{k}"] <= t <= lin_hi.rms[f"force_{k}"] * (1 + 1e-12)
                        for k, t in zip(("front", "rear"), eq.target_rms)])
        if not on_grid:
            continue
        rows["a"].append(lin_a.rms)
        for s in ("b", "c", "b0"):
            rows[s].append(cl[s].rms)
        for s in share:
            share[s].append([1.0 - cl[s].mean_square_road[hinf.OUTPUT_NAMES.index(k)] / cl[s].rms[k] ** 2
                             for k in COMBINED_FORCE_NAMES])
        gam.append((ctrl.gamma_min, ctrl.gamma))
        cons.append(row)
    omega = 2 * math.pi * np.logspace(-1, np.log10(30.0), 400)
    psd = {s: {k: response_psd(lin_models[s], k, omega) for k in ("heave_acc", "pitch_acc")} for s in ("a", "d", "e")}
    for s in ("b", "c"):
        pd, rp = psd_loops["loops"][s]
        psd[s] = {k: hinf.closed_loop_psd(psd_loops["ctrl"], k, omega, preview_distance=pd, rear_preview=rp,
                                          feedback=ch.feedback) for k in ("heave_acc", "pitch_acc")}
    extra = ("combined_front", "combined_rear")
    rms = {s: _stack(rows[s], METRIC_NAMES + (extra if s in ("b", "c", "b0") else ())) for s in rows}
    return {"rms": rms, "J": {s: np.array([performance_index(r) for r in rows[s]]) for s in SCHEMES},
            "currents": {s: np.array(cur[s]) for s in cur}, "clipped": {s: np.array(clip[s]) for s in clip},
            "target_force": {s: np.array(target[s]) for s in target}, "gamma": np.array(gam),
            "constraints": np.array(cons), "noise_share": {s: np.array(share[s]) for s in share},
            "omega": omega, "psd": psd}


def _monte_carlo(speeds, mc_speeds, currents, *, realizations, duration, transient, seed, road_source="ou",
                 progress=False) -> dict[str, Any]:
    """Monte-Carlo markers of the MR schemes (a, d, e) on the nonlinear car, with the linearization there."""
    keys = METRIC_NAMES
    jobs = [(s, i, float(v)) for s in ("a", "d", "e") for i, v in enumerate(mc_speeds)]
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(jobs), desc=f"Monte-Carlo ({road_source})", unit="run")
    res: dict[str, list] = {s: [] for s in ("a", "d", "e")}
    lin_rows: dict[str, list] = {s: [] for s in ("a", "d", "e")}
    for s, i, v in jobs:
        k = int(np.argmin(np.abs(speeds - v)))
        if s == "a":
            i_f, i_r = 0.0, 0.0
        elif abs(speeds[k] - v) < 1e-9:
            i_f, i_r = currents[s][k]
        else:
            eq = equivalence.equivalent_currents(v, 0.0 if s == "d" else PREVIEW_DISTANCE)
            i_f, i_r = eq.current_front, eq.current_rear
        r = simulate_rms(v, i_f, i_r, duration=duration, transient=transient, realizations=realizations,
                         seed=seed, speed_index=i, road_source=road_source)
        res[s].append(r)
        lin_rows[s].append(equivalent_linearization(v, i_f, i_r).rms)
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    return {"mc_rms": {s: _stack([r.rms for r in res[s]], keys) for s in res},
            "mc_ci": {s: _stack([r.ci95 for r in res[s]], keys) for s in res},
            "mc_J": {s: np.array([r.J for r in res[s]]) for s in res},
            "lin_at_mc": {s: _stack(lin_rows[s], keys) for s in res}}


#: the filter noise intensities R [SI] at which the report states Eq. (35)'s solvability
FILTER_NOISES = (1e-3, 2e-4, 1e-4, 1e-5)


def unsolvable_speeds(speeds, ch: Choices, **design) -> list[float]:
    """The speeds [m/s] at which the H-infinity design of the choices ``ch`` (``design`` overriding
    :func:`halfcar_gym.control.hinf.design`'s arguments) fails: the filter Riccati equation (35)
    has no stabilising solution."""
    kw = dict(margin=ch.margin, adjoint=ch.adjoint, noise=ch.noise, filter_noise=ch.filter_noise) | design
    out = []
    for v in speeds:
        try:
            hinf.design(float(v), **kw)
        except ValueError:
            out.append(float(v))
    return out


def appendix_c_unsolvable(speeds, ch: Choices) -> list[float]:
    """The speeds [m/s] at which Eq. (35) with Appendix C's P1, P2 preview terms
    (``filter_noise="appendix-c"``, the preview ``ch.preview_distance``) has no stabilising solution
    at the filter noise ``ch.noise``: why they are not among the alternatives judged."""
    return unsolvable_speeds(speeds, ch, filter_noise="appendix-c", filter_preview=(ch.preview_distance, True))


def filter_unsolvable(speeds, ch: Choices, noises=FILTER_NOISES) -> dict[str, list[float]]:
    """Per filter noise R (as text, the key of a JSON object): the speeds [m/s] at which Eq. (35)
    with the choices' noise term has no stabilising solution, which bounds the R readings that can be judged."""
    return {f"{r:g}": unsolvable_speeds(speeds, ch, noise=r) for r in noises}


@on_interrupt("reproduce keeps no partial results, nothing is saved; run the same command again to start over")
def run(speeds=None, *, mc_speeds=None, realizations: int = 12, duration: float = 60.0,
        transient: float = 20.0, psd_speed: float = 20.0, seed: int = 0, progress: bool = True,
        preview_distance: float = PREVIEW_DISTANCE, nsga=(24, 8), sensitivity: bool = True,
        mode: str = "custom", choices: Choices | None = None) -> Reproduction:
    """Compute every scheme at ``speeds`` [m/s] and Monte-Carlo markers at ``mc_speeds``.

    ``nsga`` = (population, generations) of the NSGA-II weight search behind Fig. 5 (the
    paper's 100 x 150 takes about an hour here; None skips the search).  ``sensitivity``: also
    judge every claim under each alternative choice (:func:`sensitivity_table`).  ``mode``
    names the run in the report ("quick", "default" or "custom").  It keeps no partial
    results: interrupted, it raises :class:`~halfcar_gym.support.interrupt.Interrupted` saying so.
    """
    speeds = np.asarray(speeds if speeds is not None else np.arange(2.0, 24.01, 2.0), dtype=float)
    mc_speeds = np.asarray(mc_speeds if mc_speeds is not None else speeds[1::2], dtype=float)
    if speeds.size == 0 or speeds.min() <= 0:
        raise ValueError(f"speeds must be positive [m/s], got {speeds}")
    base = choices or Choices(preview_distance=preview_distance)
    bounds: dict = {}
    ana = analyse(speeds, base, psd_speed, progress=progress, _bounds=bounds)
    mc_kw = dict(realizations=realizations, duration=duration, transient=transient, seed=seed)
    mc = _monte_carlo(speeds, mc_speeds, ana["currents"], road_source=base.road_source, progress=progress, **mc_kw)
    # road PSD (paper Fig. 6): Welch estimate of a simulated profile against Eq. (1)
    road = RoadParams()
    v6, dt6 = 20.0, 5e-3
    prof = ou_profile(np.random.default_rng(seed), 2**18, v6 * dt6, road)
    f, pxx = welch(prof, fs=1.0 / dt6, nperseg=4096)
    w6 = 2 * math.pi * f[1:]
    road_psd = {"omega": w6, "welch": pxx[1:] / (2 * math.pi),
                "eq1": 2 * road.variance / math.pi * road.alpha_r * v6 / (w6**2 + (road.alpha_r * v6) ** 2)}
    pareto = {}
    if nsga:
        search = select_weights(speeds=(10.0,), preview_distance=preview_distance, population=int(nsga[0]),
                                generations=int(nsga[1]), seed=seed)
        paper = evaluate_weights(PAPER_WEIGHTS, speeds=(10.0,), preview_distance=preview_distance)
        pareto = {"objectives": search.front_objectives, "feasible": search.front_feasible,
                  "compromise": np.array(search.compromise.objectives), "paper": np.array(paper.objectives),
                  "paper_feasible": paper.feasible, "evaluations": search.evaluations,
                  "population": int(nsga[0]), "generations": int(nsga[1])}
    rep = Reproduction(
        pareto=pareto, speeds=speeds, mc_speeds=mc_speeds, psd_speed=float(psd_speed), road_psd=road_psd,
        **ana, **mc,
        settings={"preview_distance": base.preview_distance, "realizations": realizations, "duration": duration,
                  "transient": transient, "seed": seed, "road_psd_speed": v6, "mode": mode,
                  "choices": asdict(base), "appendix_c_unsolvable": appendix_c_unsolvable(speeds, base),
                  "filter_unsolvable": filter_unsolvable(speeds, base)})
    if sensitivity:
        results = {"default": rep}
        todo = variants()[1:]
        if progress:
            from tqdm import tqdm
            todo = tqdm(todo, desc="sensitivity", unit="variant")
        for name, fld, over in todo:
            ch = replace(base, **over)
            if fld in MC_ONLY_CHOICES:
                alt_mc = _monte_carlo(speeds, mc_speeds, ana["currents"], road_source=ch.road_source,
                                      progress=progress, **mc_kw)
                results[name] = replace(rep, **alt_mc)
            else:
                results[name] = replace(rep, **analyse(speeds, ch, psd_speed, _bounds=bounds))
        fav = favourable_choices(results, base)
        fav_mc = {}
        if fav.road_source != base.road_source:
            other = next(n for n, f, o in variants() if o.get("road_source") == fav.road_source)
            fav_mc = {k: getattr(results[other], k) for k in mc}
        results[FAVOURABLE] = replace(rep, **analyse(speeds, fav, psd_speed, _bounds=bounds), **fav_mc)
        rep.settings["favourable_choices"] = asdict(fav)
        rep.alternatives = {name: {f"{what}_{s}": getattr(res, what)[s] for what in ("currents", "clipped")
                                   for s in ("d", "e")} for name, res in results.items()}
        rep.sensitivity = sensitivity_table(results)
    return rep
