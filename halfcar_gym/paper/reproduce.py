"""Reproduction of the paper's section 8: five schemes over speed, figures and verdicts.

Schemes (paper section 8):
(a) passive: MR dampers at 0 A; (b) H-infinity active control without preview (P_D = 0; as in
Eq. (42) with t_p = 0 the rear still uses the front's road over the wheelbase delay); (c)
H-infinity with P_D = 5 m look-ahead (and the rear's wheelbase preview);
(d) MR dampers at the currents whose linearized mean-square force equals (b)'s combined force;
(e) the same for (c).  Analytic curves: equivalent linearization (a, d, e) and the closed-loop
frequency-domain rms (b, c); Monte-Carlo markers: the nonlinear car (a, d, e).
:func:`claims` compares each qualitative statement of the paper's results section and
conclusions with these numbers and gives a verdict with the reason.
"""

from __future__ import annotations

import base64
import html
import json
import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from halfcar_gym.physics.metrics import METRIC_NAMES, METRIC_UNITS
from halfcar_gym.support.interrupt import on_interrupt

__all__ = ["Reproduction", "run", "claims", "write_report", "SCHEMES"]

SCHEMES = {
    "a": "(a) passive, MR 0 A",
    "b": "(b) H-inf without preview",
    "c": "(c) H-inf with preview",
    "d": "(d) MR, ms-equivalent of (b)",
    "e": "(e) MR, ms-equivalent of (c)",
}
PREVIEW_DISTANCE = 5.0     # [m]; not printed in the paper


@dataclass(frozen=True)
class Choices:
    """The reproduction's choices the paper leaves unstated (SI units).

    preview_distance: P_D [m] of scheme (c); margin: Gamma = margin * Gamma_min (inf: the LQ
    regulator); adjoint: the preview kernel's Ac (:data:`halfcar_gym.control.hinf.ADJOINTS`);
    feedback: "filter" (limited state feedback, Eqs. 33-35) or "state" (full state);
    noise: the filter's measurement noise intensity R [SI]; filter_noise: Eq. (35)'s noise
    term (:data:`halfcar_gym.control.hinf.FILTER_NOISES`); rear_preview_at_zero: scheme (b) keeps the
    rear's wheelbase preview; combined_sign: "physical" (CF = u - C x stroke rate, the
    damper's force on the body) or "printed" (the paper's CF = u + C x stroke rate);
    matched_force: the H-infinity force the MR currents match, "combined" or "actuator";
    road_source: the Monte-Carlo road generator ("ou": exact Ornstein-Uhlenbeck, "cosine":
    the paper's Eq. 43).
    """

    preview_distance: float = PREVIEW_DISTANCE
    margin: float = 1.1
    adjoint: str = "closed-loop"
    feedback: str = "filter"
    noise: float = 1e-3
    filter_noise: str = "delayed"
    rear_preview_at_zero: bool = True
    combined_sign: str = "physical"
    matched_force: str = "combined"
    road_source: str = "ou"


#: Each unstated choice: (field, what it is, the default's description, alternatives as (label, value)).
CHOICES = (
    ("preview_distance", "preview distance P_D of scheme (c)", "5 m",
     (("P_D = 2.5 m", 2.5), ("P_D = 10 m", 10.0))),
    ("margin", "H-infinity bound Gamma", "1.1 Gamma_min",
     (("Gamma = 2 Gamma_min", 2.0), ("Gamma = inf (LQ)", math.inf))),
    ("adjoint", "adjoint Ac of the preview kernel", "closed loop F - G C_a as Eq. (30) prints it",
     (("worst-case adjoint", "worst-case"),)),
    ("noise", "filter measurement noise R", "1e-3 (section 5.3)", (("R = 2e-4", 2e-4),)),
    ("feedback", "feedback", "H-infinity filter from strokes and stroke rates (Eqs. 33-35)",
     (("full-state feedback", "state"),)),
    ("filter_noise", "noise term of the filter (Eq. 35)", "with the wheelbase-delay cross terms",
     (("independent w(t), w(t - t_w) in the filter", "independent"),)),
    ("rear_preview_at_zero", "rear wheelbase preview of scheme (b), P_D = 0", "kept (Eq. 42 with t_p = 0)",
     (("no rear preview at P_D = 0", False),)),
    ("combined_sign", "sign of the combined force", "physical, CF = U - C x stroke rate",
     (("printed sign CF = U + C x stroke rate", "printed"),)),
    ("matched_force", "force matched by the MR currents (d), (e)", "combined force CF",
     (("actuator force matched", "actuator"),)),
    ("road_source", "Monte-Carlo road generator", "exact Ornstein-Uhlenbeck (AR(1)) samples",
     (("Eq. (43) cosine-sum road", "cosine"),)),
)
_MC_ONLY = ("road_source",)        # choices that change only the Monte-Carlo markers


def variants() -> list[tuple[str, str, dict[str, Any]]]:
    """(name, choice field, overrides) of the default and of each alternative, one at a time."""
    out = [("default", "", {})]
    for fld, _, _, alts in CHOICES:
        out += [(label, fld, {fld: value}) for label, value in alts]
    return out


