"""Monte-Carlo estimation of stationary rms responses of the nonlinear half car (section 7).

Independent road realisations are simulated as one batch (one car per realisation) by the
compiled kernel; each realisation gives one mean-square estimate per metric after a start-up
transient, and the confidence interval comes from the spread across realisations, which are
independent by construction.  Realisation k is driven by
:func:`halfcar_gym.physics.road.road_generators` ``(seed, speed_index, R)[k]``, the package's one
seeding scheme: the road an environment reset with ``road_seeds(seed, speed_index, R)[k]`` meets,
as in :func:`halfcar_gym.evaluation.evaluate.evaluate` and the benchmark.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

from halfcar_gym.analysis.comfort import RowFilter, discretize
from halfcar_gym.physics import kernels
from halfcar_gym.physics.metrics import COMFORT_METRIC_NAMES, METRIC_NAMES, performance_index
from halfcar_gym.physics.params import (
    SPEED_LIMITS,
    SUB_STEP,
    MRDamperParams,
    ParameterError,
    RoadParams,
    VehicleParams,
    check_real,
)
from halfcar_gym.physics.road import road_generators
from halfcar_gym.physics.simulator import HalfCarBatch, SimulationDiverged

__all__ = ["MonteCarloResult", "simulate_rms", "rms_with_ci", "mean_with_ci", "ratio_with_ci",
           "check_batch_memory", "MAX_BATCH_BYTES"]

#: Most memory a batch of simulated cars may hold [bytes].  A batch keeps every car's state and
#: road buffer at once (the record is accumulated in chunks, so its length costs no memory).
MAX_BATCH_BYTES = 2 * 2**30


@dataclass(frozen=True)
class MonteCarloResult:
    """Stationary statistics from ``realizations`` independent roads.

    rms: pooled rms of each metric [SI] (METRIC_NAMES, and COMFORT_METRIC_NAMES when the
    simulation computed them); ci95: half-width of its 95 % confidence interval;
    per_realization: (R, 8) rms of each realisation (METRIC_NAMES order; the square roots of
    ``mean_squares`` of :class:`halfcar_gym.evaluation.evaluate.EvalResult`); J: Eq. (26) with
    the paper's weights, from the pooled rms of METRIC_NAMES; comfort_per_realization: (R, 2)
    rms of COMFORT_METRIC_NAMES per realisation, or None.
    """

    speed: float
    current_front: float
    current_rear: float
    duration: float
    transient: float
    realizations: int       # roads that ran to the end; the statistics are over these only
    rms: dict[str, float]
    ci95: dict[str, float]
    per_realization: np.ndarray = field(repr=False)
    J: float = math.nan
    diverged: int = 0       # roads whose solution blew up, left out of every statistic
    comfort_per_realization: np.ndarray | None = field(default=None, repr=False)


def check_batch_memory(name: str, realizations, speed: float, dt: float = SUB_STEP) -> int:
    """``realizations`` as an int if a batch of that many cars at ``speed`` [m/s] with step ``dt``
    [s] fits in :data:`MAX_BATCH_BYTES`, else ParameterError naming ``name``.

    A car's share is measured on a batch of one (its road buffer spans the wheelbase at
    ``speed``, so slow cars take more)."""
    if isinstance(realizations, bool) or int(realizations) != realizations or realizations < 1:
        raise ParameterError(f"{name} must be a positive integer, got {realizations!r}")
    one = HalfCarBatch(1, min_speed=speed, dt=dt)
    per_car = sum(a.nbytes for a in vars(one).values() if isinstance(a, np.ndarray))
    fit = MAX_BATCH_BYTES // per_car
    if realizations > fit:
        raise ParameterError(f"{name} must be at most {fit} at {speed:g} m/s: {int(realizations)} roads x "
                             f"{per_car / 1e3:.0f} kB each would hold {realizations * per_car / 2**30:.3g} GiB "
                             f"at once (limit {MAX_BATCH_BYTES / 2**30:g} GiB); split the run over seeds")
    return int(realizations)


def mean_with_ci(samples: np.ndarray, level: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
    """Mean of (R, K) i.i.d. samples and the half-width t * s / sqrt(R) of its interval."""
    x = np.asarray(samples, dtype=float)
    r = x.shape[0]
    mean = x.mean(axis=0)
    if r < 2:
        return mean, np.full_like(mean, np.inf)
    t = stats.t.ppf(0.5 + level / 2.0, r - 1)
    return mean, t * x.std(axis=0, ddof=1) / math.sqrt(r)


def ratio_with_ci(a: np.ndarray, b: np.ndarray, level: float = 0.95) -> tuple[float, float]:
    """Ratio ``q = mean(a) / mean(b)`` of n paired samples and the half-width of its interval.

    For a and b measured on the same stationary records (roads) this estimates ``E[a] / E[b]``
    (for J: the ratio of the stationary indices) whatever their length; the mean of ``a / b``
    would not, since ``E[a / b] != E[a] / E[b]`` for per-road values that scatter.  By the
    delta method q has the half-width of ``mean(a - q b)``, t s / sqrt(n), over ``|mean(b)|``.
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError(f"a and b must be paired 1-d samples, got shapes {a.shape} and {b.shape}")
    if not (np.isfinite(a).all() and np.isfinite(b).all()):
        raise ValueError("a and b must be finite; drop the pairs in which either record diverged")
    ratio = float(a.mean() / b.mean())
    _, half = mean_with_ci((a - ratio * b)[:, None], level)
    return ratio, float(half[0] / abs(b.mean()))


