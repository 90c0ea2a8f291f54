"""Identification of the modified Bouc-Wen MR damper (paper section 4.3).

The parameters of :class:`halfcar_gym.physics.params.MRDamperParams` are fitted to force records of a
damper driven by imposed displacement histories at 0 A and at I_max (1.5 A), as in the paper,
with NSGA-II (pymoo) minimising the two squared errors (one per current) of the model force
(:func:`halfcar_gym.physics.kernels.damper_response`, RK4) against the records; the compromise of the
front is then polished by a bounded least-squares step on both records (``polish``).

Identifiability: with n = 1 the force depends on alpha and A_bw only through alpha * A_bw
(z -> s z, alpha -> alpha / s, A_bw -> s A_bw leaves the force unchanged), so A_bw is held at
its given value and alpha = alpha_a + alpha_b A is identified; n = 1 is fixed.  The 10 free
parameters are ``FIT_FIELDS``; the search runs over log(parameter / reference) within a factor
``spread`` of a reference damper (the paper's by default).

beta is not identifiable in practice.  With n = 1, dz/dt = -|v| z (gamma + beta sign(v z)) +
A v: beta enters only as the loading / unloading asymmetry gamma +- beta, and beta / gamma is
0.7 % for the paper's damper.  The default records at 2 % noise determine gamma + beta (the
saturation z_max) to ~0.02 % but gamma - beta (the unloading branch) only to ~0.35 %, and
beta = half their difference inherits that error amplified by gamma / beta.
:func:`standard_errors` gives the Cramer-Rao bound (the fit reaches it: its beta error over
noise seeds has the bound's spread, to ~25 %).  Relative standard
error of beta with white noise of 2 % of each record's rms force, 2 kHz sampling, for the
paper's damper and (in brackets) the test's damper, beta / gamma = 0.32 %:

* ``DEFAULT_TESTS`` (15.6 s per current): 49 % (119 %);
* ``EXTENDED_TESTS`` (add +-1 mm at 20 Hz, +-25 mm at 0.5 Hz, +-7.5 mm at 20 Hz; 48 s per
  current, strokes <= 25 mm, velocities <= 0.94 m/s): 12 % (25 %).

The error is proportional to the noise and to 1 / sqrt(record length), so beta within 5 % (2
standard errors) needs noise of ~0.04 % (default records) or ~0.2 % (extended records) of the
rms force for the test's damper.  More decisively, a 5 % change of beta at fixed gamma + beta
changes the force by <= 0.005 % of its rms (<= 15 mN), and a model error as small as n = 1.001
biases the fitted beta by 30-36 % (noise-free records, every other parameter within 0.4 %,
misfit <= 7 mN rms): no lab record resolves beta.  The other nine parameters are identified to
<= 0.7 % standard error from the default records at 2 % noise.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from halfcar_gym.physics import kernels
from halfcar_gym.physics.params import MRDamperParams, VehicleParams, check_real

__all__ = ["ForceRecord", "IdentificationResult", "FIT_FIELDS", "DEFAULT_TESTS", "EXTENDED_TESTS",
           "sine_record", "synthetic_records", "model_force", "standard_errors", "identify"]

FIT_FIELDS: tuple[str, ...] = ("k1", "k2", "alpha_a", "alpha_b", "c1_a", "c1_b", "c2_a", "c2_b",
                               "beta", "gamma")

# (amplitude [m], frequency [Hz], cycles): the paper's +-15 mm at 1.67 Hz and slower / smaller
# tests exposing the springs; 15.6 s per current.
DEFAULT_TESTS: tuple[tuple[float, float, float], ...] = ((0.015, 1.67, 6), (0.015, 0.2, 2),
                                                         (0.005, 4.0, 8))
# DEFAULT_TESTS plus the tests that carry the most information on beta per second (c-optimal
# design over strokes <= 25 mm, frequencies <= 20 Hz, velocities <= 1 m/s): pre-yield cycles
# (+-1 mm at 20 Hz), full-stroke slow cycles and fast +-7.5 mm cycles; 47.6 s per current.
EXTENDED_TESTS: tuple[tuple[float, float, float], ...] = ((0.001, 20.0, 400), (0.025, 0.5, 5),
                                                          (0.0075, 20.0, 40)) + DEFAULT_TESTS


@dataclass(frozen=True)
class ForceRecord:
    """A damper test: elongation (body end minus wheel end) [m] and its rate [m/s] sampled every
    dt [s] at a constant current [A], and the measured force resisting elongation [N]."""

    elongation: np.ndarray
    velocity: np.ndarray
    force: np.ndarray
    dt: float
    current: float


@dataclass(frozen=True)
class IdentificationResult:
    """Identified damper, the NSGA-II front (squared errors at 0 A and I_max [N^2]) and the fit.

    rms_error: rms of (model - record) over all records [N]; relative_error: identified / true
    - 1 per FIT_FIELDS entry when ``truth`` was given, else None.
    """

    damper: MRDamperParams
    front_errors: np.ndarray
    front_parameters: np.ndarray
    rms_error: float
    evaluations: int
    relative_error: dict[str, float] | None = None
    history: list = field(default_factory=list, repr=False)


def sine_record(amplitude: float, frequency: float, cycles: float,
                dt: float = 5e-4) -> tuple[np.ndarray, np.ndarray]:
    """Elongation ``amplitude sin(2 pi f t)`` [m] and its rate [m/s] over ``cycles`` periods."""
    amplitude = check_real("amplitude", amplitude, 0.0, 1.0, strict_low=True)
    frequency = check_real("frequency", frequency, 0.0, 1e3, strict_low=True)
    cycles = check_real("cycles", cycles, 0.0, strict_low=True)
    t = np.arange(int(round(cycles / frequency / dt)) + 1) * dt
    w = 2 * math.pi * frequency
    return amplitude * np.sin(w * t), amplitude * w * np.cos(w * t)


def _packed(damper: MRDamperParams) -> np.ndarray:
    return kernels.pack_params(VehicleParams(), damper, damper)


def model_force(damper: MRDamperParams, elongation: np.ndarray, velocity: np.ndarray, dt: float,
                current: float) -> np.ndarray:
    """Force resisting elongation [N] of the model damper at ``current`` [A] (RK4)."""
    return kernels.damper_response(np.ascontiguousarray(elongation, dtype=float),
                                   np.ascontiguousarray(velocity, dtype=float), float(dt),
                                   float(current), _packed(damper), 0)


def synthetic_records(damper: MRDamperParams | None = None, *, currents=(0.0, 1.5),
                      tests: Sequence[tuple[float, float, float]] = DEFAULT_TESTS,
                      noise: float = 0.02, dt: float = 5e-4, seed: int = 0) -> list[ForceRecord]:
    """Records generated by the model: (amplitude [m], frequency [Hz], cycles) tests per current,
    with white noise of ``noise`` times the record's rms force added to each sample (the
    paper's test is +-15 mm at 1.67 Hz for six cycles; see DEFAULT_TESTS, EXTENDED_TESTS)."""
    d = damper or MRDamperParams()
    noise = check_real("noise", noise, 0.0)
    rng = np.random.default_rng(seed)
    out = []
    for cur in currents:
        check_real("currents", cur, 0.0, d.current_max)
        for amp, freq, cyc in tests:
            e, v = sine_record(amp, freq, cyc, dt)
            f = model_force(d, e, v, dt, cur)
            f = f + noise * np.sqrt(np.mean(f**2)) * rng.standard_normal(f.size)
            out.append(ForceRecord(e, v, f, dt, float(cur)))
    return out


