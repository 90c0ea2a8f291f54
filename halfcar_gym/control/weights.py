"""NSGA-II selection of the H-infinity weights rho3..rho8 (paper section 5.3, Fig. 5).

With rho1 = rho2 = 1 and R = 1e-3 fixed, the weights of the strokes (rho3, rho4), the road
holding (rho5, rho6) and the forces (rho7, rho8) are chosen to minimise three objectives of the
H-infinity closed loop (:func:`halfcar_gym.control.hinf.closed_loop_rms`), summed over the design
speeds:

    f1 = E[heave_acc^2] (J1),  f2 = J3 + J4 (strokes),  f3 = J5 + J6 (tyre deflections),

subject to Eqs. (39)-(40): the mean-square combined force at each corner lies between the MR
damper's at 0 A and at I_max (equivalent linearization,
:func:`halfcar_gym.control.equivalence.force_constraints`; the MR bounds do not depend on rho and are
computed once per speed).  The search is over log10(rho) within ``bounds``; NSGA-II (pymoo)
with simulated binary crossover (probability 0.9) and polynomial mutation (per-variable
probability 0.01), population 100 and 150 generations by default, as in the paper.  The
compromise is the front member nearest (Euclidean) to the ideal point after normalising each
objective to [0, 1] over the front.  The paper's rho remain the shipped default
(:data:`halfcar_gym.physics.metrics.PAPER_WEIGHTS`); this module reproduces the procedure.

``coding="binary"`` is the paper's own coding (section 5.3: a random population of 0's and 1's,
decoded to the weights, crowded tournament selection, uniform crossover and mutation).  The paper
does not give the bits per variable, the decoding scale or the range, nor whether its mutation
probability is per bit; the choices here: each of rho3..rho8 is a ``bits``-bit unsigned integer k
(most significant bit first, 16 bits by default) decoded linearly in log10(rho) over the same
``bounds`` as the real coding, log10(rho) = low + (high - low) k / (2^bits - 1), so all zeros give
``low`` and all ones ``high``; uniform crossover (each bit swapped with probability 1/2) applied to
a pair with probability ``crossover`` (0.9) and bit-flip mutation with probability ``mutation``
(0.01) per bit, about one bit per chromosome of 6 x 16 bits (Deb's 1/length).
"""

from __future__ import annotations

import math
import os
import pickle
import random
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pymoo.core.problem import ElementwiseProblem

from halfcar_gym.analysis.linearization import equivalent_linearization
from halfcar_gym.control import hinf
from halfcar_gym.physics.metrics import METRIC_NAMES, PAPER_WEIGHTS
from halfcar_gym.physics.params import PREVIEW_DISTANCE, MRDamperParams, check_real
from halfcar_gym.support.files import write_atomic
from halfcar_gym.support.interrupt import deferred, on_interrupt

__all__ = ["WeightSearch", "WeightEvaluation", "DEFAULT_BOUNDS", "FREE_WEIGHTS", "CODINGS", "DEFAULT_BITS",
           "evaluate_weights", "decode_binary", "select_weights", "dominates", "front_summary", "front_rows",
           "OBJECTIVE_NAMES", "plot_front"]

#: The three objectives f1, f2, f3 [SI^2] by the paper's names of their terms.
OBJECTIVE_NAMES: tuple[str, ...] = ("J1", "J3+J4", "J5+J6")
#: The weights chosen by the search, in METRIC_NAMES order after rho1, rho2.
FREE_WEIGHTS: tuple[str, ...] = METRIC_NAMES[2:]
#: log10 bounds of rho3..rho8 (two decades either side of the paper's values).
DEFAULT_BOUNDS: tuple[tuple[float, float], ...] = tuple(
    (math.log10(PAPER_WEIGHTS[k]) - 2.0, math.log10(PAPER_WEIGHTS[k]) + 2.0) for k in FREE_WEIGHTS)
#: The chromosome codings of :func:`select_weights`: real log10(rho) (SBX, polynomial mutation) or the paper's bits.
CODINGS: tuple[str, ...] = ("real", "binary")
#: Bits per weight of the binary coding (the paper does not say; 4 decades in steps of 6e-5 decades).
DEFAULT_BITS = 16