def rms_with_ci(mean_squares: np.ndarray, level: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
    """Pooled rms and the half-width of its confidence interval from (R, K) mean squares.

    The mean of R i.i.d. mean-square estimates has half-width t s / sqrt(R) (Student t); the
    rms is its square root, so by the delta method its half-width is that over 2 rms.
    """
    mean, half_ms = mean_with_ci(mean_squares, level)
    rms = np.sqrt(mean)
    with np.errstate(divide="ignore", invalid="ignore"):
        half = np.where(rms > 0, half_ms / (2.0 * rms), 0.0)
    return rms, half


def simulate_rms(speed: float, current_front: float, current_rear: float, *, duration: float = 100.0,
                 transient: float = 30.0, realizations: int = 20, seed: int = 0,
                 vehicle: VehicleParams | None = None, damper_front: MRDamperParams | None = None,
                 damper_rear: MRDamperParams | None = None, road: RoadParams | None = None,
                 dt: float = SUB_STEP, model: str = "semi-active", road_source: str = "ou",
                 state_bound: float = 100.0, progress: bool = False,
                 integrator: str = "adaptive", comfort: bool = False,
                 speed_index: int = 0, threads: int | None = None) -> MonteCarloResult:
    """Monte-Carlo rms of every metric at constant currents [A] (or forces [N], active model).

    ``duration`` [s] of stationary response is recorded after ``transient`` [s]; the damper's
    slow internal mode, about (C1 + C2) / K1 = 4-6 s, needs a transient of several of those.
    Currents outside [0, current_max] are rejected here (the environments clip instead), and
    speeds outside the environments' :data:`~halfcar_gym.physics.params.SPEED_LIMITS`.  Roads whose
    solution blows up (a state entry non-finite or beyond ``state_bound``, SI units) are counted
    in ``diverged`` and left out of every statistic.  ``integrator``: "adaptive" (default) or
    "fixed" RK4 sub-steps of ``dt`` [s], see :class:`halfcar_gym.physics.simulator.HalfCarBatch`.

    With ``comfort=True`` the rms also holds the ISO 2631-1 weighted accelerations of
    :data:`~halfcar_gym.physics.metrics.COMFORT_METRIC_NAMES`: the heave and pitch accelerations are
    sampled at the end of every sub-step ``dt`` and filtered per car from the start (the
    filters' states carried across chunks) with the weightings discretised at ``dt``
    (first-order hold, :func:`halfcar_gym.analysis.comfort.discretize`; its response is within 0.03 %
    of the continuous one to 20 Hz and 0.5 % to 80 Hz at 0.5 ms).  Stepping one sub-step at a
    time costs about four times the run time of the default chunked run, which is unchanged.

    ``seed`` and ``speed_index`` (an integer >= 0, default 0) choose the roads by the package's
    one seeding scheme, :func:`halfcar_gym.physics.road.road_generators`: realisation k is the road
    of :func:`halfcar_gym.evaluation.evaluate.evaluate` (and of the benchmark) at that speed index
    with the same ``seed``.  ``threads``: the cars split over threads as in
    :class:`~halfcar_gym.physics.simulator.HalfCarBatch` (default all cores; the same bits).
    """
    speed = check_real("speed", speed, *SPEED_LIMITS)
    duration = check_real("duration", duration, 0.0, strict_low=True)
    transient = check_real("transient", transient, 0.0)
    check_batch_memory("realizations", realizations, speed, dt)
    batch = HalfCarBatch(int(realizations), model=model, vehicle=vehicle, damper_front=damper_front,
                         damper_rear=damper_rear, road=road, dt=dt, min_speed=speed,
                         road_source=road_source, state_bound=math.inf if comfort else state_bound,
                         integrator=integrator, substeps=1 if comfort else 10, threads=threads)
    if batch.kind == kernels.SEMI_ACTIVE:
        check_real("current_front", current_front, 0.0, batch.damper_front.current_max)
        check_real("current_rear", current_rear, 0.0, batch.damper_rear.current_max)
    if isinstance(speed_index, bool) or not isinstance(speed_index, int | np.integer) or speed_index < 0:
        raise ParameterError(f"speed_index must be an integer >= 0, got {speed_index!r}")
    batch.reset(speed, road_generators(seed, int(speed_index), batch.n))
    act = np.array([current_front, current_rear], dtype=float)
    n_trans = int(round(transient / dt))
    n_rec = int(round(duration / dt))
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=n_trans + n_rec, unit="step", unit_scale=True, desc=f"V={speed:g} m/s")
    if comfort:
        total, weighted = _run_with_comfort(batch, act, n_trans, n_rec, dt, bar, state_bound)
    else:
        total, weighted = _run(batch, act, n_trans, n_rec, bar), None
    if bar is not None:
        bar.close()
    ok = ~batch.diverged
    if not ok.any():
        hint = ("use integrator='adaptive' or a smaller integration step" if integrator == "fixed" else
                "the road may be too rough for the model at this speed; else use a smaller integration step")
        raise SimulationDiverged(f"all {batch.n} realisations diverged at speed {speed} m/s with "
                                 f"dt = {dt} s ({integrator} integrator): {hint}")
    ms = total[ok] / n_rec
    names = METRIC_NAMES
    if weighted is not None:
        ms = np.column_stack([ms, weighted[ok] / n_rec])
        names = METRIC_NAMES + COMFORT_METRIC_NAMES
    rms, half = rms_with_ci(ms)
    rms_d = dict(zip(names, map(float, rms)))
    per = np.sqrt(ms)
    return MonteCarloResult(
        speed=speed, current_front=float(current_front), current_rear=float(current_rear),
        duration=duration, transient=transient, realizations=int(ok.sum()), rms=rms_d,
        ci95=dict(zip(names, map(float, half))), per_realization=per[:, :len(METRIC_NAMES)],
        J=performance_index(rms_d), diverged=int((~ok).sum()),
        comfort_per_realization=None if weighted is None else per[:, len(METRIC_NAMES):])


