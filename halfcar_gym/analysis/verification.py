"""Equivalent linearization against Monte-Carlo simulation of the nonlinear model (section 7).

For each speed and current pair, :func:`compare` computes the rms of every metric twice: by
equivalent linearization (:mod:`halfcar_gym.analysis.linearization`) and by simulating independent road
realisations of the nonlinear half car with the Bouc-Wen dampers
(:func:`halfcar_gym.analysis.montecarlo.simulate_rms`, same parameters), and reports the relative error
``linear / monte_carlo - 1`` with the Monte-Carlo 95 % confidence half-width.

The start-up transient must cover the damper's slow internal mode, a time constant of about
(C1 + C2) / K1 (3.9 s at 0 A, 6.7 s at 1.5 A for the paper's damper): the default 40 s is six of
those at 1.5 A.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from halfcar_gym.analysis.linearization import equivalent_linearization, linearization_sweep
from halfcar_gym.physics.metrics import METRIC_NAMES, METRIC_UNITS
from halfcar_gym.physics.params import MRDamperParams, RoadParams, VehicleParams

__all__ = ["ComparisonRow", "Verification", "compare", "format_table", "plot_comparison",
           "ACCEPTANCE", "acceptance"]

#: Acceptance bands for the linearization's relative error (the Gaussian closure's own error
#: reaches about 7 % for strokes, tyres and accelerations and about 9 % for the forces).
def acceptance(name: str) -> float:
    """The acceptance band of a metric of any vehicle: 12 % for forces, 8 % otherwise."""
    return 0.12 if name.startswith("force") else 0.08


ACCEPTANCE: dict[str, float] = {k: acceptance(k) for k in METRIC_NAMES}


@dataclass(frozen=True)
class ComparisonRow:
    """One speed [m/s] and current pair [A]: rms by both methods, CI and relative error."""

    speed: float
    current_front: float
    current_rear: float
    linear: dict[str, float]
    monte_carlo: dict[str, float]
    ci95: dict[str, float]
    rel_error: dict[str, float]
    iterations: int
    J_linear: float
    J_monte_carlo: float
    diverged: int = 0          # Monte-Carlo roads that blew up, left out of monte_carlo and ci95

    def within(self, tolerance: dict[str, float] | None = None, include_ci: bool = True) -> dict[str, bool]:
        """Per metric: |linear - MC| <= tol * MC (+ the 95 % CI half-width if include_ci).

        False where the interval is not finite (fewer than two roads ran to the end)."""
        tol = ACCEPTANCE if tolerance is None else tolerance
        out = {}
        for k in METRIC_NAMES:
            mc = self.monte_carlo[k]
            slack = tol[k] * mc + (self.ci95[k] if include_ci else 0.0)
            out[k] = bool(math.isfinite(slack) and abs(self.linear[k] - mc) <= slack)
        return out


@dataclass(frozen=True)
class Verification:
    """All comparison rows and the Monte-Carlo settings they used."""

    rows: tuple[ComparisonRow, ...]
    duration: float
    transient: float
    realizations: int
    seed: int
    vehicle: VehicleParams = field(default_factory=VehicleParams, repr=False)
    damper_front: MRDamperParams = field(default_factory=MRDamperParams, repr=False)
    damper_rear: MRDamperParams = field(default_factory=MRDamperParams, repr=False)
    road: RoadParams = field(default_factory=RoadParams, repr=False)

    def max_abs_error(self) -> dict[str, float]:
        """Largest |relative error| of each metric over the rows."""
        return {k: max(abs(r.rel_error[k]) for r in self.rows) for k in METRIC_NAMES}

    def diverged(self) -> int:
        """Monte-Carlo roads left out over all rows because their solution blew up."""
        return sum(r.diverged for r in self.rows)

    def passed(self, tolerance: dict[str, float] | None = None, include_ci: bool = True) -> bool:
        """Every metric of every row inside its band, and no road left out (the survivors of a
        row with diverged roads are its milder roads: its Monte-Carlo rms is biased low)."""
        return self.diverged() == 0 and all(all(r.within(tolerance, include_ci).values()) for r in self.rows)


def _pairs(currents) -> list[tuple[float, float]]:
    out = []
    for c in currents:
        if isinstance(c, Sequence) and not isinstance(c, str):
            cf, cr = c
        else:
            cf = cr = c
        out.append((float(cf), float(cr)))
    return out


def compare(speeds: Iterable[float] = (5.0, 10.0, 20.0), currents=(0.0, 1.5), *,
            duration: float = 100.0, transient: float = 40.0, realizations: int = 20, seed: int = 0,
            vehicle: VehicleParams | None = None, damper_front: MRDamperParams | None = None,
            damper_rear: MRDamperParams | None = None, road: RoadParams | None = None,
            progress: bool = False) -> Verification:
    """Linearization vs Monte-Carlo at every speed [m/s] and current [A].

    ``currents``: values applied to both dampers, or (front, rear) pairs.  ``duration``,
    ``transient`` [s], ``realizations`` and ``seed`` go to
    :func:`halfcar_gym.analysis.montecarlo.simulate_rms`, with the speed's index in ``speeds`` as
    ``speed_index``: every current meets the same roads at a speed (common random numbers, as in
    the benchmark).  At least two realisations are needed for the confidence intervals.
    """
    from halfcar_gym.analysis.montecarlo import simulate_rms

    if isinstance(realizations, bool) or int(realizations) != realizations or realizations < 2:
        raise ValueError(f"realizations must be an integer >= 2 for the confidence intervals, got {realizations!r}")
    vehicle = vehicle or VehicleParams()
    damper_front = damper_front or MRDamperParams()
    damper_rear = damper_rear or MRDamperParams()
    road = road or RoadParams()
    params = dict(vehicle=vehicle, damper_front=damper_front, damper_rear=damper_rear, road=road)
    speeds = [float(v) for v in speeds]
    pairs = _pairs(currents)
    rows = []
    for cf, cr in pairs:
        for j, v in enumerate(speeds):
            lin = equivalent_linearization(v, cf, cr, **params)
            mc = simulate_rms(v, cf, cr, duration=duration, transient=transient,
                              realizations=realizations, seed=int(seed), speed_index=j,
                              progress=progress, **params)
            rel = {k: lin.rms[k] / mc.rms[k] - 1.0 if mc.rms[k] > 0 else math.nan for k in METRIC_NAMES}
            rows.append(ComparisonRow(speed=v, current_front=cf, current_rear=cr, linear=dict(lin.rms),
                                      monte_carlo=dict(mc.rms), ci95=dict(mc.ci95), rel_error=rel,
                                      iterations=lin.iterations, J_linear=lin.J, J_monte_carlo=mc.J,
                                      diverged=mc.diverged))
    return Verification(rows=tuple(rows), duration=float(duration), transient=float(transient),
                        realizations=int(realizations), seed=int(seed), **params)


_SHORT = {"heave_acc": "heave acc", "pitch_acc": "pitch acc", "stroke_front": "stroke f",
          "stroke_rear": "stroke r", "tire_front": "tyre f", "tire_rear": "tyre r",
          "force_front": "force f", "force_rear": "force r"}


def format_table(result: Verification) -> str:
    """Text table: per case, relative error [%] and MC 95 % half-width [%] for every metric."""
    lines = [f"Equivalent linearization vs Monte-Carlo (nonlinear Bouc-Wen model): "
             f"{result.realizations} roads x {result.duration:g} s after {result.transient:g} s",
             "entries: (linear / Monte-Carlo - 1) in %, with the Monte-Carlo 95% CI half-width in %"]
    head = f"{'V [m/s]':>8}{'I_f/I_r [A]':>12}" + "".join(f"{_SHORT[k]:>15}" for k in METRIC_NAMES)
    lines.append(head + f"{'diverged':>10}")
    for r in result.rows:
        cells = []
        for k in METRIC_NAMES:
            ci = 100.0 * r.ci95[k] / r.monte_carlo[k] if r.monte_carlo[k] > 0 else math.nan
            ci_text = f"{ci:4.1f}" if math.isfinite(ci) else "   -"
            cells.append(f"{100.0 * r.rel_error[k]:+7.1f} \u00b1{ci_text}")
        mark = "*" if r.diverged else ""
        lines.append(f"{r.speed:>8g}{f'{r.current_front:g}/{r.current_rear:g}':>12}"
                     + "".join(f"{c:>15}" for c in cells) + f"{f'{r.diverged}{mark}':>10}")
    worst = result.max_abs_error()
    lines.append(f"{'max |err|':>20}" + "".join(f"{100.0 * worst[k]:>14.1f}%" for k in METRIC_NAMES))
    lines.append(f"{'band':>20}" + "".join(f"{100.0 * ACCEPTANCE[k]:>14.0f}%" for k in METRIC_NAMES))
    lost = result.diverged()
    if lost:
        lines.append(f"* {lost} Monte-Carlo roads diverged and are left out of their rows (of "
                     f"{result.realizations} per row): those rows' Monte-Carlo rms are over the milder roads only")
    ok = result.passed()
    verdict = "yes" if ok else ("NO (roads diverged)" if lost else "NO")
    lines.append("every metric within its band (allowing the 95% CI): " + verdict)
    return "\n".join(lines)


def plot_comparison(result: Verification, path, n_curve: int = 60, *, dpi: int = 110) -> Path:
    """PNG: rms of each metric vs speed, linearization curves and Monte-Carlo points with CI."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    path = Path(path)
    fig = Figure(figsize=(16.0, 7.5), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 4).ravel()
    pairs = sorted({(r.current_front, r.current_rear) for r in result.rows})
    vmax = max(r.speed for r in result.rows)
    grid = np.linspace(0.5, 1.1 * vmax, n_curve)
    params = dict(vehicle=result.vehicle, damper_front=result.damper_front,
                  damper_rear=result.damper_rear, road=result.road)
    colors = ["C0", "C3", "C2", "C1", "C4", "C5"]
    for n, (cf, cr) in enumerate(pairs):
        col = colors[n % len(colors)]
        curve = linearization_sweep(grid, cf, cr, **params)
        rows = [r for r in result.rows if (r.current_front, r.current_rear) == (cf, cr)]
        for ax, k in zip(axes, METRIC_NAMES):
            ax.plot(grid, [c.rms[k] for c in curve], color=col, lw=1.5,
                    label=f"linearization {cf:g}/{cr:g} A")
            ax.errorbar([r.speed for r in rows], [r.monte_carlo[k] for r in rows],
                        yerr=[r.ci95[k] for r in rows], fmt="o", color=col, ms=5, capsize=3,
                        label=f"Monte-Carlo {cf:g}/{cr:g} A")
    for ax, k in zip(axes, METRIC_NAMES):
        ax.set_title(k)
        ax.set_xlabel("speed [m/s]")
        ax.set_ylabel(f"rms [{METRIC_UNITS[k]}]")
        ax.grid(True, alpha=0.3)
        ax.set_xlim(0.0, grid[-1])
        ax.set_ylim(bottom=0.0)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"Equivalent linearization (lines) vs nonlinear Monte-Carlo (points, 95% CI; "
                 f"{result.realizations} roads x {result.duration:g} s)")
    fig.savefig(path, dpi=dpi)
    return path
