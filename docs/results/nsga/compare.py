"""Compare the NSGA-II fronts of the real coding and of the paper's binary coding (docs/nsga_coding.md).

Reads ``real/weights.json`` and ``binary/weights.json`` beside this file, written by

    halfcar-gym weights --coding real   --population P --generations G --seed 0 --out docs/results/nsga/real
    halfcar-gym weights --coding binary --population P --generations G --seed 0 --out docs/results/nsga/binary

and writes ``compare.json`` (hypervolumes, coverage, compromises) and ``compare.png`` (the two
fronts in three projections); ``halfcar-gym pages`` writes the page's table from compare.json.
Objectives are divided by those of the paper's rho evaluated alike (1 = as good as the paper's
weights); the hypervolume of each front's feasible members is taken against the reference point
1.1 x the largest normalised objective over both fronts (pymoo's HV).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from pymoo.indicators.hv import HV

from halfcar_gym.support.files import write_atomic

HERE = Path(__file__).resolve().parent
CODINGS = ("real", "binary")
OBJECTIVES = ("J1 (heave acceleration)", "J3 + J4 (strokes)", "J5 + J6 (tyre deflections)")


def _dominates(a, b) -> bool:
    return bool(np.all(a <= b) and np.any(a < b))


def compare() -> dict:
    runs = {c: json.loads((HERE / c / "weights.json").read_text()) for c in CODINGS}
    paper = np.asarray(runs["real"]["paper"], dtype=float)
    fronts = {c: np.asarray(r["objectives"], dtype=float)[np.asarray(r["feasible"], dtype=bool)] / paper
              for c, r in runs.items()}
    ref = 1.1 * np.max(np.vstack(list(fronts.values())), axis=0)
    hv = HV(ref_point=ref)
    out = {"reference_point": ref.tolist(), "paper_objectives": paper.tolist(), "speeds": runs["real"]["speeds"],
           "preview_distance": runs["real"]["preview_distance"], "runs": {}}
    for c, r in runs.items():
        other = fronts[CODINGS[1 - CODINGS.index(c)]]
        f = fronts[c]
        covered = [any(_dominates(o, x) for o in other) for x in f]
        out["runs"][c] = {
            "coding": r.get("coding", c), "bits": r.get("bits"), "population": r["population"],
            "generations": r["generations"], "seed": r["seed"], "evaluations": r["evaluations"],
            "front_size": len(r["objectives"]), "feasible": int(np.sum(r["feasible"])),
            "hypervolume": float(hv(f)) if len(f) else 0.0,
            "dominated_by_other": float(np.mean(covered)) if len(f) else float("nan"),
            "compromise_over_paper": (np.asarray(r["compromise"]) / paper).tolist(),
            "compromise_feasible": r["compromise_feasible"], "compromise_weights": r["compromise_weights"],
            "best_over_paper": f.min(axis=0).tolist() if len(f) else None}
    if runs["real"]["paper"] != runs["binary"]["paper"]:
        raise ValueError("the two runs evaluate the paper's rho differently: not the same settings")
    return out


def plot(path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = {c: json.loads((HERE / c / "weights.json").read_text()) for c in CODINGS}
    paper = np.asarray(runs["real"]["paper"], dtype=float)
    fig, axes = plt.subplots(1, 3, figsize=(12, 4))
    pairs = ((0, 1), (0, 2), (1, 2))
    style = {"real": dict(color="tab:blue", marker="o"), "binary": dict(color="tab:orange", marker="^")}
    for ax, (i, j) in zip(axes, pairs):
        for c, r in runs.items():
            f = np.asarray(r["objectives"], dtype=float) / paper
            ok = np.asarray(r["feasible"], dtype=bool)
            label = "real coding (SBX, PM)" if c == "real" else f"binary coding, {r['bits']} bits (UX, bit flip)"
            ax.scatter(f[ok, i], f[ok, j], s=18, alpha=0.75, label=label, **style[c])
            comp = np.asarray(r["compromise"]) / paper
            ax.scatter(comp[i], comp[j], s=110, edgecolor="k", zorder=3, **style[c])
        ax.scatter(1.0, 1.0, marker="*", s=160, color="k", zorder=4, label="paper's rho")
        ax.set_xlabel(OBJECTIVES[i] + " / paper's")
        ax.set_ylabel(OBJECTIVES[j] + " / paper's")
    r = runs["real"]
    axes[0].legend(fontsize=7)
    fig.suptitle(f"NSGA-II fronts (feasible members; large markers: compromises), {r['population']} x "
                 f"{r['generations']}, seed {r['seed']}, {', '.join(f'{v:g}' for v in r['speeds'])} m/s, "
                 f"P_D = {r['preview_distance']:g} m")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)



if __name__ == "__main__":
    result = compare()
    write_atomic(HERE / "compare.json", json.dumps(result, indent=1))
    plot(HERE / "compare.png")
    print(json.dumps({k: {m: v[m] for m in ("hypervolume", "feasible", "compromise_over_paper")}
                      for k, v in result["runs"].items()}, indent=1))