@dataclass(frozen=True)
class WeightEvaluation:
    """Objectives (f1, f2, f3) [SI^2] and constraint values g <= 0 of one weight vector.

    g holds, per speed and corner, ``(lo - CF^2) / lo`` and ``(CF^2 - hi) / hi``; ``feasible``
    when all are <= 0.  ``weights`` maps every metric to its rho.
    """

    weights: dict[str, float]
    objectives: tuple[float, float, float]
    constraints: tuple[float, ...]

    @property
    def feasible(self) -> bool:
        """Eqs. (39)-(40) hold at every design speed."""
        return all(g <= 0 for g in self.constraints)


@dataclass(frozen=True)
class WeightSearch:
    """Result of :func:`select_weights`: the Pareto front and the compromise (SI units).

    front_weights: (K, 6) rho3..rho8 on the front; front_objectives: (K, 3); compromise: the
    chosen WeightEvaluation; evaluations: the number of closed-loop evaluations made; coding
    and bits: the chromosome coding (bits None for the real one).
    """

    front_weights: np.ndarray
    front_objectives: np.ndarray
    front_feasible: np.ndarray
    compromise: WeightEvaluation
    speeds: tuple[float, ...]
    preview_distance: float
    evaluations: int
    history: list = field(default_factory=list, repr=False)
    coding: str = "real"
    bits: int | None = None


def dominates(a, b) -> bool:
    """Objective vector a Pareto-dominates b (no worse everywhere, better somewhere)."""
    a, b = np.asarray(a), np.asarray(b)
    return bool(np.all(a <= b) and np.any(a < b))


def _full_weights(free) -> dict[str, float]:
    w = dict(PAPER_WEIGHTS)
    for k, v in zip(FREE_WEIGHTS, free):
        w[k] = float(v)
    return w


def decode_binary(chromosome, bounds=DEFAULT_BOUNDS, bits: int = DEFAULT_BITS) -> np.ndarray:
    """log10(rho3..rho8) of a binary chromosome of 6 x ``bits`` genes (the paper's coding, section 5.3).

    Gene block i (most significant bit first) is the integer k_i in [0, 2^bits - 1], decoded
    linearly to low_i + (high_i - low_i) k_i / (2^bits - 1) within ``bounds`` (log10(rho) pairs).
    """
    b = np.asarray(bounds, dtype=float)
    c = np.asarray(chromosome)
    if c.shape != (len(b) * int(bits),) or not np.isin(c, (0, 1)).all():
        raise ValueError(f"chromosome must hold {len(b)} x {int(bits)} bits of 0/1, got shape {c.shape}")
    place = 2.0 ** np.arange(int(bits) - 1, -1, -1)
    k = c.reshape(len(b), int(bits)).astype(float) @ place
    return b[:, 0] + (b[:, 1] - b[:, 0]) * k / (2.0 ** int(bits) - 1.0)


class _WeightProblem(ElementwiseProblem):
    """pymoo's view of the search: log10(rho3..rho8), or their bits, -> objectives, constraints g <= 0."""

    def __init__(self, evaluator: _Evaluator, bounds: np.ndarray, bits: int | None = None):
        if bits is None:
            super().__init__(n_var=len(FREE_WEIGHTS), n_obj=3, n_ieq_constr=4 * len(evaluator.speeds),
                             xl=bounds[:, 0], xu=bounds[:, 1])
        else:
            super().__init__(n_var=len(FREE_WEIGHTS) * bits, n_obj=3, n_ieq_constr=4 * len(evaluator.speeds),
                             xl=0, xu=1, vtype=bool)
        self.evaluator, self.log_bounds, self.bits = evaluator, bounds, bits
        self.history: list[WeightEvaluation] = []

    def log_weights(self, x) -> np.ndarray:
        """log10(rho3..rho8) of a decision vector."""
        return np.asarray(x, dtype=float) if self.bits is None else decode_binary(x, self.log_bounds, self.bits)

    def _evaluate(self, x, out, *args, **kwargs):
        e = self.evaluator(10.0 ** self.log_weights(x))
        self.history.append(e)
        out["F"] = np.where(np.isfinite(e.objectives), e.objectives, 1e30)
        out["G"] = np.where(np.isfinite(e.constraints), e.constraints, 1e30)


