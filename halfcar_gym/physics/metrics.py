"""Response metrics shared by simulation, analysis, environments and reports.

The names key every ``rms`` mapping of the analysis and evaluation results (SI units).  In the
``info`` of an environment step the same names key another quantity of the same metric: its
weighted mean-square term ``rho_i E[m_i^2]`` of the reward over the step (not an rms; see
:data:`halfcar_gym.envs.env.INFO_TERMS`).

========================  ==========================================  ==========
name                      quantity                                    unit
========================  ==========================================  ==========
``heave_acc``             body (sprung mass) vertical acceleration    m s^-2
``pitch_acc``             body pitch acceleration                     rad s^-2
``stroke_front``          suspension deflection y_c + a theta - y_f   m
``stroke_rear``           suspension deflection y_c - b theta - y_r   m
``tire_front``            tyre deflection y_f - h_f (road holding)    m
``tire_rear``             tyre deflection y_r - h_r                   m
``force_front``           control force on the body: MR damper force  N
                          (semi-active) or actuator force (active)
``force_rear``            as above, rear                              N
========================  ==========================================  ==========

The paper's performance index, Eq. (26), is ``J = sum_i rho_i E[m_i^2]`` over these eight
metrics in this order (J2 is the *pitch acceleration*; the printed E[dtheta^2] is a misprint).

Ride comfort by ISO 2631-1 (:mod:`halfcar_gym.analysis.comfort`) adds :data:`COMFORT_METRIC_NAMES` to
the ``rms`` mappings of the analysis and the Monte-Carlo simulation; they are not part of J:

========================  ==========================================  ==========
``heave_acc_wk``          Wk-weighted body vertical acceleration at   m s^-2
                          the centre of gravity
``pitch_acc_we``          We-weighted body pitch acceleration         rad s^-2
========================  ==========================================  ==========
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

METRIC_NAMES: tuple[str, ...] = (
    "heave_acc",
    "pitch_acc",
    "stroke_front",
    "stroke_rear",
    "tire_front",
    "tire_rear",
    "force_front",
    "force_rear",
)

METRIC_UNITS: dict[str, str] = {
    "heave_acc": "m/s^2",
    "pitch_acc": "rad/s^2",
    "stroke_front": "m",
    "stroke_rear": "m",
    "tire_front": "m",
    "tire_rear": "m",
    "force_front": "N",
    "force_rear": "N",
}

#: ISO 2631-1 frequency-weighted accelerations (not in J); see :mod:`halfcar_gym.analysis.comfort`.
COMFORT_METRIC_NAMES: tuple[str, ...] = ("heave_acc_wk", "pitch_acc_we")

COMFORT_METRIC_UNITS: dict[str, str] = {"heave_acc_wk": "m/s^2", "pitch_acc_we": "rad/s^2"}

#: rho_1 .. rho_8 of Eq. (26), paper section 5.3.
PAPER_WEIGHTS: dict[str, float] = dict(
    zip(METRIC_NAMES, (1.0, 1.0, 31.623, 98.958, 5551.6, 1224.1, 1.64e-6, 2.11e-8))
)


def weight_vector(weights: Mapping[str, float] | None = None) -> np.ndarray:
    """The eight weights in METRIC_NAMES order (paper's weights when ``None``)."""
    w = PAPER_WEIGHTS if weights is None else weights
    missing = set(METRIC_NAMES) - set(w)
    if missing:
        raise ValueError(f"weights is missing {sorted(missing)}; needs all of {METRIC_NAMES}")
    return np.array([float(w[k]) for k in METRIC_NAMES])


def performance_index(rms: Mapping[str, float], weights: Mapping[str, float] | None = None) -> float:
    """J of Eq. (26) from rms values: sum of rho_i * rms_i^2."""
    w = weight_vector(weights)
    return float(sum(wi * float(rms[k]) ** 2 for wi, k in zip(w, METRIC_NAMES)))