def standard_errors(damper: MRDamperParams, records: Sequence[ForceRecord], noise: float,
                    step: float = 1e-6) -> dict[str, float]:
    """Cramer-Rao standard errors of log(parameter) (~ relative errors) per FIT_FIELDS entry.

    The records' histories and currents are used with white noise of ``noise`` times each
    record's rms force per sample (the noise of :func:`synthetic_records`); the sensitivities
    of the model force of ``damper`` to each log-parameter are central differences of
    ``step``.  The inverse of the Fisher information J^T Sigma^-1 J bounds the covariance of any
    unbiased estimate.  The spread of :func:`identify`'s beta over noise seeds is within ~25 %
    of it (its weights are per current, not per record's noise, so for some of the other
    parameters it is up to twice the bound).
    """
    noise = check_real("noise", noise, 0.0, strict_low=True)
    if not records:
        raise ValueError("records must hold at least one ForceRecord")
    info = np.zeros((len(FIT_FIELDS), len(FIT_FIELDS)))
    for r in records:
        sig = noise * math.sqrt(float(np.mean(r.force**2)))
        jac = np.empty((r.force.size, len(FIT_FIELDS)))
        for j, k in enumerate(FIT_FIELDS):
            up = damper.replace(**{k: getattr(damper, k) * math.exp(step)})
            dn = damper.replace(**{k: getattr(damper, k) * math.exp(-step)})
            jac[:, j] = (model_force(up, r.elongation, r.velocity, r.dt, r.current)
                         - model_force(dn, r.elongation, r.velocity, r.dt, r.current)) / (2 * step * sig)
        info += jac.T @ jac
    return dict(zip(FIT_FIELDS, np.sqrt(np.diag(np.linalg.inv(info))).tolist()))