@dataclass
class Reproduction:
    """Numbers behind the figures: per scheme, per speed (SI units)."""

    speeds: np.ndarray
    rms: dict[str, dict[str, np.ndarray]]          # scheme -> metric -> (S,); "b0": (b) with no preview at all
    J: dict[str, np.ndarray]                       # scheme -> (S,)
    currents: dict[str, np.ndarray]                # "d"/"e" -> (S, 2) [A]
    clipped: dict[str, np.ndarray]                 # "d"/"e" -> (S, 2) bool
    target_force: dict[str, np.ndarray]            # "d"/"e" -> (S, 2) rms matched H-inf force [N]
    mc_speeds: np.ndarray
    mc_rms: dict[str, dict[str, np.ndarray]]       # "a"/"d"/"e" -> metric -> (M,)
    mc_ci: dict[str, dict[str, np.ndarray]]
    mc_J: dict[str, np.ndarray]
    lin_at_mc: dict[str, dict[str, np.ndarray]]    # linearization at the Monte-Carlo speeds
    psd_speed: float
    omega: np.ndarray
    psd: dict[str, dict[str, np.ndarray]]          # scheme -> "heave_acc"/"pitch_acc" -> (W,)
    road_psd: dict[str, np.ndarray] = field(default_factory=dict)
    pareto: dict[str, Any] = field(default_factory=dict)    # NSGA-II front of Fig. 5
    gamma: np.ndarray | None = None                # (S, 2): Gamma_min, Gamma used
    constraints: np.ndarray | None = None          # (S, 2, 2) bool: (39)-(40) hold for (b), (c)
    settings: dict[str, Any] = field(default_factory=dict)
    sensitivity: list[dict[str, Any]] = field(default_factory=list)   # rows of sensitivity_table


def _stack(dicts: list[dict[str, float]], keys) -> dict[str, np.ndarray]:
    return {k: np.array([d[k] for d in dicts]) for k in keys}


def _printed_sign(ctrl):
    """``ctrl`` whose combined-force outputs carry the printed sign, CF = u + C x stroke rate."""
    from dataclasses import replace

    from halfcar_gym.analysis.linear import COMBINED_FORCE_NAMES
    m = ctrl.model
    c = m.C.copy()
    for name in COMBINED_FORCE_NAMES:
        c[m.output_index(name)] *= -1.0        # the row holds -C x stroke rate; u enters through D
    return replace(ctrl, model=replace(m, C=c))


def analyse(speeds, choices: Choices = Choices(), psd_speed: float = 20.0, *, progress: bool = False,
            _bounds: dict | None = None) -> dict[str, Any]:
    """The analytic part of the reproduction (no Monte-Carlo) under ``choices``.

    ``_bounds``: a cache shared between calls (MR force ranges, designs, loops, currents).

    Returns rms, J, currents, clipped, target_force, gamma, constraints, omega, psd (see
    :class:`Reproduction`), at ``speeds`` [m/s] and the PSDs at ``psd_speed`` [m/s].
    """
    from halfcar_gym.analysis.covariance import response_psd
    from halfcar_gym.analysis.linearization import equivalent_linearization
    from halfcar_gym.control import equivalence, hinf
    from halfcar_gym.physics.metrics import performance_index
    from halfcar_gym.physics.params import MRDamperParams

    ch = choices
    speeds = np.asarray(speeds, dtype=float)
    grid = np.unique(np.append(speeds, psd_speed))
    bounds = {} if _bounds is None else _bounds
    rows = {s: [] for s in (*SCHEMES, "b0")}
    cur, clip, target = ({"d": [], "e": []} for _ in range(3))
    gam, cons, lin_models = [], [], {}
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
            eq_key = ("currents", id(cl[b]), ch.matched_force)
            if eq_key not in bounds:
                bounds[eq_key] = equivalence.equivalent_currents(v, closed_loop=cl[b], matched_force=ch.matched_force)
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
            "constraints": np.array(cons), "omega": omega, "psd": psd}


def _monte_carlo(speeds, mc_speeds, currents, *, realizations, duration, transient, seed, road_source="ou",
                 progress=False) -> dict[str, Any]:
    """Monte-Carlo markers of the MR schemes (a, d, e) on the nonlinear car, with the linearization there."""
    from halfcar_gym.analysis.linearization import equivalent_linearization
    from halfcar_gym.analysis.montecarlo import simulate_rms
    from halfcar_gym.control import equivalence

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
                         seed=seed + 1000 * i, road_source=road_source)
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
    from dataclasses import replace

    from halfcar_gym.physics.params import RoadParams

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
    from scipy.signal import welch

    from halfcar_gym.physics.road import ou_profile
    v6, dt6 = 20.0, 5e-3
    prof = ou_profile(np.random.default_rng(seed), 2**18, v6 * dt6, road)
    f, pxx = welch(prof, fs=1.0 / dt6, nperseg=4096)
    w6 = 2 * math.pi * f[1:]
    road_psd = {"omega": w6, "welch": pxx[1:] / (2 * math.pi),
                "eq1": 2 * road.variance / math.pi * road.alpha_r * v6 / (w6**2 + (road.alpha_r * v6) ** 2)}
    pareto = {}
    if nsga:
        from halfcar_gym.control.weights import evaluate_weights, select_weights
        from halfcar_gym.physics.metrics import PAPER_WEIGHTS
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
                  "choices": asdict(base)})
    if sensitivity:
        results = {"default": rep}
        todo = variants()[1:]
        if progress:
            from tqdm import tqdm
            todo = tqdm(todo, desc="sensitivity", unit="variant")
        for name, fld, over in todo:
            ch = replace(base, **over)
            if fld in _MC_ONLY:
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
        rep.sensitivity = sensitivity_table(results)
    return rep


