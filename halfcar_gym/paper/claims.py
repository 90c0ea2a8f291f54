"""The paper's claims of section 8 and its conclusions, the choices it leaves open, and the verdicts.

Schemes (paper section 8):
(a) passive: MR dampers at 0 A; (b) H-infinity active control without preview (P_D = 0; as in
Eq. (42) with t_p = 0 the rear still uses the front's road over the wheelbase delay); (c)
H-infinity with P_D = 5 m look-ahead (and the rear's wheelbase preview);
(d) MR dampers at the currents whose linearized mean-square force equals (b)'s combined force;
(e) the same for (c).  :class:`Reproduction` holds their numbers (computed by
:func:`halfcar_gym.paper.reproduce.run`); :func:`claims` compares each qualitative statement of the
paper with them and gives a verdict with the reason; :func:`sensitivity_table` judges every claim
again under each alternative of the unstated :class:`Choices`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from halfcar_gym.physics.metrics import METRIC_NAMES
from halfcar_gym.physics.params import PREVIEW_DISTANCE  # [m]; not printed in the paper

__all__ = ["SCHEMES", "PREVIEW_DISTANCE", "Choices", "CHOICES", "MC_ONLY_CHOICES", "FAVOURABLE", "Reproduction",
           "Claim", "variants", "claims", "percent_range", "favourable_choices", "sensitivity_table",
           "sensitivity_summary", "LINEARIZATION_GROUPS", "linearization_errors"]

SCHEMES = {
    "a": "(a) passive, MR 0 A",
    "b": "(b) H-inf without preview",
    "c": "(c) H-inf with preview",
    "d": "(d) MR, ms-equivalent of (b)",
    "e": "(e) MR, ms-equivalent of (c)",
}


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
    matched_share: of its mean square, "all" or the "road"-driven share only (without the
    filter's measurement-noise share);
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
    matched_share: str = "all"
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
    ("matched_share", "share of that force's mean square matched", "all of it, the filter's measurement-noise share "
     "included (R read in SI units)", (("road-driven share only", "road"),)),
    ("road_source", "Monte-Carlo road generator", "exact Ornstein-Uhlenbeck (AR(1)) samples",
     (("Eq. (43) cosine-sum road", "cosine"),)),
)
MC_ONLY_CHOICES = ("road_source",)        # choices that change only the Monte-Carlo markers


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
    noise_share: dict[str, np.ndarray] = field(default_factory=dict)  # "b"/"c" -> (S, 2): measurement
    #                                                the noise's share of the combined force's mean square
    alternatives: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)   # variant -> "currents_d",
    #                                                "currents_e", "clipped_d", "clipped_e" under that choice
    settings: dict[str, Any] = field(default_factory=dict)
    sensitivity: list[dict[str, Any]] = field(default_factory=list)   # rows of sensitivity_table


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


def percent_range(x: np.ndarray) -> str:
    """The range of the relative changes ``x`` as signed percentages, "-12% to +3%"."""
    return f"{np.min(x):+.0%} to {np.max(x):+.0%}"


#: the linearization claims' groups of metrics and their tolerances against Monte-Carlo
LINEARIZATION_GROUPS = (("forces", ("force_front", "force_rear"), 0.12),
                        ("strokes, tyres, accelerations", tuple(m for m in METRIC_NAMES if "force" not in m), 0.08))


def linearization_errors(rep: Reproduction) -> dict[str, tuple[np.ndarray, np.ndarray, float]]:
    """Per group of :data:`LINEARIZATION_GROUPS`: the relative errors |lin / MC - 1| and the relative
    95 % half-widths of Monte-Carlo, each (scheme, metric, MC speed), and the group's tolerance."""
    out = {}
    for group, keys, tol in LINEARIZATION_GROUPS:
        errs = np.array([[np.abs(rep.lin_at_mc[s][k] / rep.mc_rms[s][k] - 1) for k in keys] for s in rep.mc_rms])
        ci = np.array([[rep.mc_ci[s][k] / rep.mc_rms[s][k] for k in keys] for s in rep.mc_rms])
        out[group] = (errs, ci, tol)
    return out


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
        extra = (f"I(e) - I(d) lies between {np.min(ce - cd):+.2f} and {np.max(ce - cd):+.2f} A, because the rms "
                 f"matched H-inf force with preview differs from the one without by {percent_range(ratio)}")
        low = rep.clipped["d"][:, k] & (cd <= 1e-12)      # (d)'s force below what 0 A gives
        if low.any():
            extra += (f"; (d)'s {side} current is clipped at 0 A at {int(low.sum())} of {len(v)} speeds "
                      f"({', '.join(f'{x:g}' for x in v[low])} m/s), where I(e) > I(d) holds for any I(e) > 0 "
                      "and says nothing of the matching")
        add(f"Fig. {7 + k}", f"{side} current matching H-inf with preview exceeds that without preview",
            ce > cd + 1e-6, "I(e) > I(d)", extra)
    for force, reading in (("combined", "combined force U + damper force"), ("force", "actuator force U alone")):
        up = [r["c"][f"{force}_{k}"] > r["b"][f"{force}_{k}"] for k in ("front", "rear")]
        add("Sec. 8", f"the H-inf control force with preview exceeds the force without preview (read as the "
            f"{reading})", up[0] & up[1], f"rms {reading} of (c) > (b), front and rear",
            f"front {percent_range(r['c'][force + '_front'] / r['b'][force + '_front'] - 1)}, "
            f"rear {percent_range(r['c'][force + '_rear'] / r['b'][force + '_rear'] - 1)}")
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
        f"J(d)/J(a) - 1: {percent_range(J['d'] / J['a'] - 1)}, J(e)/J(a) - 1: {percent_range(J['e'] / J['a'] - 1)}")
    add("Fig. 11", "MR does not measure up to H-inf (d worse than b, e worse than c)",
        (J["d"] > J["b"]) & (J["e"] > J["c"]), "J(d) > J(b) and J(e) > J(c)")
    add("Fig. 11", "MR with preview-equivalent currents beats MR without (e better than d)", J["e"] < J["d"],
        "J(e) < J(d)", f"J(e)/J(d) - 1: {percent_range(J['e'] / J['d'] - 1)}")
    add("Fig. 11", "H-inf with preview much better than without (c vs b)", J["c"] < 0.9 * J["b"],
        "J(c) more than 10 % below J(b)", f"J(c)/J(b) - 1: {percent_range(J['c'] / J['b'] - 1)}")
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
        f"d/b - 1: {percent_range(r['d'][k] / r['b'][k] - 1)}, e/c - 1: {percent_range(r['e'][k] / r['c'][k] - 1)}")
    k = "tire_rear"
    add("Fig. 17", "rear road holding: MR without preview better than H-inf without preview",
        r["d"][k] < r["b"][k], "rms(d) < rms(b)")
    for b, reading in _B_READINGS:
        add("Fig. 17", f"rear road holding: H-inf without preview only marginally better than passive ({reading})",
            (r[b][k] < r["a"][k]) & (r[b][k] > 0.9 * r["a"][k]), f"0.9 rms(a) < rms({b}) < rms(a)",
            f"{b}/a - 1: {percent_range(r[b][k] / r['a'][k] - 1)}")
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
    for group, (errs, ci, tol) in linearization_errors(rep).items():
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
        "E[CF^2] between the mean-square MR forces at 0 A and at 1.5 A, front and rear, (b) and (c)")
    return out


# ---------------------------------------------------------------------------- sensitivity
FAVOURABLE = "most favourable to the paper"
_SCORE = {"reproduced": 1.0, "partly": 0.5, "not reproduced": 0.0}


def _score(rep: Reproduction) -> float:
    return sum(_SCORE[c.verdict] for c in claims(rep))


def favourable_choices(results: dict[str, Reproduction], base: Choices) -> Choices:
    """Per choice, the value (default or alternative) whose one-at-a-time verdicts score best
    (reproduced 1, partly 0.5); ties keep the default."""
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
