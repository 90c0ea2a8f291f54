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

from .interrupt import on_interrupt
from .metrics import METRIC_NAMES, METRIC_UNITS

__all__ = ["Reproduction", "run", "claims", "write_report", "SCHEMES"]

SCHEMES = {
    "a": "(a) passive, MR 0 A",
    "b": "(b) H-inf without preview",
    "c": "(c) H-inf with preview",
    "d": "(d) MR, ms-equivalent of (b)",
    "e": "(e) MR, ms-equivalent of (c)",
}
PREVIEW_DISTANCE = 5.0     # [m]; not printed in the paper


@dataclass
class Reproduction:
    """Numbers behind the figures: per scheme, per speed (SI units)."""

    speeds: np.ndarray
    rms: dict[str, dict[str, np.ndarray]]          # scheme -> metric -> (S,)
    J: dict[str, np.ndarray]                       # scheme -> (S,)
    currents: dict[str, np.ndarray]                # "d"/"e" -> (S, 2) [A]
    clipped: dict[str, np.ndarray]                 # "d"/"e" -> (S, 2) bool
    target_force: dict[str, np.ndarray]            # "d"/"e" -> (S, 2) rms combined H-inf force [N]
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


def _stack(dicts: list[dict[str, float]], keys) -> dict[str, np.ndarray]:
    return {k: np.array([d[k] for d in dicts]) for k in keys}