# ---------------------------------------------------------------------------- figures
_STYLE = {"a": dict(color="k", ls="-"), "b": dict(color="tab:blue", ls="--"), "c": dict(color="tab:blue", ls="-."),
          "d": dict(color="tab:red", ls="-", marker="x", ms=4), "e": dict(color="tab:orange", ls="-", marker="*", ms=5)}
_MC_MARK = {"a": "o", "d": "s", "e": "^"}

_FIGURES = [  # (file stem, paper figure, metric or special, y label)
    ("fig07_current_front", 7, "current_front", "front MR current [A]"),
    ("fig08_current_rear", 8, "current_rear", "rear MR current [A]"),
    ("fig09_force_front", 9, "force_front", "rms control force, front [N]"),
    ("fig10_force_rear", 10, "force_rear", "rms control force, rear [N]"),
    ("fig11_overall_J", 11, "J", "overall performance J, Eq. (26) [-]"),
    ("fig12_heave_acc", 12, "heave_acc", "rms sprung mass acceleration [m/s^2]"),
    ("fig13_pitch_acc", 13, "pitch_acc", "rms pitch acceleration [rad/s^2]"),
    ("fig14_stroke_front", 14, "stroke_front", "rms front suspension stroke [m]"),
    ("fig15_stroke_rear", 15, "stroke_rear", "rms rear suspension stroke [m]"),
    ("fig16_tire_front", 16, "tire_front", "rms front road holding (tyre deflection) [m]"),
    ("fig17_tire_rear", 17, "tire_rear", "rms rear road holding (tyre deflection) [m]"),
]


def _force_curve(rep: Reproduction, s: str, key: str) -> np.ndarray:
    """The force of Figs. 9-10: MR damper force (a, d, e) or H-inf combined force (b, c)."""
    if s in "bc":
        return rep.rms[s]["combined_" + key.split("_")[1]]
    return rep.rms[s][key]


