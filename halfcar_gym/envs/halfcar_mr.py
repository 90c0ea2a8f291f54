"""``halfcar_gym/HalfCarMR-v0``: the semi-active half car with two MR dampers on a random road."""

from __future__ import annotations

from halfcar_gym import MR_ENV

from .env import HalfCarEnv, ModelDescription, model_env_class

__all__ = ["HalfCarMREnv", "MR_DESCRIPTION"]

MR_DESCRIPTION = ModelDescription(
    model="semi-active",
    env_id=MR_ENV,
    description="""\
The nonlinear half car of the paper (Eqs. 4-13): a body of mass M and pitch inertia I on
two wheels, front and rear, each with a suspension spring, a tyre spring and a
magnetorheological (MR) damper described by the modified Bouc-Wen model (Spencer et al.,
1997), driving at speed V over a random road whose elevation is the exponentially
correlated process of Eq. (1) (ISO 8608 class D by default).  The rear wheel meets the
front wheel's road (a + b) / V seconds later.  The agent sets the two coil currents; a
preview sensor reports the road ahead of the front wheel.  The physics is integrated by the
compiled kernel of :mod:`halfcar_gym.physics.kernels` (RK4, 0.5 ms sub-steps) through
:class:`halfcar_gym.physics.simulator.HalfCarBatch`; this class adds nothing to it.""",
    action_space="""\
``Box(-1, 1, (2,), float32)``: the front and rear damper currents, mapped linearly onto
``[0, I_max]``: ``I = (a + 1) / 2 * I_max`` [A], ``I_max = MRDamperParams.current_max``
(1.5 A).  Held constant over the control period ({p[control_ms]} ms by default).  An action outside [-1, 1]
is clipped and flagged in ``info["action_clipped"]``; a NaN or infinite action raises
``ValueError``.  The currents applied are in ``info["currents"]`` [A].""",
    applied_bounds="The applied currents are bounded by ``[0, I_max]`` of each damper.",
    rewards="""\
Minus the paper's performance index, Eq. (26), over the step:
``r = -sum_i rho_i E[m_i^2]``, where E is the mean over the step's sub-steps and ``m_i``
are, in order, the body heave acceleration [m/s^2], the body pitch acceleration [rad/s^2]
(the printed E[dtheta^2] is a misprint), the front and rear suspension strokes [m], the
front and rear tyre deflections y_f - h_f, y_r - h_r [m] and the front and rear damper
forces on the body [N] (the names of :data:`halfcar_gym.physics.metrics.METRIC_NAMES`).  The
paper's weights (section 5.3) are the default:
rho = (1, 1, 31.623, 98.958, 5551.6, 1224.1, 1.64e-6, 2.11e-8).
``reward_weights="normalized"`` uses ``rho_i = 1 / E_passive[m_i^2]``, the passive car's
(0 A) mean squares at the middle of the speed range, so that each term is about 1 for the
passive car; they come from a short fixed-seed Monte-Carlo run, cached per configuration.""",
    starting_state="""\
Each episode draws a new road realisation (stationary, Eq. 1) and, with ``speed_range``, a
speed uniformly in the range, all from ``self.np_random``.  The car starts in static
equilibrium on the road under its wheels with zero currents, the dampers' internal nodes at
the wheels and z = 0.  The damper's slow internal mode, about (C1 + C2) / K1 = 4-6 s, makes
the first seconds a transient.""",
    example='env = gym.make("halfcar_gym/HalfCarMR-v0", speed=15.0, road_class="C", preview_distance=3.0)',
    arguments="""\
- ``damper_front``, ``damper_rear``: :class:`halfcar_gym.physics.params.MRDamperParams` (paper's
  values; ``current_max`` sets I_max [A], ``current_time_constant`` a current lag [s]).""",
)


@model_env_class
class HalfCarMREnv(HalfCarEnv):
    description = MR_DESCRIPTION
