"""The numbers of the pages' one-off studies, written from their stored outputs.

Each study has a folder under ``docs/results`` with the outputs of the commands or the script
that ran it; :data:`BLOCKS` maps ``folder -> {name: render(folder path)}``, the page's generated
blocks ``<folder>/<name>`` (:mod:`halfcar_gym.evaluation.pages`):

* ``comfort`` (docs/comfort.md): ``halfcar-gym analyze --json`` and ``halfcar-gym simulate --json``
  at 10 m/s with both dampers at 0 A and at 1.5 A (``analyze_<I>A.json``, ``simulate_<I>A.json``)
  and ``spectra.json`` (the band split, the seat row and the weightings' discretisation error of
  the equivalent-linear models, written by ``spectra.py`` there);
* ``identification`` (docs/analysis.md): ``identification.json``, the damper identification
  study of ``run.py`` there;
* ``nsga`` (docs/analysis.md, docs/nsga_coding.md): ``paper-budget/weights.json``, ``halfcar-gym
  weights`` at the paper's population and generations, and ``compare.json``, the real and the
  binary coding compared by ``compare.py`` there;
* ``notes`` (docs/model_notes.md): ``notes.json``, the damper's Fig. 3 test and the
  linearization's cost, written by ``run.py`` there.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from halfcar_gym.analysis.verification import acceptance

__all__ = ["BLOCKS", "hard_damping_table", "band_table", "seat_sentence", "accuracy_sentence",
           "discretization_sentence", "identification_paragraph", "nsga_paragraph", "nsga_coding_comparison",
           "damper_sentence",
           "linearization_sentence"]

_ROWS = (("heave_acc", "m/s^2"), ("heave_acc_wk", "m/s^2"), ("pitch_acc", "rad/s^2"), ("pitch_acc_we", "rad/s^2"))


def _read(folder: Path, name: str) -> Any:
    path = folder / name
    if not path.is_file():
        raise ValueError(f"{path} is missing: the module docstring of halfcar_gym.evaluation.studies says "
                         "which command or script writes it")
    return json.loads(path.read_text())


def _runs(folder: Path) -> tuple[list[dict], list[dict]]:
    """The analysis and the Monte-Carlo outputs at 0 A and 1.5 A."""
    ana = [_read(folder, f"analyze_{c}A.json")[0] for c in ("0", "1.5")]
    sim = [_read(folder, f"simulate_{c}A.json") for c in ("0", "1.5")]
    return ana, sim


def _change(a: float, b: float) -> str:
    return f"{100.0 * (b / a - 1.0):+.0f} %".replace("+-", "-")


def hard_damping_table(folder: str | Path) -> str:
    """Analysis and Monte-Carlo rms at 0 A and 1.5 A with their changes, and J."""
    ana, sim = _runs(Path(folder))
    lines = ["| quantity | analysis 0 A | analysis 1.5 A | change | Monte-Carlo 0 A | Monte-Carlo 1.5 A | change |",
             "|---|---|---|---|---|---|---|"]
    for k, unit in _ROWS:
        a0, a1 = ana[0]["rms"][k], ana[1]["rms"][k]
        s0, s1 = sim[0]["rms"][k], sim[1]["rms"][k]
        lines.append(f"| {k} [{unit}] | {a0:.3f} | {a1:.3f} | {_change(a0, a1)} | {s0:.3f} ± {sim[0]['ci95'][k]:.3f} | "
                     f"{s1:.3f} ± {sim[1]['ci95'][k]:.3f} | {_change(s0, s1)} |")
    lines.append(f"| J (Eq. 26) | {ana[0]['J']:.3f} | {ana[1]['J']:.3f} | {_change(ana[0]['J'], ana[1]['J'])} | "
                 f"{sim[0]['J']:.3f} | {sim[1]['J']:.3f} | {_change(sim[0]['J'], sim[1]['J'])} |")
    lines += ["", f"(The ± values are the 95 % half-widths over {sim[0]['realizations']} roads of "
                  f"{sim[0]['duration']:g} s after {sim[0]['transient']:g} s.)"]
    return "\n".join(lines) + "\n"


def band_table(folder: str | Path) -> str:
    """The heave acceleration's mean square per band, unweighted and Wk-weighted, at 0 A and 1.5 A."""
    s = _read(Path(folder), "spectra.json")
    lines = ["| band | ms 0 A | ms 1.5 A | Wk-weighted ms 0 A | Wk-weighted ms 1.5 A |", "|---|---|---|---|---|"]
    for i, band in enumerate(s["bands"]):
        lines.append(f"| {band} | {s['band_ms']['0'][i]:.3f} | {s['band_ms']['1.5'][i]:.3f} | "
                     f"{s['band_ms_wk']['0'][i]:.3f} | {s['band_ms_wk']['1.5'][i]:.3f} |")
    lines += ["", f"(From `covariance.response_psd` of the equivalent-linear models at {s['speed']:g} m/s, integrated "
                  "over each band in [(m/s^2)^2].)"]
    return "\n".join(lines) + "\n"