def write_figures(rep: Reproduction, out: str | os.PathLike) -> list[Path]:
    """PNG equivalents of the paper's Figs. 6-19 in ``out`` (labelled axes with units, legends)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = []

    def save(fig, stem):
        fig.tight_layout()
        p = out / f"{stem}.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)

    if rep.pareto:
        from halfcar_gym.control.weights import plot_front
        paths.append(plot_front(rep.pareto, out / "fig05_pareto.png"))
    fig, ax = plt.subplots(figsize=(6.0, 4.0))
    ax.loglog(rep.road_psd["omega"], rep.road_psd["welch"], color="0.6", label="simulated profile (Welch)")
    ax.loglog(rep.road_psd["omega"], rep.road_psd["eq1"], "k--", label="target, Eq. (1), one-sided")
    ax.set_xlabel("circular frequency [rad/s]")
    ax.set_ylabel("road PSD [m^2 s/rad]")
    ax.set_title(f"Fig. 6: road PSD at {rep.settings['road_psd_speed']:g} m/s")
    ax.legend()
    ax.grid(alpha=0.3, which="both")
    save(fig, "fig06_road_psd")
    for stem, num, key, ylabel in _FIGURES:
        fig, ax = plt.subplots(figsize=(6.0, 4.0))
        for s, label in SCHEMES.items():
            if key.startswith("current"):
                if s not in "de":
                    continue
                y = rep.currents[s][:, 0 if key.endswith("front") else 1]
            elif key == "J":
                y = rep.J[s]
            elif key.startswith("force"):
                y = _force_curve(rep, s, key)
                label = label + (" (combined force)" if s in "bc" else "")
            else:
                y = rep.rms[s][key]
            ax.plot(rep.speeds, y, label=label, **_STYLE[s])
            if s in rep.mc_rms and not key.startswith("current"):
                ym = rep.mc_J[s] if key == "J" else rep.mc_rms[s][key]
                err = None if key == "J" else rep.mc_ci[s][key]
                ax.errorbar(rep.mc_speeds, ym, yerr=err, fmt=_MC_MARK[s], mfc="none", color=_STYLE[s]["color"],
                            ms=6, capsize=2, label=f"Monte-Carlo {s}")
        ax.set_xlabel("vehicle speed V [m/s]")
        ax.set_ylabel(ylabel)
        ax.set_title(f"Fig. {num}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        save(fig, stem)
    for num, key, unit in ((18, "heave_acc", "(m/s^2)^2 s/rad"), (19, "pitch_acc", "(rad/s^2)^2 s/rad")):
        fig, ax = plt.subplots(figsize=(6.0, 4.0))
        for s, label in SCHEMES.items():
            st = {k: v for k, v in _STYLE[s].items() if k not in ("marker", "ms")}
            ax.semilogy(rep.omega / (2 * math.pi), rep.psd[s][key], label=label, **st)
        ax.set_xlabel("frequency [Hz]")
        ax.set_ylabel(f"one-sided PSD of {key} [{unit}]")
        ax.set_title(f"Fig. {num}: {key} PSD at {rep.psd_speed:g} m/s")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
        save(fig, f"fig{num}_{key}_psd")
    return paths


# ---------------------------------------------------------------------------- claims
@dataclass(frozen=True)
class Claim:
    """One qualitative statement of the paper with our verdict and its reason."""

    where: str
    text: str
    verdict: str          # "reproduced", "partly", "not reproduced"
    reason: str


def _verdict(ok: np.ndarray, speeds: np.ndarray, what: str) -> tuple[str, str]:
    ok = np.asarray(ok, dtype=bool)
    span = f"{speeds.min():g}-{speeds.max():g} m/s"
    if ok.all():
        return "reproduced", f"{what} holds at every speed ({span})"
    if not ok.any():
        return "not reproduced", f"{what} holds at no speed ({span})"
    good = ", ".join(f"{v:g}" for v in speeds[ok])
    return "partly", f"{what} holds only at {good} m/s (of {span})"


#: The two readings of "without preview" at P_D = 0: with or without the rear's wheelbase preview.
_B_READINGS = (("b", "(b) as computed"), ("b0", "read as no preview at either wheel"))


def _pct(x: np.ndarray) -> str:
    return f"{np.min(x):+.0%} to {np.max(x):+.0%}"


def claims(rep: Reproduction) -> list[Claim]:
    """Each claim of section 8 and the conclusions, checked against ``rep``."""
    v, r, J = rep.speeds, rep.rms, rep.J
    out: list[Claim] = []

    def add(where, text, ok, what, extra=""):
        verdict, reason = _verdict(ok, v if len(np.atleast_1d(ok)) == len(v) else rep.mc_speeds, what)
        out.append(Claim(where, text, verdict, reason + (f"; {extra}" if extra else "")))

    for k, side in ((0, "front"), (1, "rear")):
        ce, cd = rep.currents["e"][:, k], rep.currents["d"][:, k]
        ratio = rep.target_force["e"][:, k] / rep.target_force["d"][:, k] - 1
        add(f"Fig. {7 + k}", f"{side} current matching H-inf with preview exceeds that without preview",
            ce > cd + 1e-6, "I(e) > I(d)",
            f"I(e) - I(d) lies between {np.min(ce - cd):+.2f} and {np.max(ce - cd):+.2f} A, because the rms "
            f"matched H-inf force with preview differs from the one without by {_pct(ratio)}")
    for force, reading in (("combined", "combined force U + damper force"), ("force", "actuator force U alone")):
        up = [r["c"][f"{force}_{k}"] > r["b"][f"{force}_{k}"] for k in ("front", "rear")]
        add("Sec. 8", f"the H-inf control force with preview exceeds the force without preview (read as the "
            f"{reading})", up[0] & up[1], f"rms {reading} of (c) > (b), front and rear",
            f"front {_pct(r['c'][force + '_front'] / r['b'][force + '_front'] - 1)}, "
            f"rear {_pct(r['c'][force + '_rear'] / r['b'][force + '_rear'] - 1)}")
    for s in ("d", "e"):
        for k, side in ((0, "front"), (1, "rear")):
            ach = r[s]["force_" + side]
            tgt = rep.target_force[s][:, k]
            match = np.abs(ach / tgt - 1) < 0.01
            short = ~match & rep.clipped[s][:, k]
            add(f"Fig. {9 + k}", f"MR force of scheme ({s}) agrees with the H-inf force, {side}", match,
                "rms MR force within 1 % of the matched H-inf force",
                f"elsewhere the force is out of the damper's reach and the current is clipped at 0 or I_max "
                f"({', '.join(f'{x:g}' for x in v[short])} m/s)" if short.any() else "")
    add("Fig. 11", "MR with ms-equivalent currents performs much better than passive (d, e vs a)",
        (J["d"] < 0.9 * J["a"]) & (J["e"] < 0.9 * J["a"]), "J(d), J(e) more than 10 % below J(a)",
        f"J(d)/J(a) - 1: {_pct(J['d'] / J['a'] - 1)}, J(e)/J(a) - 1: {_pct(J['e'] / J['a'] - 1)}")
    add("Fig. 11", "MR does not measure up to H-inf (d worse than b, e worse than c)",
        (J["d"] > J["b"]) & (J["e"] > J["c"]), "J(d) > J(b) and J(e) > J(c)")
    add("Fig. 11", "MR with preview-equivalent currents beats MR without (e better than d)", J["e"] < J["d"],
        "J(e) < J(d)", f"J(e)/J(d) - 1: {_pct(J['e'] / J['d'] - 1)}")
    add("Fig. 11", "H-inf with preview much better than without (c vs b)", J["c"] < 0.9 * J["b"],
        "J(c) more than 10 % below J(b)", f"J(c)/J(b) - 1: {_pct(J['c'] / J['b'] - 1)}")
    for fig, key in ((12, "heave_acc"), (13, "pitch_acc")):
        add(f"Fig. {fig}", f"MR (d, e) better than passive in {key}",
            (r["d"][key] < r["a"][key]) & (r["e"][key] < r["a"][key]), "rms(d), rms(e) < rms(a)")
        add(f"Fig. {fig}", f"MR (d, e) worse than the corresponding H-inf in {key}",
            (r["d"][key] > r["b"][key]) & (r["e"][key] > r["c"][key]), "rms(d) > rms(b), rms(e) > rms(c)")
        add(f"Fig. {fig}", f"preview improves {key} with H-inf (c vs b)", r["c"][key] < r["b"][key], "rms(c) < rms(b)")
        add(f"Fig. {fig}", f"preview improves {key} with MR (e vs d)", r["e"][key] < r["d"][key], "rms(e) < rms(d)")
    k = "stroke_front"
    add("Fig. 14", "front stroke: MR better than passive, worse than H-inf",
        (r["d"][k] < r["a"][k]) & (r["e"][k] < r["a"][k]) & (r["d"][k] > r["b"][k]) & (r["e"][k] > r["c"][k]),
        "rms(a) > rms(d) > rms(b) and rms(a) > rms(e) > rms(c)")
    k = "stroke_rear"
    add("Fig. 15", "rear stroke: MR much better than H-inf and passive",
        (r["d"][k] < r["b"][k]) & (r["e"][k] < r["c"][k]) & (r["d"][k] < r["a"][k]) & (r["e"][k] < r["a"][k]),
        "rms(d) < rms(b), rms(a) and rms(e) < rms(c), rms(a)")
    for b, reading in _B_READINGS:
        add("Fig. 15", f"rear stroke: H-inf without preview worse than passive ({reading})",
            r[b][k] > r["a"][k], f"rms({b}) > rms(a)")
    for fig, k in ((16, "tire_front"), (17, "tire_rear")):
        add(f"Fig. {fig}", f"{k}: MR with preview better than MR without", r["e"][k] < r["d"][k], "rms(e) < rms(d)")
        add(f"Fig. {fig}", f"{k}: every control scheme better than passive",
            np.all([r[s][k] < r["a"][k] for s in "bcde"], axis=0), "rms(b..e) < rms(a)")
    k = "tire_front"
    add("Fig. 16", "front road holding of MR almost as good as H-inf (within 10 %)",
        (np.abs(r["d"][k] / r["b"][k] - 1) < 0.1) & (np.abs(r["e"][k] / r["c"][k] - 1) < 0.1),
        "abs(rms(d)/rms(b) - 1) and abs(rms(e)/rms(c) - 1) < 10 %",
        f"d/b - 1: {_pct(r['d'][k] / r['b'][k] - 1)}, e/c - 1: {_pct(r['e'][k] / r['c'][k] - 1)}")
    k = "tire_rear"
    add("Fig. 17", "rear road holding: MR without preview better than H-inf without preview",
        r["d"][k] < r["b"][k], "rms(d) < rms(b)")
    for b, reading in _B_READINGS:
        add("Fig. 17", f"rear road holding: H-inf without preview only marginally better than passive ({reading})",
            (r[b][k] < r["a"][k]) & (r[b][k] > 0.9 * r["a"][k]), f"0.9 rms(a) < rms({b}) < rms(a)",
            f"{b}/a - 1: {_pct(r[b][k] / r['a'][k] - 1)}")
    w = rep.omega
    pa = rep.psd["a"]["heave_acc"]
    peaks = np.flatnonzero((pa[1:-1] > pa[:-2]) & (pa[1:-1] > pa[2:])) + 1
    peaks = np.sort(peaks[np.argsort(pa[peaks])[::-1][:4]])      # the four predominant ones
    at_peak = []
    for i in peaks:
        up = [f"({s})" for s in "bcde" if rep.psd[s]["heave_acc"][i] >= pa[i]]
        at_peak.append(f"at {w[i] / (2 * math.pi):.2f} Hz " + (f"{' and '.join(up)} reach or exceed (a)" if up
                                                              else "every scheme lies below (a)"))
    below = all(txt.endswith("below (a)") for txt in at_peak)
    out.append(Claim("Fig. 18", "heave acceleration PSD of (b)-(e) below passive at the predominant frequencies",
                     "reproduced" if below else "not reproduced",
                     f"at the four peaks of the passive PSD ({rep.psd_speed:g} m/s): " + "; ".join(at_peak)))
    pp = rep.psd["a"]["pitch_acc"]
    share = np.mean(np.all([rep.psd[s]["pitch_acc"] < pp for s in "bcde"], axis=0))
    out.append(Claim("Fig. 19", "pitch acceleration PSD of (b)-(e) below passive at all frequencies",
                     "reproduced" if share == 1 else ("partly" if share > 0.5 else "not reproduced"),
                     f"below at {share:.0%} of the frequencies 0.1-30 Hz, {rep.psd_speed:g} m/s"))
    motion = tuple(m for m in METRIC_NAMES if "force" not in m)
    for group, keys, tol in (("forces", ("force_front", "force_rear"), 0.12),
                             ("strokes, tyres, accelerations", motion, 0.08)):
        errs = np.array([[np.abs(rep.lin_at_mc[s][k] / rep.mc_rms[s][k] - 1) for k in keys] for s in rep.mc_rms])
        ci = np.array([[rep.mc_ci[s][k] / rep.mc_rms[s][k] for k in keys] for s in rep.mc_rms])
        ok = np.all(errs < tol + ci, axis=(0, 1))
        verdict, reason = _verdict(ok, rep.mc_speeds,
                                   f"linearization within {tol:.0%} (plus the 95 % interval) of Monte-Carlo")
        out.append(Claim("Figs. 9-17", f"equivalent linearization agrees with Monte-Carlo ({group})", verdict,
                         reason + f"; largest error {errs.max():.1%}"))
    add("Conclusions", "rear stroke and rear road holding of MR almost as good as active (within 10 % or better)",
        np.all([r[s][k] <= 1.1 * r[t][k] for s, t in (("d", "b"), ("e", "c"))
                for k in ("stroke_rear", "tire_rear")], axis=0), "rms(d) <= 1.1 rms(b) and rms(e) <= 1.1 rms(c)")
    hold = np.all(rep.constraints, axis=(1, 2))
    add("Sec. 5.3", "with the paper's weights the H-inf combined forces satisfy (39)-(40)", hold,
        "0 A <= E[CF^2] <= 1.5 A mean-square bounds, front and rear, (b) and (c)")
    return out


# ---------------------------------------------------------------------------- sensitivity
FAVOURABLE = "most favourable to the paper"
_SCORE = {"reproduced": 1.0, "partly": 0.5, "not reproduced": 0.0}


def _score(rep: Reproduction) -> float:
    return sum(_SCORE[c.verdict] for c in claims(rep))


def favourable_choices(results: dict[str, Reproduction], base: Choices) -> Choices:
    """Per choice, the value (default or alternative) whose one-at-a-time verdicts score best
    (reproduced 1, partly 0.5); ties keep the default."""
    from dataclasses import replace
    best = {}
    scores = {name: _score(r) for name, r in results.items()}
    for fld, _, _, alts in CHOICES:
        top, value = scores["default"], getattr(base, fld)
        for label, alt in alts:
            if scores[label] > top:
                top, value = scores[label], alt
        best[fld] = value
    return replace(base, **best)


def sensitivity_table(results: dict[str, Reproduction]) -> list[dict[str, Any]]:
    """One row per claim x variant: verdict, reason and the claim's robustness.

    A claim is "robust" when its verdict is the same under every variant, else "hinging on"
    the choices whose alternative changes it (or on the combination only).
    """
    field_of = {name: fld for name, fld, _ in variants()}
    field_of[FAVOURABLE] = "combination"
    judged = {name: claims(r) for name, r in results.items()}
    base = judged["default"]
    rows = []
    for i, c in enumerate(base):
        verdicts = {name: cl[i].verdict for name, cl in judged.items()}
        movers = [field_of[n] for n, v in verdicts.items() if v != c.verdict]
        mark = "robust" if not movers else "hinging on " + ", ".join(dict.fromkeys(movers))
        for name, cl in judged.items():
            rows.append({"claim_id": i + 1, "where": c.where, "claim": c.text, "variant": name,
                         "choice": field_of[name], "verdict": cl[i].verdict, "reason": cl[i].reason,
                         "robustness": mark})
    return rows


def sensitivity_summary(rows: list[dict[str, Any]]) -> list[str]:
    """Three or four sentences: which claims stand, depend or fall whatever the choices."""
    by = {}
    for r in rows:
        if r["variant"] == "default":
            by[r["claim_id"]] = r
    stand = [r for r in by.values() if r["robustness"] == "robust" and r["verdict"] == "reproduced"]
    part = [r for r in by.values() if r["robustness"] == "robust" and r["verdict"] == "partly"]
    fall = [r for r in by.values() if r["robustness"] == "robust" and r["verdict"] == "not reproduced"]
    hinge = [r for r in by.values() if r["robustness"] != "robust"]

    def names(rs):
        return "; ".join(f"{r['where']} {r['claim']}" for r in rs) or "none"

    def refs(rs):
        return ", ".join(f"#{r['claim_id']} ({r['where']})" for r in rs) or "none"

    count: dict[str, int] = {}
    for r in hinge:
        for c in r["robustness"][len("hinging on "):].split(", "):
            count[c] = count.get(c, 0) + 1
    often = ", ".join(f"{c} ({n})" for c, n in sorted(count.items(), key=lambda x: -x[1]))
    return [f"Stand under every choice ({len(stand)} claims): {names(stand)}.",
            *([f"Hold partly under every choice ({len(part)}): {names(part)}."] if part else []),
            f"Depend on the unstated choices ({len(hinge)} claims: {refs(hinge)}); the choices that move most "
            f"verdicts: {often or 'none'}.",
            f"Fall under every choice ({len(fall)} claims): {names(fall)}."]


def write_sensitivity_csv(rows: list[dict[str, Any]], path: str | os.PathLike) -> Path:
    """The sensitivity table as CSV (header row; readable by pandas.read_csv without arguments)."""
    import csv
    import io
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
    path = Path(path)
    _write_text(path, buf.getvalue())
    return path


# ---------------------------------------------------------------------------- report
def _write_text(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def _table(rep: Reproduction, speeds_shown) -> list[str]:
    keys = ["J", *METRIC_NAMES]
    lines = ["| V [m/s] | scheme | " + " | ".join(keys) + " |", "|---|---|" + "---|" * len(keys)]
    for v in speeds_shown:
        i = int(np.argmin(np.abs(rep.speeds - v)))
        for s, label in SCHEMES.items():
            vals = [rep.J[s][i]] + [rep.rms[s][k][i] for k in METRIC_NAMES]
            lines.append(f"| {rep.speeds[i]:g} | {label} | " + " | ".join(f"{x:.4g}" for x in vals) + " |")
    return lines


_CODE = {"reproduced": "R", "partly": "P", "not reproduced": "N"}

def usage_notes(rep: Reproduction) -> list[str]:
    """What the verdicts mean for a user of the package, with this run's numbers."""
    r, J = rep.rms, rep.J
    cf = r["c"]["combined_front"] / r["b"]["combined_front"] - 1
    ed = J["e"] / J["d"] - 1
    da = J["d"] / J["a"] - 1
    return [
        "The MR damper model, its equivalent linearization and the covariance analysis are checked against "
        "Monte-Carlo simulation of the nonlinear car (the two linearization claims); use them with confidence.",
        f"The mean-square-equivalent constant currents of schemes (d) and (e) are a weak semi-active scheme: one "
        f"current per speed, clipped where the H-infinity force is out of the damper's reach; here J(d) is "
        f"{_pct(da)} from passive. For control use the package's semi-active policies and benchmarks.",
        f"The paper's preview claims for MR dampers do not hold with the printed model and weights: with preview "
        f"the rms front combined H-infinity force changes by {_pct(cf)}, so the equivalent currents drop, and "
        f"J(e)/J(d) - 1 is only {_pct(ed)}. H-infinity itself gains from preview (claims on (c) vs (b)).",
        "Verdicts that hinge on an unstated choice (sensitivity table) are a property of the paper's gaps, not "
        "of the package; name the choice whenever quoting one of them.",
    ]


