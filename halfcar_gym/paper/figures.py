"""Equivalents of the paper's Figs. 5-19 (PNG, SVG or PDF) from a :class:`~halfcar_gym.paper.claims.Reproduction`.

Analytic curves over speed for the five schemes (equivalent linearization for a, d, e; the
closed-loop frequency-domain rms for b, c), Monte-Carlo markers of the nonlinear car with their
95 % intervals (a, d, e), the road PSD against Eq. (1), the acceleration PSDs (Figs. 18-19) and the
NSGA-II front of the weights (Fig. 5).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from halfcar_gym.control.weights import plot_front
from halfcar_gym.paper.claims import SCHEMES, Reproduction
from halfcar_gym.support.figures import PNG, FigureStyle

__all__ = ["write_figures"]

_STYLE = {"a": dict(color="k", ls="-"), "b": dict(color="tab:blue", ls="--"), "c": dict(color="tab:blue", ls="-."),
          "d": dict(color="tab:red", ls="-", marker="x", ms=4),
          # dashed over (d): the two schemes' curves lie close together (Figs. 7-17)
          "e": dict(color="tab:orange", ls=(0, (5, 3)), marker="*", ms=6, zorder=3)}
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


def write_figures(rep: Reproduction, out: str | os.PathLike, *, figure: FigureStyle = PNG) -> list[Path]:
    """Equivalents of the paper's Figs. 5-19 in ``out`` (labelled axes with units, legends, titles
    that say what is plotted), in ``figure``'s format and resolution."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = []

    def save(fig, stem):
        fig.tight_layout()
        p = figure.save(fig, out, stem)
        plt.close(fig)
        paths.append(p)

    if rep.pareto:
        paths.append(plot_front(rep.pareto, figure.path(out, "fig05_pareto"), dpi=figure.dpi))
    fig, ax = plt.subplots(figsize=(6.0, 4.0))
    ax.loglog(rep.road_psd["omega"], rep.road_psd["welch"], color="0.6", label="simulated profile (Welch)")
    ax.loglog(rep.road_psd["omega"], rep.road_psd["eq1"], "k--", label="target, Eq. (1), one-sided")
    ax.set_xlabel("circular frequency [rad/s]")
    ax.set_ylabel("road PSD [m^2 s/rad]")
    ax.set_title(f"Road elevation PSD, simulated and Eq. (1), at {rep.settings['road_psd_speed']:g} m/s "
                 "(the paper's Fig. 6)", fontsize=9)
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
        what = ylabel.split(" [")[0]
        ax.set_title(f"{what[0].upper()}{what[1:]} against speed (the paper's Fig. {num})", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        save(fig, stem)
    for num, key, unit, what in ((18, "heave_acc", "(m/s^2)^2/Hz", "heave acceleration"),
                                 (19, "pitch_acc", "(rad/s^2)^2/Hz", "pitch acceleration")):
        fig, ax = plt.subplots(figsize=(6.0, 4.0))
        for s, label in SCHEMES.items():
            st = {k: v for k, v in _STYLE[s].items() if k not in ("marker", "ms")}
            # per rad/s -> per Hz (S_f = 2 pi S_omega), so that the PSD and its axis share the unit
            ax.semilogy(rep.omega / (2 * math.pi), 2 * math.pi * rep.psd[s][key], label=label, **st)
        ax.set_xlabel("frequency [Hz]")
        ax.set_ylabel(f"one-sided PSD of {key} [{unit}]")
        ax.set_title(f"One-sided PSD of the {what} at {rep.psd_speed:g} m/s (the paper's Fig. {num})", fontsize=9)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
        save(fig, f"fig{num}_{key}_psd")
    return paths