def seat_sentence(folder: str | Path) -> str:
    """The Wk-weighted vertical acceleration at the seat points, at 0 A / 1.5 A."""
    s = _read(Path(folder), "spectra.json")
    parts = []
    for i, x in enumerate(s["seats_m"]):
        where = "at the c.g." if x == 0 else f"{abs(x):g} m {'ahead of' if x > 0 else 'behind'} the c.g."
        parts.append(f"{where} {s['seat_rms_wk']['0'][i]:.3f} / {s['seat_rms_wk']['1.5'][i]:.3f} m/s^2")
    return ("By the analysis, at 0 A / 1.5 A, the Wk-weighted vertical acceleration is " + "; ".join(parts) + ".\n")


def accuracy_sentence(folder: str | Path) -> str:
    """The analysis against Monte-Carlo at 0 A for the weighted channels, with the acceptance."""
    ana, sim = _runs(Path(folder))
    parts = []
    for k in ("heave_acc_wk", "pitch_acc_we"):
        gap = ana[0]["rms"][k] / sim[0]["rms"][k] - 1.0
        half = sim[0]["ci95"][k] / sim[0]["rms"][k]
        ok = abs(gap) <= acceptance(k) + half
        parts.append(f"{100.0 * gap:+.1f} % for `{k}` (± {100.0 * half:.1f} %; {'within' if ok else 'outside'} "
                     f"{100.0 * acceptance(k):.0f} % plus the half-width)")
    return (f"Analysis against the stored Monte-Carlo run at {sim[0]['speed']:g} m/s, 0 A: " + "; ".join(parts)
            + ".\n")


def discretization_sentence(folder: str | Path) -> str:
    """The largest error of the discretised weightings against the continuous ones."""
    e = _read(Path(folder), "spectra.json")["discretization_error"]
    worst = {f: max(v[f] for v in e.values()) for f in ("20", "80")}
    return (f"the discrete one is off by at most {100.0 * worst['20']:.2g} % up to 20 Hz and "
            f"{100.0 * worst['80']:.2g} % up to 80 Hz (`comfort.discretization_error`, Wk and We).\n")


def identification_paragraph(folder: str | Path) -> str:
    """The damper identification study: what the fits recover, and what bounds beta."""
    r = _read(Path(folder), "identification.json")
    d, e = r["cases"]["default"], r["cases"]["extended"]
    nine = max(abs(v) for k, v in d["relative_error"].items() if k != "beta")
    ten = max(abs(v) for v in e["relative_error"].values())
    bias = [abs(r["model_error"][k]["relative_error"]["beta"]) for k in ("default", "extended")]
    return (f"With the default tests ({d['seconds_per_current']:.1f} s per current) and white noise of "
            f"{100 * d['noise']:g} % of the rms force, nine parameters come back within {100 * nine:.2g} % "
            f"({d['cpu_seconds']:.0f} s); beta does not ({100 * abs(d['relative_error']['beta']):.0f} % off): it "
            f"enters only as the loading / unloading asymmetry gamma +- beta with beta / gamma = "
            f"{100 * r['beta_over_gamma']:.1f} %, and its Cramer-Rao standard error for these records is "
            f"{100 * d['standard_error']['beta']:.0f} % (gamma + beta is recovered within "
            f"{100 * abs(d['gamma_plus_beta_error']):.2g} %). With the extended tests "
            f"({e['seconds_per_current']:.1f} s per current, strokes <= 25 mm) and load-cell-grade noise of "
            f"{100 * e['noise']:g} %, the bound on beta is {100 * e['standard_error']['beta']:.2g} % and all ten "
            f"parameters come back within {100 * ten:.2g} % ({e['cpu_seconds']:.0f} s). A model error as small as "
            f"n = {r['model_error']['default']['n']:g} in the exponent biases beta by {100 * min(bias):.0f}-"
            f"{100 * max(bias):.0f} % (default and extended tests, noise-free), so a beta from real records "
            "means little.\n")


def _num(x: float) -> str:
    """A number with three significant digits, as a reader writes it (4330, 0.719, 8.79e-4)."""
    a = abs(x)
    if 100 <= a < 1e5:
        return f"{x:.0f}" if a >= 1000 else f"{x:.3g}"
    t = f"{x:.2e}" if 0 < a < 1e-2 or a >= 1e5 else f"{x:.3g}"
    return t.replace("e-0", "e-").replace("e+0", "e").replace("e+", "e")


