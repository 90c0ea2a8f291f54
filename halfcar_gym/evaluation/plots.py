"""The figures of a benchmark folder, from its cell records (PNG)."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from halfcar_gym.evaluation.scenarios import NOMINAL
from halfcar_gym.physics.metrics import COMFORT_METRIC_UNITS, METRIC_UNITS
from halfcar_gym.support.figures import PNG, FigureStyle

from .cells import BOUND_POLICY, record_scenario
from .tables import ROBUSTNESS_METRICS

__all__ = ["plot_grid", "plot_robustness"]


def plot_grid(records: Sequence[dict[str, Any]], out: str | os.PathLike, *,
              bounds: Sequence[dict[str, Any]] = (), figure: FigureStyle = PNG) -> list[Path]:
    """PNG figures of J and of every metric against speed, one line per policy, 95 % bands;
    ``bounds`` (clairvoyant cells, :func:`~halfcar_gym.evaluation.tables.bound_cells`) shade the
    region of J below the bound."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt


    out = Path(out)
    by_policy: dict[str, list[dict[str, Any]]] = {}
    for r in records:
        by_policy.setdefault(r["cell"]["policy"], []).append(r)
    paths = []
    for key, unit in [("J", "-"), *METRIC_UNITS.items(), *COMFORT_METRIC_UNITS.items()]:
        if key != "J" and not any(key in r["rms"] for r in records):
            continue                    # comfort metrics of cells written before they existed
        fig, ax = plt.subplots(figsize=(6.4, 4.2))
        colors = plt.get_cmap("tab20").colors
        for k, (name, recs) in enumerate(sorted(by_policy.items())):
            recs = sorted((r for r in recs if key == "J" or key in r["rms"]), key=lambda r: r["cell"]["speed"])
            v = np.array([r["cell"]["speed"] for r in recs])
            y = np.array([r["J"] if key == "J" else r["rms"][key] for r in recs])
            h = np.array([r["J_ci95"] if key == "J" else r["ci95"][key] for r in recs])
            line, = ax.plot(v, y, marker="os^Dv"[k % 5], ms=3, ls=("-", "--", "-.")[k % 3],
                            color=colors[(2 * k) % 20 + (k // 10) % 2], label=name)
            ax.fill_between(v, y - h, y + h, color=line.get_color(), alpha=0.2, lw=0)
        if key == "J" and bounds:
            b = sorted(bounds, key=lambda r: r["cell"]["speed"])
            v = np.array([r["cell"]["speed"] for r in b])
            y, h = np.array([r["J"] for r in b]), np.array([r["J_ci95"] for r in b])
            ax.fill_between(v, 0.0, y - h, facecolor="none", edgecolor="0.75", hatch="///", lw=0,
                            label="below the clairvoyant bound")
            ax.fill_between(v, y - h, y + h, color="0.35", alpha=0.45, lw=0, label="the bound's 95 % interval")
            ax.plot(v, y, color="k", lw=1.2, label=f"{BOUND_POLICY} (upper estimate of the optimum)")
            ax.set_ylim(bottom=0.0)
        ax.set_xlabel("speed V [m/s]")
        ax.set_ylabel("J (Eq. 26) [-]" if key == "J" else f"rms {key} [{unit}]")
        ax.set_title("Performance index J (Eq. 26) against speed" if key == "J" else f"rms {key} against speed",
                     fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
        fig.tight_layout()
        path = figure.save(fig, out, f"benchmark_{key}")
        plt.close(fig)
        paths.append(path)
    return paths


def plot_robustness(records: Sequence[dict[str, Any]], out: str | os.PathLike, *,
                    figure: FigureStyle = PNG) -> Path:
    """``robustness.png``: bars of J and of the rms heave_acc_wk per policy (groups) and scenario
    (colours), one row of panels per speed, 95 % intervals as error bars."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cells = {(r["cell"]["policy"], r["cell"]["speed"], record_scenario(r)): r for r in records}
    speeds = sorted({k[1] for k in cells})
    scen = sorted({k[2] for k in cells}, key=lambda n: (n != NOMINAL, n))
    policies = sorted({k[0] for k in cells})
    fig, axes = plt.subplots(len(speeds), 2, figsize=(11.0, 3.2 * len(speeds)), squeeze=False)
    width = 0.8 / len(scen)
    colors = plt.get_cmap("tab10").colors
    for i, v in enumerate(speeds):
        for j, key in enumerate(ROBUSTNESS_METRICS):
            ax = axes[i, j]
            for k, sc in enumerate(scen):
                x, y, h = [], [], []
                for n, p in enumerate(policies):
                    r = cells.get((p, v, sc))
                    if r is None:
                        continue
                    x.append(n + (k - (len(scen) - 1) / 2) * width)
                    y.append(r["J"] if key == "J" else r["rms"].get(key, math.nan))
                    h.append(r["J_ci95"] if key == "J" else r["ci95"].get(key, math.nan))
                ax.bar(x, y, width, yerr=h, color=colors[k % 10], label=sc, capsize=1.5)
            ax.set_xticks(range(len(policies)), policies, rotation=30, ha="right", fontsize=7)
            ax.set_ylabel("J (Eq. 26) [-]" if key == "J" else "rms heave_acc_wk [m/s^2]")
            ax.set_title(f"{'J' if key == 'J' else 'Wk-weighted heave acceleration'} at {v:g} m/s", fontsize=9)
            ax.grid(axis="y", alpha=0.3)
            if i == 0 and j == 0:
                ax.legend(fontsize=7)
    fig.tight_layout()
    path = figure.save(fig, out, "robustness")
    plt.close(fig)
    return path
