"""The MR damper alone under an imposed stroke: the paper's dynamic test (section 4.3, Fig. 3).

A front-end over the compiled :func:`halfcar_gym.physics.kernels.damper_response` (modified Bouc-Wen
model, Eqs. 8-13, RK4).  The damper is driven by an elongation history x(t) (one end fixed)
at a *constant* coil current per run, switched on before the motion starts, so the optional
current lag (``MRDamperParams.current_time_constant``) plays no part here.

The paper's test: x(t) = 15 mm sin(2 pi 1.67 Hz t), six cycles from rest, at 0, 0.5, 1.0 and
1.5 A; :func:`hysteresis_loops` returns force-time, force-displacement and force-velocity
data, :func:`plot_loops` draws Fig. 3's three panels, :func:`write_csv` stores the arrays.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from halfcar_gym.physics import kernels
from halfcar_gym.physics.params import MRDamperParams, VehicleParams, check_real

__all__ = ["HysteresisLoops", "damper_force", "hysteresis_loops", "plot_loops", "write_csv", "max_amplitude",
           "PAPER_AMPLITUDE", "PAPER_FREQUENCY", "PAPER_CURRENTS", "PAPER_CYCLES", "RK4_STABILITY"]

PAPER_AMPLITUDE = 0.015                  # stroke amplitude [m]
PAPER_FREQUENCY = 1.67                   # [Hz]
PAPER_CURRENTS = (0.0, 0.5, 1.0, 1.5)    # [A]
PAPER_CYCLES = 6
#: RK4's stability limit on the negative real axis, |lambda dt| <= 2.785.
RK4_STABILITY = 2.785


def _positive_int(name: str, value, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def _currents(damper: MRDamperParams, currents) -> np.ndarray:
    cur = np.atleast_1d(np.asarray(currents, dtype=float))
    if cur.ndim != 1 or cur.size == 0 or not np.all(np.isfinite(cur)) \
            or cur.min() < 0.0 or cur.max() > damper.current_max:
        raise ValueError(f"currents must be finite and lie in [0, {damper.current_max}] A, got {currents!r}")
    return cur


def damper_force(elongation, dt: float, current: float, damper: MRDamperParams | None = None,
                 velocity=None) -> np.ndarray:
    """Force [N] resisting elongation (tension positive) for an elongation history [m].

    ``elongation`` is sampled every ``dt`` [s] and taken linear in between; the damper starts
    at rest (internal node at the fixed end, z = 0); ``current`` [A] is constant.  The force at
    each sample uses the elongation rate there: ``velocity`` [m/s] if given (exact for an
    analytic stroke), else central differences of the samples; either way the result converges
    at second order in dt.
    """
    damper = damper or MRDamperParams()
    dt = check_real("dt", dt, 0.0, strict_low=True)
    current = float(_currents(damper, current)[0])
    e = np.ascontiguousarray(elongation, dtype=float)
    if e.ndim != 1 or e.size < 2 or not np.all(np.isfinite(e)):
        raise ValueError("elongation must be a finite 1-D array of at least 2 samples [m]")
    if velocity is None:
        v = np.gradient(e, dt)
    else:
        v = np.ascontiguousarray(velocity, dtype=float)
        if v.shape != e.shape or not np.all(np.isfinite(v)):
            raise ValueError("velocity must be finite with the shape of elongation [m/s]")
    p = kernels.pack_params(VehicleParams(), damper, damper)
    return kernels.damper_response(e, v, dt, current, p, 0)


def max_amplitude(steps_per_cycle: int = 2000, damper: MRDamperParams | None = None) -> float:
    """Largest stroke amplitude [m] the sinusoidal test integrates stably with ``steps_per_cycle``.

    Past yield the Bouc-Wen variable relaxes as dz/dx = -(beta + gamma) z (n = 1, Eq. 11): over a
    stroke of 1 / (beta + gamma) = 0.84 mm for the paper's damper.  The stroke advances by up to
    2 pi amplitude / steps_per_cycle per RK4 step whatever the frequency, and RK4 stays stable only
    while that advance times (beta + gamma) is within :data:`RK4_STABILITY`: 0.74 m at 2000 steps
    per cycle, fifty times the paper's 15 mm stroke (beyond it the force turns to NaN).
    """
    damper = damper or MRDamperParams()
    return RK4_STABILITY * steps_per_cycle / (2.0 * math.pi * (damper.beta + damper.gamma))


@dataclass(frozen=True)
class HysteresisLoops:
    """Damper forces under a sinusoidal stroke at several constant currents.

    ``time`` (T,) [s] from the start of the recorded cycles; ``displacement`` (T,) elongation
    [m]; ``velocity`` (T,) elongation rate [m/s]; ``currents`` (C,) [A]; ``force`` (C, T) force
    resisting elongation [N]; ``amplitude`` [m], ``frequency`` [Hz]; ``dt`` step [s];
    ``steps_per_cycle``; ``settle_cycles`` run (not recorded) before the recorded ones.
    """

    time: np.ndarray
    displacement: np.ndarray
    velocity: np.ndarray
    currents: np.ndarray
    force: np.ndarray
    amplitude: float
    frequency: float
    dt: float
    steps_per_cycle: int
    settle_cycles: int

    @property
    def peak_force(self) -> np.ndarray:
        """max |F| over the recorded cycles, per current (C,) [N]."""
        return np.max(np.abs(self.force), axis=1)

    def energy_per_cycle(self, cycle: int = -1) -> np.ndarray:
        """Energy dissipated in one recorded cycle, the closed integral of F dx (C,) [J].

        Computed as the integral of F v dt (trapezoid rule over the cycle's samples).
        """
        m = self.steps_per_cycle
        n_cycles = (self.time.size - 1) // m
        c = cycle % n_cycles
        sl = slice(c * m, (c + 1) * m + 1)
        return np.trapezoid(self.force[:, sl] * self.velocity[sl], dx=self.dt, axis=1)


def hysteresis_loops(amplitude: float = PAPER_AMPLITUDE, frequency: float = PAPER_FREQUENCY,
                     currents: Sequence[float] = PAPER_CURRENTS, cycles: int = PAPER_CYCLES,
                     steps_per_cycle: int = 2000, settle_cycles: int = 0,
                     damper: MRDamperParams | None = None) -> HysteresisLoops:
    """The paper's dynamic test: x(t) = amplitude sin(2 pi frequency t) from rest.

    ``amplitude`` [m], ``frequency`` [Hz], ``currents`` [A] (each constant for its run),
    ``cycles`` recorded after ``settle_cycles`` unrecorded ones; the RK4 step is
    ``dt = 1 / (frequency steps_per_cycle)`` [s] (0.3 ms at the defaults).  The force uses the
    exact stroke velocity (see :func:`damper_force`).  ``amplitude`` is at most
    :func:`max_amplitude` (the RK4 step's limit).
    """
    damper = damper or MRDamperParams()
    frequency = check_real("frequency", frequency, 0.0, strict_low=True)
    cycles = _positive_int("cycles", cycles, 1)
    steps_per_cycle = _positive_int("steps_per_cycle", steps_per_cycle, 8)
    amplitude = check_real("amplitude", amplitude, 0.0, max_amplitude(steps_per_cycle, damper), strict_low=True)
    settle_cycles = _positive_int("settle_cycles", settle_cycles, 0)
    cur = _currents(damper, currents)
    dt = 1.0 / (frequency * steps_per_cycle)
    n = (settle_cycles + cycles) * steps_per_cycle + 1
    phase = 2.0 * math.pi * np.arange(n) / steps_per_cycle
    x = amplitude * np.sin(phase)
    v = amplitude * 2.0 * math.pi * frequency * np.cos(phase)
    first = settle_cycles * steps_per_cycle
    force = np.stack([damper_force(x, dt, c, damper, velocity=v)[first:] for c in cur])
    return HysteresisLoops(time=np.arange(n - first) * dt, displacement=x[first:], velocity=v[first:],
                           currents=cur, force=force, amplitude=amplitude, frequency=frequency, dt=dt,
                           steps_per_cycle=steps_per_cycle, settle_cycles=settle_cycles)


def plot_loops(result: HysteresisLoops, path, *, dpi: int = 110) -> None:
    """Write one PNG with Fig. 3's panels: force-time, force-displacement, force-velocity."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(15.0, 4.6), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 3)
    for cur, f in zip(result.currents, result.force):
        label = f"{cur:g} A"
        axes[0].plot(result.time, f, lw=1.2, label=label)
        axes[1].plot(1e3 * result.displacement, f, lw=1.2, label=label)
        axes[2].plot(result.velocity, f, lw=1.2, label=label)
    titles = ("(a) force vs time", "(b) force vs displacement", "(c) force vs velocity")
    xlabels = ("time [s]", "displacement [mm]", "velocity [m/s]")
    for ax, title, xl in zip(axes, titles, xlabels):
        ax.set_title(title)
        ax.set_xlabel(xl)
        ax.set_ylabel("damper force [N]")
        ax.grid(True, alpha=0.3)
        ax.axhline(0.0, color="k", lw=0.5)
    axes[1].legend(title="current", loc="center left", bbox_to_anchor=(0.12, 0.5), fontsize=9)
    fig.suptitle(f"MR damper (modified Bouc-Wen, Eqs. 8-13): \u00b1{1e3 * result.amplitude:g} mm at "
                 f"{result.frequency:g} Hz, {(result.time.size - 1) // result.steps_per_cycle} cycles")
    fig.savefig(path, dpi=dpi)


def write_csv(result: HysteresisLoops, path) -> None:
    """Write the arrays as CSV: time, displacement, velocity and one force column per current."""
    header = ["time_s", "displacement_m", "velocity_m_per_s"]
    header += [f"force_N_at_{c:g}A" for c in result.currents]
    cols = np.vstack([result.time, result.displacement, result.velocity, result.force]).T
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows([f"{v:.10g}" for v in row] for row in cols)
