"""Equivalent linearization of the MR dampers' Bouc-Wen law on a random road (section 4.1).

For zero-mean jointly Gaussian v = dy_1 - dy_wheel and z, the Bouc-Wen law with n = 1,
``dz/dt = -gamma |v| z - beta v |z| + A v`` (Eqs. 12-13), is replaced by
``dz/dt = -C_h v - K_h z`` (Eqs. 14-15) with the mean-square optimal coefficients (Eqs. 16-19 as
corrected: the printed formulas lost their square roots; sigma are standard deviations)::

    C_h = sqrt(2/pi) (gamma E[v z] / sigma_v + beta sigma_z) - A
    K_h = sqrt(2/pi) (gamma sigma_v + beta E[v z] / sigma_z)

The moments come from the stationary covariance of the equivalent linear model with the
delayed rear input (:func:`halfcar_gym.analysis.covariance.delayed_lyapunov`), so the coefficients solve
a fixed-point problem theta = G(theta), theta = [C_hf, K_hf, C_hr, K_hr].  The plain iteration
of the paper oscillates (dG/dC_h is close to -1 at high speeds); here it is solved by Anderson
acceleration (memory 3, mixing 0.7 on C_h and 1 on K_h) started from one evaluation with a
stiff Bouc-Wen element (K_h = 1e4 s^-1), which fixes the scale of K_h.  Convergence means a
relative fixed-point residual ``max_i |G_i - theta_i| / |G_i|`` below ``tol``; the reported
statistics are those of the model at the returned coefficients.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np

from halfcar_gym.analysis.comfort import stationary_comfort_rms
from halfcar_gym.analysis.covariance import UnstableSystemError, delayed_lyapunov, stationary_response
from halfcar_gym.analysis.linear import BoucWenCoefficients, LinearModel, SemiActiveFamily, semi_active_family
from halfcar_gym.physics.params import MRDamperParams, RoadParams, VehicleParams

__all__ = [
    "LinearizationWarning",
    "LinearizationResult",
    "equivalent_coefficients",
    "equivalent_linearization",
    "linearization_sweep",
]

_S2P = math.sqrt(2.0 / math.pi)
_MIX = np.array([0.7, 1.0, 0.7, 1.0])     # Anderson mixing for [C_hf, K_hf, C_hr, K_hr]
_K_STIFF = 1e4                            # K_h of the starting evaluation [s^-1]


class LinearizationWarning(UserWarning):
    """The equivalent-linearization iteration stopped before reaching its tolerance."""


@dataclass(frozen=True, eq=False)
class LinearizationResult:
    """Outcome of :func:`equivalent_linearization` (SI units).

    coefficients: the equivalent C_h [-], K_h [s^-1] per damper; iterations: evaluations of
    the covariance (Lyapunov solves) used; residual: final relative fixed-point residual;
    rms: metric name -> rms of the equivalent linear model, the METRIC_NAMES and the
    COMFORT_METRIC_NAMES (ISO 2631-1 weighted accelerations, exact: the weighting filters'
    states appended to the model); J: Eq. (26) over METRIC_NAMES (paper weights unless
    given); sigma_v [m/s], sigma_z [m], corr_vz [-]: Gaussian moments of the Bouc-Wen
    variables (front, rear); model, state_covariance: the final linear model and its P.
    """

    speed: float
    current_front: float
    current_rear: float
    coefficients: BoucWenCoefficients
    iterations: int
    converged: bool
    residual: float
    rms: dict[str, float]
    J: float
    sigma_v: tuple[float, float]
    sigma_z: tuple[float, float]
    corr_vz: tuple[float, float]
    model: LinearModel = field(repr=False)
    state_covariance: np.ndarray = field(repr=False)


def _moment_rows(fam: SemiActiveFamily) -> np.ndarray:
    """Rows [v_f, z_f, v_r, z_r] over the state vector."""
    n = fam.F0.shape[0]
    rows = np.zeros((4, n))
    for c in range(2):
        rows[2 * c] = fam.v_rows[c]
        rows[2 * c + 1, fam.z_index[c]] = 1.0
    return rows


def _moments(cov: np.ndarray):
    """(sigma_v, sigma_z, E[v z]) per damper from the covariance of [v_f, z_f, v_r, z_r]."""
    return [(math.sqrt(max(float(cov[i, i]), 0.0)), math.sqrt(max(float(cov[i + 1, i + 1]), 0.0)),
             float(cov[i, i + 1])) for i in (0, 2)]


def equivalent_coefficients(moments, damper_front: MRDamperParams,
                            damper_rear: MRDamperParams) -> np.ndarray:
    """Eqs. (16)-(19) (corrected): [C_hf, K_hf, C_hr, K_hr] from (sigma_v, sigma_z, E[vz]) pairs."""
    out = np.empty(4)
    for c, dp in enumerate((damper_front, damper_rear)):
        sv, sz, evz = moments[c]
        if not (sv > 0.0 and sz > 0.0):
            raise FloatingPointError("zero Bouc-Wen variance: the linearization is undefined")
        out[2 * c] = _S2P * (dp.gamma * evz / sv + dp.beta * sz) - dp.a_bw
        out[2 * c + 1] = _S2P * (dp.gamma * sv + dp.beta * evz / sz)
    return out


class _Map:
    """theta -> G(theta) for one family (only the Bouc-Wen moments are computed)."""

    def __init__(self, fam: SemiActiveFamily):
        self.fam = fam
        t = fam.template
        self.d1, self.d2, self.q, self.tw = t.D1, t.D2, t.noise_intensity, t.delay
        self.rows = _moment_rows(fam)
        self.evaluations = 0

    def __call__(self, theta: np.ndarray):
        self.evaluations += 1
        F = self.fam.system_matrix(theta)
        mom = _moments(delayed_lyapunov(F, self.d1, self.d2, self.q, self.tw, rows=self.rows))
        g = equivalent_coefficients(mom, self.fam.damper_front, self.fam.damper_rear)
        return g, mom


def _relative_residual(theta: np.ndarray, g: np.ndarray) -> float:
    scale = np.maximum(np.abs(g), 1e-300)
    return float(np.max(np.abs(g - theta) / scale))


def anderson(gmap, x: np.ndarray, mix: np.ndarray, tol: float, max_iterations: int, memory: int, spent: int = 0):
    """Solve ``theta = G(theta)`` by Anderson acceleration (``memory`` differences, mixing ``mix``).

    ``gmap(theta)`` returns ``(G(theta), aux)`` and may raise UnstableSystemError or
    FloatingPointError, upon which the iterate steps halfway back toward the last good one.
    ``spent``: evaluations already made (they count against ``max_iterations``).  Returns
    ``(theta, G(theta), aux, evaluations, converged, residual)`` of the last successful
    evaluation, ``evaluations`` including the spent ones; converged means a relative residual
    ``max_i |G_i - theta_i| / |G_i|`` below tol.
    """
    xs: list[np.ndarray] = []
    fs: list[np.ndarray] = []
    last = None            # (x, g, aux) of the last successful evaluation
    residual = math.inf
    converged = False
    evaluations = spent
    while evaluations < max_iterations:
        evaluations += 1
        try:
            g, aux = gmap(x)
        except (UnstableSystemError, FloatingPointError):
            if not xs:
                raise
            x = 0.5 * (x + xs[-1])               # step back toward the last good iterate
            continue
        last = (x, g, aux)
        residual = _relative_residual(x, g)
        if residual < tol:
            converged = True
            break
        f = g - x
        xs.append(x.copy())
        fs.append(f)
        if len(xs) > memory + 1:
            xs.pop(0)
            fs.pop(0)
        if len(xs) == 1:
            x = x + mix * f
        else:
            df = np.diff(np.array(fs), axis=0).T          # (p, k)
            dx = np.diff(np.array(xs), axis=0).T
            gam = np.linalg.lstsq(df, f, rcond=None)[0]
            x = x + mix * f - (dx + mix[:, None] * df) @ gam
    if last is None:
        raise UnstableSystemError("no stable equivalent linear model was found")
    return (*last, evaluations, converged, residual)


def equivalent_linearization(speed: float, current_front: float, current_rear: float, *,
                             vehicle: VehicleParams | None = None,
                             damper_front: MRDamperParams | None = None,
                             damper_rear: MRDamperParams | None = None,
                             road: RoadParams | None = None,
                             initial: BoucWenCoefficients | None = None,
                             tol: float = 1e-6, max_iterations: int = 50, memory: int = 3,
                             weights: Mapping[str, float] | None = None) -> LinearizationResult:
    """Stationary response of the semi-active car by equivalent linearization (Eqs. 14-20).

    Parameters
    ----------
    speed : V > 0 [m/s].  current_front, current_rear : damper currents in [0, current_max] [A].
    vehicle, damper_front, damper_rear, road : parameters (paper defaults).
    initial : starting coefficients (e.g. the solution at a nearby speed); by default one
        evaluation with a stiff Bouc-Wen element sets the scale.
    tol : relative fixed-point residual to reach; max_iterations : covariance evaluations
        allowed; memory : Anderson history length; weights : rho_i of Eq. (26).

    Warns with :class:`LinearizationWarning` (and returns ``converged=False``) if the
    tolerance is not reached.  Raises ValueError for bad input (the message names the field).
    """
    fam = semi_active_family(speed, current_front, current_rear, vehicle=vehicle,
                             damper_front=damper_front, damper_rear=damper_rear, road=road)
    if not (tol > 0.0):
        raise ValueError(f"tol must be positive, got {tol}")
    if int(max_iterations) < 1 or int(memory) < 0:
        raise ValueError("max_iterations must be >= 1 and memory >= 0")
    max_iterations = int(max_iterations)
    if fam.template.noise_intensity == 0.0:       # flat road: no motion, small-motion limit
        coef = BoucWenCoefficients.small_motion(fam.damper_front, fam.damper_rear)
        model = fam.model(coef)
        n = model.n_states
        resp = stationary_response(model, weights, P=np.zeros((n, n)))
        return LinearizationResult(fam.template.speed, fam.current_front, fam.current_rear, coef,
                                   0, True, 0.0, {**resp.rms, **stationary_comfort_rms(model)}, resp.J,
                                   (0.0, 0.0), (0.0, 0.0), (0.0, 0.0), model, resp.state_covariance)
    gmap = _Map(fam)
    if initial is None:
        a_f, a_r = fam.damper_front.a_bw, fam.damper_rear.a_bw
        g, _ = gmap(np.array([-0.5 * a_f, _K_STIFF, -0.5 * a_r, _K_STIFF]))
        x = np.array([-0.5 * a_f, g[1], -0.5 * a_r, g[3]])
    else:
        x = initial.as_array() if isinstance(initial, BoucWenCoefficients) \
            else np.asarray(initial, dtype=float).copy()

    x, g, mom, evaluations, converged, residual = anderson(gmap, x, _MIX, tol, max_iterations, memory,
                                                               gmap.evaluations)
    if not converged:
        warnings.warn(LinearizationWarning(
            f"equivalent linearization did not converge at V = {fam.template.speed:g} m/s, "
            f"currents {fam.current_front:g}/{fam.current_rear:g} A: relative residual "
            f"{residual:.3g} > tol {tol:g} after {evaluations} iterations"), stacklevel=2)
    coef = BoucWenCoefficients.from_array(x)
    model = fam.model(coef)
    resp = stationary_response(model, weights)
    rho = tuple(m[2] / (m[0] * m[1]) for m in mom)
    return LinearizationResult(
        speed=fam.template.speed, current_front=fam.current_front, current_rear=fam.current_rear,
        coefficients=coef, iterations=evaluations, converged=converged, residual=residual,
        rms={**{k: resp.rms[k] for k in model.output_names}, **stationary_comfort_rms(model)}, J=resp.J,
        sigma_v=(mom[0][0], mom[1][0]), sigma_z=(mom[0][1], mom[1][1]), corr_vz=rho,
        model=model, state_covariance=resp.state_covariance)


def linearization_sweep(speeds: Iterable[float], current_front: float, current_rear: float, *,
                        warm_start: bool = True, **kwargs) -> list[LinearizationResult]:
    """:func:`equivalent_linearization` at each speed [m/s], in the given order.

    With ``warm_start`` each solve starts from the previous speed's coefficients (the first
    from the default start); keyword arguments are passed on.
    """
    out: list[LinearizationResult] = []
    prev = None
    for v in speeds:
        res = equivalent_linearization(v, current_front, current_rear,
                                       initial=prev if warm_start else None, **kwargs)
        if res.converged:
            prev = res.coefficients
        out.append(res)
    return out
