"""``halfcar_gym/HalfCarActive-v0``: the active half car (Eqs. 21-24) with two force actuators."""

from __future__ import annotations

from halfcar_gym import ACTIVE_ENV

from .env import HalfCarEnv, ModelDescription, model_env_class

__all__ = ["HalfCarActiveEnv", "ACTIVE_DESCRIPTION"]

ACTIVE_DESCRIPTION = ModelDescription(
    model="active",
    env_id=ACTIVE_ENV,
    description="""\
The active half car of the paper (Eqs. 21-24), the model of the H-infinity preview design:
the body and wheels of ``HalfCarMR-v0`` with passive suspensions (springs K_f, K_r and
dampers C_f, C_r) and an ideal force actuator in parallel with each, on the same random
road (Eq. 1) at speed V.  The agent sets the two actuator forces; the same preview sensor
reports the road ahead of the front wheel.  Integrated by the compiled kernel of
:mod:`halfcar_gym.physics.kernels` through :class:`halfcar_gym.physics.simulator.HalfCarBatch`
(RK4, 0.5 ms sub-steps).""",
    action_space="""\
``Box(-1, 1, (2,), float32)``: the front and rear actuator forces on the body (positive
pushes the body up and the wheel down), ``u = a * force_max`` [N], ``force_max`` = {p[force_max]} N
by default (:data:`halfcar_gym.physics.params.FORCE_MAX`).  Held constant over the control
period ({p[control_ms]} ms by default).  An action outside [-1, 1] is clipped and flagged in
``info["action_clipped"]``; a NaN or infinite action raises ``ValueError``.  The forces
applied are in ``info["forces"]`` [N].""",
    applied_bounds="The applied forces are bounded by ``[-force_max, force_max]``.",
    rewards="""\
Minus the paper's performance index, Eq. (26), over the step, ``r = -sum_i rho_i E[m_i^2]``
with E the mean over the step's sub-steps, for the metrics of
:data:`halfcar_gym.physics.metrics.METRIC_NAMES`; here ``force_front`` / ``force_rear`` are the
actuator forces.  Paper weights by default,
rho = (1, 1, 31.623, 98.958, 5551.6, 1224.1, 1.64e-6, 2.11e-8);
``reward_weights="normalized"`` uses ``1 / E_passive[m_i^2]`` of the passive car (0 N) at
the middle of the speed range, and ``1 / force_max^2`` for the two forces (zero for the
passive car).""",
    starting_state="""\
A new stationary road realisation and, with ``speed_range``, a uniform speed, drawn from
``self.np_random``; the car starts in static equilibrium on the road under its wheels with
zero forces.""",
    example='env = gym.make("halfcar_gym/HalfCarActive-v0", speed=20.0, force_max=3000.0)',
    arguments="""\
- ``force_max``: actuator force bound in (0, 1e5] [N] (default {p[force_max]}); the passive dampers are
  ``vehicle.damping_front`` / ``damping_rear`` (C_f = 400, C_r = 450 N s/m).""",
)


@model_env_class
class HalfCarActiveEnv(HalfCarEnv):
    description = ACTIVE_DESCRIPTION