class _Evaluator:
    """Objectives and constraints of weight vectors at fixed speeds (MR bounds precomputed)."""

    def __init__(self, speeds, preview_distance, rear_preview, feedback, measurement_noise, damper_front,
                 damper_rear, rtol):
        self.speeds = tuple(check_real("speeds", v, 0.0, 1000.0, strict_low=True) for v in speeds)
        if not self.speeds:
            raise ValueError("speeds must hold at least one speed")
        self.pd = check_real("preview_distance", preview_distance, 0.0)
        self.feedback, self.noise, self.rtol = feedback, bool(measurement_noise), rtol
        self.rear_preview = bool(rear_preview)
        df = damper_front or MRDamperParams()
        dr = damper_rear or MRDamperParams()
        self.bounds = []
        for v in self.speeds:
            lo = equivalent_linearization(v, 0.0, 0.0, damper_front=df, damper_rear=dr)
            hi = equivalent_linearization(v, df.current_max, dr.current_max, damper_front=df, damper_rear=dr)
            self.bounds.append(((lo.rms["force_front"] ** 2, lo.rms["force_rear"] ** 2),
                                (hi.rms["force_front"] ** 2, hi.rms["force_rear"] ** 2)))
        self.count = 0

    def __call__(self, free) -> WeightEvaluation:
        w = _full_weights(free)
        self.count += 1
        f = np.zeros(3)
        g = []
        for v, (lo, hi) in zip(self.speeds, self.bounds):
            try:
                d = hinf.design(v, weights=w, rtol=self.rtol)
                r = hinf.closed_loop_rms(d, self.pd, rear_preview=self.rear_preview, feedback=self.feedback,
                                         measurement_noise=self.noise).rms
            except ValueError:
                return WeightEvaluation(w, (math.inf,) * 3, (math.inf,) * (4 * len(self.speeds)))
            f += [r["heave_acc"] ** 2, r["stroke_front"] ** 2 + r["stroke_rear"] ** 2,
                  r["tire_front"] ** 2 + r["tire_rear"] ** 2]
            for c, key in enumerate(("combined_front", "combined_rear")):
                ms = r[key] ** 2
                g += [(lo[c] - ms) / lo[c], (ms - hi[c]) / hi[c]]                # Eqs. (39)-(40)
        return WeightEvaluation(w, tuple(map(float, f)), tuple(map(float, g)))


def evaluate_weights(weights, *, speeds: Sequence[float] = (10.0,), preview_distance: float = PREVIEW_DISTANCE,
                     rear_preview: bool = True, feedback: str = "filter", measurement_noise: bool = True,
                     damper_front: MRDamperParams | None = None,
                     damper_rear: MRDamperParams | None = None) -> WeightEvaluation:
    """Objectives and constraints of rho3..rho8 (sequence of 6) or a full weight mapping."""
    free = [weights[k] for k in FREE_WEIGHTS] if isinstance(weights, dict) else list(weights)
    if len(free) != len(FREE_WEIGHTS) or any(not (x > 0) for x in free):
        raise ValueError(f"weights must give 6 positive values for {FREE_WEIGHTS}")
    ev = _Evaluator(speeds, preview_distance, rear_preview, feedback, measurement_noise, damper_front,
                    damper_rear, 1e-4)
    return ev(free)