@on_interrupt("reproduce keeps no partial results, nothing is saved; run the same command again to start over")
def run(speeds=None, *, mc_speeds=None, realizations: int = 12, duration: float = 60.0,
        transient: float = 20.0, psd_speed: float = 20.0, seed: int = 0, progress: bool = True,
        preview_distance: float = PREVIEW_DISTANCE, nsga=(24, 8)) -> Reproduction:
    """Compute every scheme at ``speeds`` [m/s] and Monte-Carlo markers at ``mc_speeds``.

    ``nsga`` = (population, generations) of the NSGA-II weight search behind Fig. 5 (the
    paper's 100 x 150 takes about an hour here; None skips the search).  It keeps no partial
    results: interrupted, it raises :class:`~halfcar_gym.interrupt.Interrupted` saying so.
    """
    from . import equivalence, hinf
    from .covariance import response_psd
    from .linearization import equivalent_linearization
    from .montecarlo import simulate_rms
    from .params import RoadParams

    speeds = np.asarray(speeds if speeds is not None else np.arange(2.0, 24.01, 2.0), dtype=float)
    mc_speeds = np.asarray(mc_speeds if mc_speeds is not None else speeds[1::2], dtype=float)
    if speeds.size == 0 or speeds.min() <= 0:
        raise ValueError(f"speeds must be positive [m/s], got {speeds}")
    keys = METRIC_NAMES
    rows = {s: [] for s in SCHEMES}
    cur = {"d": [], "e": []}
    clip = {"d": [], "e": []}
    target = {"d": [], "e": []}
    gam, cons = [], []
    lin_models: dict[str, Any] = {}
    ctrl_psd = None
    it = speeds
    if progress:
        from tqdm import tqdm
        it = tqdm(speeds, desc="analysis", unit="speed")
    for v in it:
        lin_a = equivalent_linearization(v, 0.0, 0.0)
        rows["a"].append(lin_a.rms)
        ctrl = hinf.design(v)
        gam.append((ctrl.gamma_min, ctrl.gamma))
        cl_b = hinf.closed_loop_rms(ctrl, 0.0, rear_preview=True)
        cl_c = hinf.closed_loop_rms(ctrl, preview_distance, rear_preview=True)
        rows["b"].append(cl_b.rms)
        rows["c"].append(cl_c.rms)
        row = []
        for s, pd, rp in (("d", 0.0, True), ("e", preview_distance, True)):
            eq = equivalence.equivalent_currents(v, pd, rear_preview=rp, controller=ctrl)
            rows[s].append(eq.linearization.rms)
            cur[s].append((eq.current_front, eq.current_rear))
            clip[s].append(eq.clipped)
            target[s].append(eq.target_rms)
            fc = equivalence.force_constraints(v, pd, rear_preview=rp, controller=ctrl)
            row.append([fc.mr_low_ms[k] <= fc.combined_ms[k] <= fc.mr_high_ms[k] for k in range(2)])
            if abs(v - psd_speed) < 1e-9:
                lin_models[s] = eq.linearization.model
        cons.append(row)
        if abs(v - psd_speed) < 1e-9:
            lin_models["a"] = lin_a.model
            ctrl_psd = ctrl
    if ctrl_psd is None:                       # PSD speed not on the grid: compute it there
        ctrl_psd = hinf.design(psd_speed)
        lin_models["a"] = equivalent_linearization(psd_speed, 0.0, 0.0).model
        for s, pd, rp in (("d", 0.0, True), ("e", preview_distance, True)):
            lin_models[s] = equivalence.equivalent_currents(psd_speed, pd, rear_preview=rp,
                                                            controller=ctrl_psd).linearization.model
    omega = 2 * math.pi * np.logspace(-1, np.log10(30.0), 400)
    psd = {s: {k: response_psd(lin_models[s], k, omega) for k in ("heave_acc", "pitch_acc")}
           for s in ("a", "d", "e")}
    for s, pd, rp in (("b", 0.0, True), ("c", preview_distance, True)):
        psd[s] = {k: hinf.closed_loop_psd(ctrl_psd, k, omega, preview_distance=pd, rear_preview=rp)
                  for k in ("heave_acc", "pitch_acc")}
    rms = {s: _stack(rows[s], keys + (("combined_front", "combined_rear") if s in "bc" else ()))
           for s in SCHEMES}
    from .metrics import performance_index
    J = {s: np.array([performance_index(r) for r in rows[s]]) for s in SCHEMES}
    # Monte-Carlo markers for the MR schemes (nonlinear car)
    mc_rms, mc_ci, mc_J, lin_mc = {}, {}, {}, {}
    jobs = [(s, i, float(v)) for s in ("a", "d", "e") for i, v in enumerate(mc_speeds)]
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(jobs), desc="Monte-Carlo", unit="run")
    res: dict[str, list] = {s: [] for s in ("a", "d", "e")}
    lin_rows: dict[str, list] = {s: [] for s in ("a", "d", "e")}
    for s, i, v in jobs:
        k = int(np.argmin(np.abs(speeds - v)))
        if s == "a":
            i_f, i_r = 0.0, 0.0
        elif abs(speeds[k] - v) < 1e-9:
            i_f, i_r = cur[s][k]
        else:
            eq = equivalence.equivalent_currents(v, 0.0 if s == "d" else preview_distance)
            i_f, i_r = eq.current_front, eq.current_rear
        r = simulate_rms(v, i_f, i_r, duration=duration, transient=transient, realizations=realizations,
                         seed=seed + 1000 * i)
        res[s].append(r)
        lin_rows[s].append(equivalent_linearization(v, i_f, i_r).rms)
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    for s in res:
        mc_rms[s] = _stack([r.rms for r in res[s]], keys)
        mc_ci[s] = _stack([r.ci95 for r in res[s]], keys)
        mc_J[s] = np.array([r.J for r in res[s]])
        lin_mc[s] = _stack(lin_rows[s], keys)
    # road PSD (paper Fig. 6): Welch estimate of a simulated profile against Eq. (1)
    road = RoadParams()
    from scipy.signal import welch

    from .road import ou_profile
    v6, dt6 = 20.0, 5e-3
    prof = ou_profile(np.random.default_rng(seed), 2**18, v6 * dt6, road)
    f, pxx = welch(prof, fs=1.0 / dt6, nperseg=4096)
    w6 = 2 * math.pi * f[1:]
    road_psd = {"omega": w6, "welch": pxx[1:] / (2 * math.pi),
                "eq1": 2 * road.variance / math.pi * road.alpha_r * v6 / (w6**2 + (road.alpha_r * v6) ** 2)}
    pareto = {}
    if nsga:
        from .metrics import PAPER_WEIGHTS
        from .weights import evaluate_weights, select_weights
        search = select_weights(speeds=(10.0,), preview_distance=preview_distance, population=int(nsga[0]),
                                generations=int(nsga[1]), seed=seed)
        paper = evaluate_weights(PAPER_WEIGHTS, speeds=(10.0,), preview_distance=preview_distance)
        pareto = {"objectives": search.front_objectives, "feasible": search.front_feasible,
                  "compromise": np.array(search.compromise.objectives), "paper": np.array(paper.objectives),
                  "paper_feasible": paper.feasible, "evaluations": search.evaluations,
                  "population": int(nsga[0]), "generations": int(nsga[1])}
    return Reproduction(
        pareto=pareto,
        speeds=speeds, rms=rms, J=J, currents={s: np.array(cur[s]) for s in cur},
        clipped={s: np.array(clip[s]) for s in clip}, target_force={s: np.array(target[s]) for s in target},
        mc_speeds=mc_speeds, mc_rms=mc_rms, mc_ci=mc_ci, mc_J=mc_J, lin_at_mc=lin_mc,
        psd_speed=float(psd_speed), omega=omega, psd=psd, road_psd=road_psd, gamma=np.array(gam),
        constraints=np.array(cons),
        settings={"preview_distance": preview_distance, "realizations": realizations, "duration": duration,
                  "transient": transient, "seed": seed, "road_psd_speed": v6})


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
        from .weights import plot_front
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
    if ok.all():
        return "reproduced", f"{what} at every speed ({speeds.min():g}-{speeds.max():g} m/s)"
    if not ok.any():
        return "not reproduced", f"{what} at no speed"
    good = ", ".join(f"{v:g}" for v in speeds[ok])
    return "partly", f"{what} only at {good} m/s"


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
            f"I(e) - I(d) from {np.min(ce - cd):+.2f} to {np.max(ce - cd):+.2f} A, because the rms combined "
            f"H-inf force with preview differs by {_pct(ratio)}")
    fc = r["c"]["combined_front"] > r["b"]["combined_front"]
    frr = r["c"]["combined_rear"] > r["b"]["combined_rear"]
    add("Sec. 8", "the H-inf control force with preview exceeds the force without preview", fc & frr,
        "rms combined force (c) > (b), front and rear")
    for s in ("d", "e"):
        for k, side in ((0, "front"), (1, "rear")):
            ach = r[s]["force_" + side]
            tgt = rep.target_force[s][:, k]
            match = np.abs(ach / tgt - 1) < 0.01
            short = ~match & rep.clipped[s][:, k]
            add(f"Fig. {9 + k}", f"MR force of scheme ({s}) agrees with the H-inf force, {side}", match,
                "rms MR force within 1 % of the H-inf combined force",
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
    add("Fig. 15", "rear stroke: H-inf without preview worse than passive", r["b"][k] > r["a"][k], "rms(b) > rms(a)")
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
    add("Fig. 17", "rear road holding: H-inf without preview only marginally better than passive",
        (r["b"][k] < r["a"][k]) & (r["b"][k] > 0.9 * r["a"][k]), "0.9 rms(a) < rms(b) < rms(a)",
        f"b/a - 1: {_pct(r['b'][k] / r['a'][k] - 1)}")
    w = rep.omega
    pa = rep.psd["a"]["heave_acc"]
    peaks = np.flatnonzero((pa[1:-1] > pa[:-2]) & (pa[1:-1] > pa[2:])) + 1
    peaks = np.sort(peaks[np.argsort(pa[peaks])[::-1][:4]])      # the four predominant ones
    above = [f"{w[i] / (2 * math.pi):.2f} Hz: " + ",".join(s for s in "bcde" if rep.psd[s]["heave_acc"][i] >= pa[i])
             for i in peaks]
    below = all(txt.endswith(": ") for txt in above)
    out.append(Claim("Fig. 18", "heave acceleration PSD of (b)-(e) below passive at the predominant frequencies",
                     "reproduced" if below else "not reproduced",
                     f"schemes at or above (a) at its four peaks ({rep.psd_speed:g} m/s): " + "; ".join(above)))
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


def write_report(rep: Reproduction, out: str | os.PathLike, figures: list[Path]) -> tuple[Path, Path, Path]:
    """``report.md``, ``report.html`` (figures embedded) and ``reproduction.json`` in ``out``."""
    out = Path(out)
    cl = claims(rep)
    units = ", ".join(f"{k} [{u}]" for k, u in METRIC_UNITS.items())
    counts = {v: sum(c.verdict == v for c in cl) for v in ("reproduced", "partly", "not reproduced")}
    g = rep.gamma
    md = [
        "# Reproduction of the paper's results (section 8)", "",
        f"Schemes: {'; '.join(SCHEMES.values())}. Preview distance P_D = {rep.settings['preview_distance']:g} m "
        "(not printed in the paper); (b) has P_D = 0 but, as Eq. (42) with t_p = 0, keeps the rear's wheelbase "
        "preview; (c) adds the look-ahead. H-infinity bound Gamma = 1.1 Gamma_min "
        f"(Gamma_min {g[:, 0].min():.3g}-{g[:, 0].max():.3g} over the speeds). Monte-Carlo: nonlinear car, "
        f"{rep.settings['realizations']} roads x {rep.settings['duration']:g} s after "
        f"{rep.settings['transient']:g} s, markers with 95 % intervals.", "",
        f"Verdicts: {counts['reproduced']} reproduced, {counts['partly']} partly, "
        f"{counts['not reproduced']} not reproduced.", "",
        "| where | paper's claim | verdict | reason |", "|---|---|---|---|",
        *[f"| {c.where} | {c.text} | **{c.verdict}** | {c.reason} |" for c in cl], "",
        f"## rms responses ({units})", "",
        *_table(rep, [v for v in (5, 10, 15, 20) if np.min(np.abs(rep.speeds - v)) < 1.01]), "",
        "## MR currents of schemes (d) and (e) [A]", "",
        "| V [m/s] | (d) front | (d) rear | (e) front | (e) rear |", "|---|---|---|---|---|",
        *[f"| {v:g} | {rep.currents['d'][i, 0]:.3f} | {rep.currents['d'][i, 1]:.3f} | "
          f"{rep.currents['e'][i, 0]:.3f} | {rep.currents['e'][i, 1]:.3f} |" for i, v in enumerate(rep.speeds)],
        "", "## Figures", "", *[f"![{p.stem}]({p.name})" for p in figures], "",
    ]
    md_path = out / "report.md"
    _write_text(md_path, "\n".join(md))
    body = [f"<h1>Reproduction of the paper's results (section 8)</h1><p>{html.escape(md[2])}</p>",
            f"<p>{html.escape(md[4])}</p><table border=1 cellpadding=3><tr><th>where</th><th>paper's claim</th>"
            "<th>verdict</th><th>reason</th></tr>",
            *[f"<tr><td>{html.escape(c.where)}</td><td>{html.escape(c.text)}</td><td><b>{c.verdict}</b></td>"
              f"<td>{html.escape(c.reason)}</td></tr>" for c in cl], "</table>"]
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
    json_path = out / "reproduction.json"
    _write_text(json_path, json.dumps(data))
    return md_path, html_path, json_path