def choices_markdown(rep: Reproduction) -> list[str]:
    """The unstated choices, the sensitivity table of the verdicts and its summary (Markdown lines)."""
    ch = rep.settings.get("choices", asdict(Choices()))
    lines = ["## The paper's unstated choices", "",
             "| choice | value used (default) | alternatives judged |", "|---|---|---|"]
    for fld, what, default, alts in CHOICES:
        lines.append(f"| {what} (`{fld}`) | {default} (`{ch[fld]}`) | {'; '.join(a for a, _ in alts)} |")
    fav = rep.settings.get("favourable_choices")
    if fav:
        diff = ", ".join(f"{k} = {v}" for k, v in fav.items() if v != ch[k]) or "the defaults"
        lines += ["", f"Combination most favourable to the paper (per choice the value with the most reproduced "
                  f"verdicts, one at a time): {diff}."]
    if not rep.sensitivity:
        return lines
    names = list(dict.fromkeys(r["variant"] for r in rep.sensitivity))
    lines += ["", "## Sensitivity of the verdicts to the choices", "",
              "R reproduced, P partly, N not reproduced. Columns: " +
              "; ".join(f"{i}: {n}" for i, n in enumerate(names)) + ". "
              "The Monte-Carlo claims are recomputed only for the road generator (the other choices move the "
              "currents of (d), (e), not the model checked there).", "",
              "| # | where | claim | " + " | ".join(str(i) for i in range(len(names))) + " | robustness |",
              "|---|---|---|" + "---|" * len(names) + "---|"]
    claims_ = {}
    for r in rep.sensitivity:
        claims_.setdefault(r["claim_id"], []).append(r)
    for cid, rs in claims_.items():
        lines.append(f"| {cid} | {rs[0]['where']} | {rs[0]['claim']} | " +
                     " | ".join(_CODE[r["verdict"]] for r in rs) + f" | {rs[0]['robustness']} |")
    lines += ["", "### Summary", "", *sensitivity_summary(rep.sensitivity)]
    return lines