def _run(batch: HalfCarBatch, act: np.ndarray, n_trans: int, n_rec: int, bar) -> np.ndarray:
    """Sums over the recorded sub-steps of each squared metric (N, 8), in chunks of sub-steps."""
    chunk = 20_000
    total = np.zeros((batch.n, len(METRIC_NAMES)))
    done = 0
    while done < n_trans + n_rec:
        m = min(chunk, (n_trans - done) if done < n_trans else (n_trans + n_rec - done))
        ms = batch.run(act, m)
        if done >= n_trans:
            total += ms * m
        done += m
        if bar is not None:
            bar.update(m)
    return total


def _run_with_comfort(batch: HalfCarBatch, act: np.ndarray, n_trans: int, n_rec: int, dt: float,
                      bar, state_bound: float) -> tuple[np.ndarray, np.ndarray]:
    """As :func:`_run`, one sub-step at a time, plus the sums of the squared Wk-weighted heave and
    We-weighted pitch accelerations (N, 2) over the recorded samples.

    The accelerations are the metrics at the end of each sub-step (``StepResult.last``); each
    car's filters run in time order from rest at the start of the transient.  ``batch`` is built
    without a state bound (non-finite states still stop a car); ``state_bound`` is checked where
    the kernel checks it in :func:`_run`, after each of its calls of up to ``batch._chunk``
    sub-steps within a chunk, so the same roads count as diverged.
    """
    filters = (RowFilter(discretize("Wk", dt), batch.n), RowFilter(discretize("We", dt), batch.n))
    chunk, block = 20_000, batch._chunk
    buf = np.empty((2, batch.n, block))
    total = np.zeros((batch.n, len(METRIC_NAMES)))
    done = 0
    while done < n_trans + n_rec:
        m = min(chunk, (n_trans - done) if done < n_trans else (n_trans + n_rec - done))
        record = done >= n_trans
        for b0 in range(0, m, block):
            mb = min(block, m - b0)
            for j in range(mb):
                res = batch.step(act)             # batch.substeps == 1: one sub-step of dt
                if record:
                    total += res.mean_square
                buf[0, :, j] = res.last[:, 0]
                buf[1, :, j] = res.last[:, 1]
            for q, f in enumerate(filters):
                f.push(buf[q, :, :mb], start=0 if record else mb)
            batch.diverged |= ~(np.abs(batch.state) < state_bound).all(axis=1)
        done += m
        if bar is not None:
            bar.update(m)
    return total, np.column_stack([filters[0].sum_squares, filters[1].sum_squares])