def nsga_paragraph(folder: str | Path) -> str:
    """The NSGA-II weight search at the paper's budget: the front, its compromise and the paper's rho."""
    r = _read(Path(folder), "paper-budget/weights.json")
    n = sum(bool(f) for f in r["feasible"])
    cw = r["compromise_weights"]
    rho = ", ".join(_num(cw[k]) for k in r["weight_names"])
    c, p = r["compromise"], r["paper"]
    dominating = sum(all(x <= y for x, y in zip(o, p)) and any(x < y for x, y in zip(o, p))
                     for o, ok in zip(r["objectives"], r["feasible"]) if ok)
    feasible = f"all {n}" if n == len(r["feasible"]) else f"{n} of {len(r['feasible'])}"
    plural = dominating > 1
    who = ("no feasible member of the front dominates them" if dominating == 0 else
           f"{dominating} feasible member{'s' if plural else ''} of the front dominate{'' if plural else 's'} them")
    speeds = ", ".join(f"{v:g}" for v in r["speeds"])
    verdict = "satisfy" if r["paper_feasible"] else "violate"
    return (f"`halfcar-gym weights` with population {r['population']}, {r['generations']} generations, design "
            f"speed {speeds} m/s, P_D = {r['preview_distance']:g} m, seed {r['seed']}: {r['evaluations']} "
            f"closed-loop evaluations; {feasible} members of the final front satisfy (39)-(40). The compromise "
            f"(nearest to the ideal point after normalising the front) is rho3..rho8 = ({rho}): "
            f"J1 {_num(c[0])} (m/s^2)^2 against the paper's rho's {_num(p[0])}, strokes J3 + J4 {_num(c[1])} "
            f"against {_num(p[1])} m^2, tyres J5 + J6 {_num(c[2])} against {_num(p[2])} m^2. The paper's rho "
            f"{verdict} (39)-(40) in this loop; {who}.\n")


def nsga_coding_comparison(folder: str | Path) -> str:
    """The real- and the binary-coded NSGA-II fronts compared (``compare.json`` of ``compare.py``)."""
    c = _read(Path(folder), "compare.json")
    r, b = c["runs"]["real"], c["runs"]["binary"]

    def row(name, run):
        comp = ", ".join(f"{x:.3g}" for x in run["compromise_over_paper"])
        best = ", ".join(f"{x:.3g}" for x in run["best_over_paper"]) if run["best_over_paper"] else "-"
        return (f"| {name} | {run['evaluations']} | {run['feasible']} of {run['front_size']} | "
                f"{run['hypervolume']:.4g} | {100 * run['dominated_by_other']:.0f} % | {comp}"
                f"{'' if run['compromise_feasible'] else ' (violates 39-40)'} | {best} |")

    def command(run, coding):
        bits = f" --bits {run['bits']}" if run["bits"] else ""
        return (f"    halfcar-gym weights --coding {coding}{bits} --population {run['population']} --generations "
                f"{run['generations']} --seed {run['seed']} --out docs/results/nsga/{coding}")

    speeds = ", ".join(f"{v:g}" for v in c["speeds"])
    better = "real" if r["hypervolume"] > b["hypervolume"] else "binary"
    return "\n".join([
        f"Both runs: population {r['population']}, {r['generations']} generations, seed {r['seed']}, the defaults "
        f"otherwise ({speeds} m/s, P_D = {c['preview_distance']:g} m, H-infinity filter with the paper's R); binary "
        f"with {b['bits']} bits per weight. Hypervolume of the feasible members against the reference point "
        f"{', '.join(f'{x:.3g}' for x in c['reference_point'])} (1.1 x the largest over both fronts).", "",
        "| coding | evaluations | feasible on the front | hypervolume | dominated by the other | "
        "compromise / paper's (J1, J3+J4, J5+J6) | best of each objective / paper's |",
        "|---|---|---|---|---|---|---|", row("real (default)", r), row(f"binary, {b['bits']} bits", b), "",
        f"At this budget the {better}-coded front has the larger hypervolume.", "", "The commands:", "",
        command(r, "real"), command(b, "binary"), "    python docs/results/nsga/compare.py", ""])


def damper_sentence(folder: str | Path) -> str:
    """The damper's peak forces and dissipated energies in the test of Fig. 3."""
    d = _read(Path(folder), "notes.json")["damper"]
    f, e = d["peak_force"], d["energy_per_cycle"]
    return (f"The damper model with the printed parameters gives peak forces of {f[0]:.0f} N ({d['currents'][0]:g} A) "
            f"to {f[-1]:.0f} N ({d['currents'][-1]:g} A) in the test of Fig. 3, with {min(e):.0f}-{max(e):.0f} J "
            "dissipated per cycle.\n")


def linearization_sentence(folder: str | Path) -> str:
    """The covariance evaluations the equivalent linearization needs over the speed-current grid."""
    r = _read(Path(folder), "notes.json")["linearization"]
    ok = "converges" if all(r["converged"]) else "does not always converge"
    return (f"Anderson acceleration {ok} in at most {max(r['iterations'])} covariance evaluations over "
            f"{min(r['speeds']):g}-{max(r['speeds']):g} m/s and [{min(r['currents']):g}, "
            f"{max(r['currents']):g}]^2 A.\n")


BLOCKS: dict[str, dict[str, Callable[[str | Path], str]]] = {
    "comfort": {"hard-damping": hard_damping_table, "bands": band_table, "seats": seat_sentence,
                "accuracy": accuracy_sentence, "discretization": discretization_sentence},
    "identification": {"summary": identification_paragraph},
    "nsga": {"paper-budget": nsga_paragraph, "coding": nsga_coding_comparison},
    "notes": {"damper": damper_sentence, "linearization": linearization_sentence},
}