def _header(rep: Reproduction, counts: dict[str, int]) -> list[str]:
    st = rep.settings
    mode = st.get("mode", "custom")
    return [
        f"Mode: **{mode}** (`halfcar-gym reproduce{' --quick' if mode == 'quick' else ''}`). Analysis at "
        f"{', '.join(f'{v:g}' for v in rep.speeds)} m/s; Monte-Carlo of the nonlinear car at "
        f"{', '.join(f'{v:g}' for v in rep.mc_speeds)} m/s on {st['realizations']} random roads of "
        f"{st['duration']:g} s (after {st['transient']:g} s start-up), ISO 8608 class D road "
        f"(alpha_r = 0.45 rad/m, sigma^2 = 3e-4 m^2), seed {st['seed']}.",
        "",
        f"Verdicts: {counts['reproduced']} reproduced, {counts['partly']} partly, {counts['not reproduced']} not "
        "reproduced. A claim is *reproduced* when it holds at every speed judged, *partly* when at some speeds "
        "only (the reason names them), *not reproduced* when at none. The quick mode judges the same analysis "
        "speeds as the default; only the Monte-Carlo claims (linearization against simulation) can change "
        "with its fewer, shorter roads.",
    ]


def _md_to_html(lines: list[str]) -> str:
    """The few Markdown forms of :func:`choices_markdown` (headings, tables, paragraphs) as HTML."""
    out, in_table = [], False
    for line in lines:
        if line.startswith("|"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            if set("".join(cells)) <= set("-"):
                continue
            if not in_table:
                out.append("<table border=1 cellpadding=3>")
                in_table = True
            out.append("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in cells) + "</tr>")
            continue
        if in_table:
            out.append("</table>")
            in_table = False
        if line.startswith("#"):
            level = len(line) - len(line.lstrip("#"))
            out.append(f"<h{level}>{html.escape(line.lstrip('#').strip())}</h{level}>")
        elif line:
            out.append(f"<p>{html.escape(line)}</p>")
    if in_table:
        out.append("</table>")
    return "\n".join(out)


def write_report(rep: Reproduction, out: str | os.PathLike, figures: list[Path]) -> tuple[Path, Path, Path]:
    """``report.md``, ``report.html`` (figures embedded), ``reproduction.json``,
    ``sensitivity.csv`` and ``paper_choices.md`` in ``out``."""
    out = Path(out)
    cl = claims(rep)
    units = ", ".join(f"{k} [{u}]" for k, u in METRIC_UNITS.items())
    counts = {v: sum(c.verdict == v for c in cl) for v in ("reproduced", "partly", "not reproduced")}
    g = rep.gamma
    ch = rep.settings.get("choices", asdict(Choices()))
    head = _header(rep, counts)
    choice_md = choices_markdown(rep)
    md = [
        "# Reproduction of the paper's results (section 8)", "", *head, "",
        f"Schemes: {'; '.join(SCHEMES.values())}. Preview distance P_D = {rep.settings['preview_distance']:g} m "
        "(not printed in the paper); (b) has P_D = 0 and " +
        ("keeps the rear's wheelbase preview (Eq. 42 with t_p = 0)" if ch["rear_preview_at_zero"] else
         "no rear preview") + "; (c) adds the look-ahead. H-infinity bound Gamma = "
        f"{ch['margin']:g} Gamma_min (Gamma_min {g[:, 0].min():.3g}-{g[:, 0].max():.3g} over the speeds). "
        "Every other choice the paper leaves open is listed below with the alternatives judged.", "",
        "## What this means when you use the package", "", *[f"- {t}" for t in usage_notes(rep)], "",
        "## Verdicts", "",
        "| where | paper's claim | verdict | reason |", "|---|---|---|---|",
        *[f"| {c.where} | {c.text} | **{c.verdict}** | {c.reason}. |" for c in cl], "",
        *choice_md, "",
        f"## rms responses ({units})", "",
        *_table(rep, [v for v in (5, 10, 15, 20) if np.min(np.abs(rep.speeds - v)) < 1.01]), "",
        "## MR currents of schemes (d) and (e) [A]", "",
        "| V [m/s] | (d) front | (d) rear | (e) front | (e) rear |", "|---|---|---|---|---|",
        *[f"| {v:g} | {rep.currents['d'][i, 0]:.3f} | {rep.currents['d'][i, 1]:.3f} | "
          f"{rep.currents['e'][i, 0]:.3f} | {rep.currents['e'][i, 1]:.3f} |" for i, v in enumerate(rep.speeds)],
        "", "## Figures", "", *[f"![{p.stem}]({p.name})" for p in figures], "",
    ]
    if rep.sensitivity:
        write_sensitivity_csv(rep.sensitivity, out / "sensitivity.csv")
    _write_text(out / "paper_choices.md", "\n".join(
        ["# The paper's unstated choices and the verdicts that hinge on them", "",
         "Generated by `halfcar-gym reproduce` (out/reproduce/paper_choices.md; per-variant reasons in "
         "sensitivity.csv).", "", *head, "", *choice_md, ""]))
    md_path = out / "report.md"
    _write_text(md_path, "\n".join(md))
    body = ["<h1>Reproduction of the paper's results (section 8)</h1>",
            *[f"<p>{html.escape(t)}</p>" for t in (*head, md[2 + len(head) + 1]) if t],
            "<h2>What this means when you use the package</h2><ul>",
            *[f"<li>{html.escape(t)}</li>" for t in usage_notes(rep)],
            "</ul><h2>Verdicts</h2><table border=1 cellpadding=3><tr><th>where</th><th>paper's claim</th>"
            "<th>verdict</th><th>reason</th></tr>",
            *[f"<tr><td>{html.escape(c.where)}</td><td>{html.escape(c.text)}</td><td><b>{c.verdict}</b></td>"
              f"<td>{html.escape(c.reason)}.</td></tr>" for c in cl], "</table>", _md_to_html(choice_md)]
    for p in figures:
        data = base64.b64encode(p.read_bytes()).decode()
        body.append(f'<figure><img src="data:image/png;base64,{data}"><figcaption>{p.stem}</figcaption></figure>')
    html_path = out / "report.html"
    _write_text(html_path, "<!doctype html><html><head><meta charset='utf-8'><title>halfcar-gym reproduction"
                "</title></head><body>" + "\n".join(body) + "</body></html>")

    def plain(x):
        if isinstance(x, np.ndarray):
            return x.tolist()
        if isinstance(x, dict):
            return {k: plain(v) for k, v in x.items()}
        return x

    data = {k: plain(v) for k, v in rep.__dict__.items() if k not in ("psd", "road_psd")}
    data["claims"] = [asdict(c) for c in cl]
    data["sensitivity_summary"] = sensitivity_summary(rep.sensitivity) if rep.sensitivity else []
    json_path = out / "reproduction.json"
    _write_text(json_path, json.dumps(data))
    return md_path, html_path, json_path