def select_weights(*, speeds: Sequence[float] = (10.0,), preview_distance: float = PREVIEW_DISTANCE,
                   population: int = 100, generations: int = 150, crossover: float = 0.9,
                   mutation: float = 0.01, bounds=DEFAULT_BOUNDS, rear_preview: bool = True,
                   feedback: str = "filter",
                   measurement_noise: bool = True, seed: int = 0,
                   damper_front: MRDamperParams | None = None,
                   damper_rear: MRDamperParams | None = None, rtol: float = 1e-3,
                   checkpoint: str | os.PathLike | None = None, progress: bool = False,
                   coding: str = "real", bits: int = DEFAULT_BITS) -> WeightSearch:
    """NSGA-II over log10(rho3..rho8) (section 5.3); see the module docstring.

    speeds [m/s] at which the closed loop is evaluated (objectives summed, constraints at
    each); preview_distance P_D [m] of the design (the paper tunes with preview) and
    rear_preview (the rear's wheelbase preview); rtol: the
    relative accuracy of each Gamma_min bisection.  ``checkpoint``: a file where the algorithm
    is saved (atomically) after every generation; if it exists, the search continues from it
    and ends exactly as an uninterrupted one.  ``progress``: a progress bar over generations.
    ``coding``: "real" (SBX, polynomial mutation with per-variable probability ``mutation``) or
    "binary" (the paper's: ``bits`` per weight, uniform crossover, bit-flip mutation with per-bit
    probability ``mutation``; :func:`decode_binary`).
    """
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.operators.crossover.sbx import SBX
    from pymoo.operators.crossover.ux import UniformCrossover
    from pymoo.operators.mutation.bitflip import BitflipMutation
    from pymoo.operators.mutation.pm import PM
    from pymoo.operators.sampling.rnd import BinaryRandomSampling

    if coding not in CODINGS:
        raise ValueError(f"coding must be one of {CODINGS}, got {coding!r}")
    if coding == "binary" and not (isinstance(bits, int | np.integer) and 2 <= bits <= 52):
        raise ValueError(f"bits must be an integer in [2, 52] (bits per weight of the binary coding), got {bits!r}")

    if int(population) < 4 or int(generations) < 1:
        raise ValueError(f"population must be >= 4 and generations >= 1, got {population}, {generations}")
    crossover = check_real("crossover", crossover, 0.0, 1.0)
    mutation = check_real("mutation", mutation, 0.0, 1.0)
    b = np.asarray(bounds, dtype=float)
    if b.shape != (len(FREE_WEIGHTS), 2) or np.any(b[:, 0] >= b[:, 1]):
        raise ValueError(f"bounds must be {len(FREE_WEIGHTS)} (low, high) pairs of log10(rho), low < high")
    ev = _Evaluator(speeds, preview_distance, rear_preview, feedback, measurement_noise, damper_front,
                    damper_rear, rtol)
    settings = {"speeds": ev.speeds, "preview_distance": ev.pd, "population": int(population),
                "generations": int(generations), "crossover": crossover, "mutation": mutation,
                "bounds": b.tolist(), "rear_preview": ev.rear_preview, "feedback": feedback,
                "measurement_noise": ev.noise, "seed": int(seed), "rtol": rtol,
                "dampers": repr((damper_front, damper_rear))}
    if coding == "binary":                  # the real coding's settings stay as they were (its checkpoints too)
        settings |= {"coding": coding, "bits": int(bits)}
    algo = None
    if checkpoint is not None and Path(checkpoint).exists():
        with open(checkpoint, "rb") as f:
            saved = pickle.load(f)
        if saved["settings"] != settings:
            diff = sorted(k for k in settings if saved["settings"].get(k) != settings[k])
            raise ValueError(f"checkpoint {checkpoint} belongs to another search (differs in {diff}); "
                             "use another output folder or delete it")
        algo = saved["algorithm"]
        np.random.set_state(saved["numpy_rng"])           # pymoo 0.6 draws from the global RNGs
        random.setstate(saved["python_rng"])
    if algo is None:
        if coding == "real":
            algo = NSGA2(pop_size=int(population), crossover=SBX(prob=crossover, eta=15),
                         mutation=PM(prob=1.0, prob_var=mutation, eta=20), eliminate_duplicates=True)
            problem = _WeightProblem(ev, b)
        else:
            algo = NSGA2(pop_size=int(population), sampling=BinaryRandomSampling(),
                         crossover=UniformCrossover(prob=crossover),
                         mutation=BitflipMutation(prob=1.0, prob_var=mutation), eliminate_duplicates=True)
            problem = _WeightProblem(ev, b, int(bits))
        algo.setup(problem, termination=("n_gen", int(generations)), seed=int(seed), verbose=False)
    problem = algo.problem
    bar = None
    if progress:
        from tqdm.auto import tqdm
        bar = tqdm(total=int(generations), initial=int(algo.n_gen or 1) - 1, desc="NSGA-II", unit="gen")
    saved = int(algo.n_gen or 1) - 1          # generations in the checkpoint

    def interrupted() -> str:
        if checkpoint is None:
            return "no checkpoint kept: a new search starts over"
        return f"{saved} of {int(generations)} generations saved in {checkpoint}; run the same command again to resume"

    with on_interrupt(interrupted):
        while algo.has_next():
            algo.next()
            if checkpoint is not None:
                with deferred():                    # the generation's checkpoint is written whole
                    write_atomic(checkpoint, pickle.dumps({"settings": settings, "algorithm": algo,
                                                           "numpy_rng": np.random.get_state(),
                                                           "python_rng": random.getstate()}))
                    saved = int(algo.n_gen) - 1
            if bar is not None:
                bar.update(1)
    if bar is not None:
        bar.close()
    res = algo.result()
    ev, history = problem.evaluator, problem.history
    pop = res.opt if res.opt is not None and len(res.opt) else res.pop
    x = np.array([problem.log_weights(row) for row in np.atleast_2d(pop.get("X"))])
    f = np.atleast_2d(pop.get("F"))
    g = np.atleast_2d(pop.get("G"))
    feas = np.all(g <= 0, axis=1)
    lo, hi = f.min(axis=0), f.max(axis=0)
    span = np.where(hi > lo, hi - lo, 1.0)
    k = int(np.argmin(np.linalg.norm((f - lo) / span, axis=1) + np.where(feas, 0.0, 1e6)))
    comp = ev(10.0 ** x[k])
    return WeightSearch(front_weights=10.0 ** x, front_objectives=f, front_feasible=feas, compromise=comp,
                        speeds=ev.speeds, preview_distance=ev.pd, evaluations=ev.count, history=history,
                        coding=coding, bits=int(bits) if coding == "binary" else None)