def _damper(reference: MRDamperParams, x: np.ndarray) -> MRDamperParams:
    vals = {k: getattr(reference, k) * math.exp(v) for k, v in zip(FIT_FIELDS, x)}
    return reference.replace(**vals)


def identify(records: Sequence[ForceRecord], *, reference: MRDamperParams | None = None,
             spread: float = 3.0, population: int = 60, generations: int = 60, crossover: float = 0.9,
             mutation: float = 0.1, seed: int = 0, polish: bool = True,
             truth: MRDamperParams | None = None) -> IdentificationResult:
    """Fit FIT_FIELDS to ``records`` (each at 0 A or at the largest current of the set).

    reference: damper whose A_bw and n are kept and around which the search runs (each free
    parameter within [ref / spread, ref * spread]); population, generations, crossover,
    mutation (per-variable probability): NSGA-II settings; truth: the generating damper, to
    report the relative errors.
    """
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.core.problem import ElementwiseProblem
    from pymoo.operators.crossover.sbx import SBX
    from pymoo.operators.mutation.pm import PM
    from pymoo.optimize import minimize

    if not records:
        raise ValueError("records must hold at least one ForceRecord")
    ref = reference or MRDamperParams()
    spread = check_real("spread", spread, 1.0, strict_low=True)
    currents = sorted({r.current for r in records})
    groups = [[r for r in records if r.current == c] for c in (currents[0], currents[-1])]
    scale = [sum(float(np.sum(r.force**2)) for r in g) for g in groups]
    count = [0]

    def errors(x) -> np.ndarray:
        d = _damper(ref, x)
        count[0] += 1
        out = []
        for g, s in zip(groups, scale):
            e = 0.0
            for r in g:
                f = model_force(d, r.elongation, r.velocity, r.dt, r.current)
                e += float(np.sum((f - r.force) ** 2)) if np.all(np.isfinite(f)) else math.inf
            out.append(e / s)
        return np.array(out)

    lim = math.log(spread)
    n = len(FIT_FIELDS)

    class _Problem(ElementwiseProblem):
        def __init__(self):
            super().__init__(n_var=n, n_obj=2, xl=-lim * np.ones(n), xu=lim * np.ones(n))

        def _evaluate(self, x, out, *args, **kwargs):
            e = errors(x)
            out["F"] = np.where(np.isfinite(e), e, 1e30)

    algo = NSGA2(pop_size=int(population), crossover=SBX(prob=crossover, eta=15),
                 mutation=PM(prob=1.0, prob_var=mutation, eta=20), eliminate_duplicates=True)
    res = minimize(_Problem(), algo, ("n_gen", int(generations)), seed=int(seed), verbose=False)
    xs = np.atleast_2d(res.opt.get("X"))
    fs = np.atleast_2d(res.opt.get("F"))
    best = xs[int(np.argmin(fs.sum(axis=1)))]
    if polish:
        def resid(x):
            d = _damper(ref, x)
            parts = []
            for g, s in zip(groups, scale):
                for r in g:
                    f = model_force(d, r.elongation, r.velocity, r.dt, r.current)
                    parts.append((f - r.force) / math.sqrt(s))
            return np.concatenate(parts)
        count[0] += 1
        best = least_squares(resid, best, bounds=(-lim, lim), x_scale=1.0, xtol=1e-10, ftol=1e-12).x
    fit = _damper(ref, best)
    total = sum(r.force.size for r in records)
    sq = sum(float(np.sum((model_force(fit, r.elongation, r.velocity, r.dt, r.current) - r.force) ** 2))
             for r in records)
    rel = None
    if truth is not None:
        rel = {k: getattr(fit, k) / getattr(truth, k) - 1.0 for k in FIT_FIELDS}
    return IdentificationResult(damper=fit, front_errors=fs, front_parameters=np.exp(xs) * [
        getattr(ref, k) for k in FIT_FIELDS], rms_error=math.sqrt(sq / total), evaluations=count[0],
        relative_error=rel)