def front_summary(search: WeightSearch) -> dict:
    """The front, the compromise and the paper's rho evaluated alike, as JSON-ready values (Fig. 5)."""
    paper = evaluate_weights(PAPER_WEIGHTS, speeds=search.speeds, preview_distance=search.preview_distance)
    c = search.compromise
    return {"objectives": search.front_objectives.tolist(), "feasible": search.front_feasible.tolist(),
            "front_weights": search.front_weights.tolist(), "weight_names": list(FREE_WEIGHTS),
            "compromise": list(c.objectives), "compromise_weights": c.weights,
            "compromise_feasible": c.feasible, "paper": list(paper.objectives), "paper_feasible": paper.feasible,
            "speeds": list(search.speeds), "preview_distance": search.preview_distance,
            "evaluations": search.evaluations, "coding": search.coding, "bits": search.bits}


def front_rows(summary: dict) -> list[dict]:
    """The flat rows of :func:`front_summary` (``weights.csv``): each front member, then the
    compromise and the paper's rho, with ``feasible``, the objectives (:data:`OBJECTIVE_NAMES`)
    and ``rho_<metric>`` of rho3..rho8."""
    names = summary["weight_names"]
    points = [("front", i, feasible, objectives, dict(zip(names, weights))) for i, (feasible, objectives, weights)
              in enumerate(zip(summary["feasible"], summary["objectives"], summary["front_weights"]))]
    points.append(("compromise", None, summary["compromise_feasible"], summary["compromise"],
                   summary["compromise_weights"]))
    points.append(("paper", None, summary["paper_feasible"], summary["paper"], PAPER_WEIGHTS))
    return [{"point": kind, "index": i, "feasible": feasible, **dict(zip(OBJECTIVE_NAMES, objectives)),
             **{f"rho_{n}": weights[n] for n in names}} for kind, i, feasible, objectives, weights in points]


def plot_front(pareto: dict, path: str | os.PathLike, *, dpi: int = 110) -> Path:
    """PNG of a front (the paper's Fig. 5): objectives over their maxima, compromise, paper's rho.

    ``pareto`` holds ``objectives`` (K, 3), ``feasible`` (K,), ``compromise`` and ``paper`` (3,),
    ``paper_feasible``, ``population`` and ``generations`` (see :func:`front_summary`).
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    obj = np.asarray(pareto["objectives"], dtype=float)
    scale = obj.max(axis=0)
    ok = np.asarray(pareto["feasible"], dtype=bool)
    n = obj / scale
    fig = plt.figure(figsize=(6.0, 5.0))
    ax = fig.add_subplot(projection="3d")
    ax.scatter(*n[ok].T, color="tab:blue", label="Pareto front, feasible")
    if (~ok).any():
        ax.scatter(*n[~ok].T, color="0.6", marker="x", label="front, violates (39)-(40)")
    ax.scatter(*(np.asarray(pareto["compromise"]) / scale), color="tab:red", s=60, marker="D", label="compromise")
    ax.scatter(*(np.asarray(pareto["paper"]) / scale), color="k", s=90, marker="*",
               label="paper's rho" + ("" if pareto["paper_feasible"] else ", violates (39)-(40)"))
    ax.set_xlabel("J1 / max [-]")
    ax.set_ylabel("(J3 + J4) / max [-]")
    ax.set_zlabel("(J5 + J6) / max [-]")
    speeds = ", ".join(f"{v:g}" for v in pareto.get("speeds", [10.0]))
    coding = {"binary": f", {pareto.get('bits')}-bit binary"}.get(pareto.get("coding"), "")
    ax.set_title(f"Fig. 5: NSGA-II front at {speeds} m/s ({pareto['population']} x {pareto['generations']}{coding})")
    ax.legend(fontsize=7)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
