"""``halfcar_gym/HalfCarActive-v0``: the active half car (Eqs. 21-24) with two force actuators."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from halfcar_gym.physics.params import RoadParams, VehicleParams

from .base import HalfCarEnv, build_config

__all__ = ["HalfCarActiveEnv"]


class HalfCarActiveEnv(HalfCarEnv):
    """
    ## Description

    The active half car of the paper (Eqs. 21-24), the model of the H-infinity preview design:
    the body and wheels of ``HalfCarMR-v0`` with passive suspensions (springs K_f, K_r and
    dampers C_f, C_r) and an ideal force actuator in parallel with each, on the same random
    road (Eq. 1) at speed V.  The agent sets the two actuator forces; the same preview sensor
    reports the road ahead of the front wheel.  Integrated by the compiled kernel of
    :mod:`halfcar_gym.physics.kernels` through :class:`halfcar_gym.physics.simulator.HalfCarBatch` (RK4,
    0.5 ms sub-steps).

    ## Action Space

    ``Box(-1, 1, (2,), float32)``: the front and rear actuator forces on the body (positive
    pushes the body up and the wheel down), ``u = a * force_max`` [N], ``force_max`` = 2000 N
    by default.  Held constant over the control period (5 ms).  An action outside [-1, 1] is
    clipped and flagged in ``info["action_clipped"]``; a NaN or infinite action raises
    ``ValueError``.  The forces applied are in ``info["forces"]`` [N].

    ## Observation Space

    ``Box(low, high, (13 + P + M',), float32)`` with ``P = preview_points`` (0 if
    ``preview_distance = 0``) and M' stored road elevations (0 unless ``road_memory > 0``).
    With ``observation="measured"`` (default), P = 10,
    ``preview_distance = 5``:

    | Num | Observation                                   | Min   | Max  | Unit    |
    |-----|-----------------------------------------------|-------|------|---------|
    | 0   | front suspension stroke y_c + a theta - y_f   | -1    | 1    | m       |
    | 1   | rear suspension stroke y_c - b theta - y_r    | -1    | 1    | m       |
    | 2   | front stroke rate                             | -50   | 50   | m/s     |
    | 3   | rear stroke rate                              | -50   | 50   | m/s     |
    | 4   | body heave rate dy_c                          | -10   | 10   | m/s     |
    | 5   | body pitch rate dtheta                        | -10   | 10   | rad/s   |
    | 6   | body heave acceleration                       | -200  | 200  | m/s^2   |
    | 7   | body pitch acceleration                       | -200  | 200  | rad/s^2 |
    | 8   | front wheel acceleration                      | -5000 | 5000 | m/s^2   |
    | 9   | rear wheel acceleration                       | -5000 | 5000 | m/s^2   |
    | 10  | front actuator force (applied)                | -2000 | 2000 | N       |
    | 11  | rear actuator force (applied)                 | -2000 | 2000 | N       |
    | 12  | speed V                                       | 1     | 50   | m/s     |
    | 13  | road elevation 0.5 m ahead of the front wheel | -1    | 1    | m       |
    | 14  | road elevation 1 m ahead of the front wheel   | -1    | 1    | m       |
    | 15  | road elevation 1.5 m ahead of the front wheel | -1    | 1    | m       |
    | 16  | road elevation 2 m ahead of the front wheel   | -1    | 1    | m       |
    | 17  | road elevation 2.5 m ahead of the front wheel | -1    | 1    | m       |
    | 18  | road elevation 3 m ahead of the front wheel   | -1    | 1    | m       |
    | 19  | road elevation 3.5 m ahead of the front wheel | -1    | 1    | m       |
    | 20  | road elevation 4 m ahead of the front wheel   | -1    | 1    | m       |
    | 21  | road elevation 4.5 m ahead of the front wheel | -1    | 1    | m       |
    | 22  | road elevation 5 m ahead of the front wheel   | -1    | 1    | m       |

    Preview point k (k = 1..P) lies ``k * preview_distance / P`` metres ahead of the front
    wheel; ``road_memory`` appends the stored road as in ``HalfCarMR-v0``.  Rows 10-11 are
    bounded by ``force_max``.  With ``observation="full"`` the first ten
    rows are replaced by the eight mechanical states, exactly as in ``HalfCarMR-v0``:

    | Num | Observation                                   | Min   | Max  | Unit    |
    |-----|-----------------------------------------------|-------|------|---------|
    | 0   | body heave y_c                                | -1    | 1    | m       |
    | 1   | body heave rate dy_c                          | -10   | 10   | m/s     |
    | 2   | body pitch theta                              | -1    | 1    | rad     |
    | 3   | body pitch rate dtheta                        | -10   | 10   | rad/s   |
    | 4   | front wheel position y_f                      | -1    | 1    | m       |
    | 5   | front wheel velocity dy_f                     | -50   | 50   | m/s     |
    | 6   | rear wheel position y_r                       | -1    | 1    | m       |
    | 7   | rear wheel velocity dy_r                      | -50   | 50   | m/s     |
    | 8   | front actuator force (applied)                | -2000 | 2000 | N       |
    | 9   | rear actuator force (applied)                 | -2000 | 2000 | N       |
    | 10  | speed V                                       | 1     | 50   | m/s     |
    | 11  | road elevation 0.5 m ahead of the front wheel | -1    | 1    | m       |
    | ... | (as rows 13-22 above)                         |       |      |         |
    | 20  | road elevation 5 m ahead of the front wheel   | -1    | 1    | m       |

    Bounds are for roads up to ISO 8608 class D; on rougher roads every bound except those of
    the force and the speed is multiplied by ``sigma / sigma_D`` (0.0184 m).  Values beyond a
    bound are clipped to it.

    ## Rewards

    Minus the paper's performance index, Eq. (26), over the step, ``r = -sum_i rho_i E[m_i^2]``
    with E the mean over the step's sub-steps, for the metrics of
    :data:`halfcar_gym.physics.metrics.METRIC_NAMES`; here ``force_front`` / ``force_rear`` are the
    actuator forces.  Each term is in ``info`` under the metric's name.  Paper weights by
    default, rho = (1, 1, 31.623, 98.958, 5551.6, 1224.1, 1.64e-6, 2.11e-8);
    ``reward_weights="normalized"`` uses ``1 / E_passive[m_i^2]`` of the passive car (0 N) at
    the middle of the speed range, and ``1 / force_max^2`` for the two forces (zero for the
    passive car).

    ## Starting State

    A new stationary road realisation and, with ``speed_range``, a uniform speed, drawn from
    ``self.np_random``; the car starts in static equilibrium on the road under its wheels with
    zero forces.

    ## Episode End

    Terminates if ``stroke_limit`` is set and a stroke exceeds it at the end of a step, or on a
    numerical blow-up (``info["diverged"]`` True, last finite observation, reward
    ``-divergence_penalty``); a further ``step()`` then raises ``gymnasium.error.ResetNeeded``
    until ``reset()``.  Truncated after ``max_episode_steps`` (2000 steps = 10 s by default, set
    at registration) by gymnasium's ``TimeLimit`` wrapper, as in ``HalfCarMR-v0``: the
    environment does not see it, further steps through the wrapper return ``truncated = True``.

    ## Arguments

    ```python
    import gymnasium as gym
    import halfcar_gym
    env = gym.make("halfcar_gym/HalfCarActive-v0", speed=20.0, force_max=3000.0)
    ```

    - ``render_mode``: None, ``"rgb_array"`` or ``"human"``.
    - ``force_max``: actuator force bound in (0, 1e5] [N] (default 2000).
    - ``speed``, ``speed_range``, ``speed_choices``, ``road``, ``road_class``, ``control_period``,
      ``sub_step``, ``integrator``, ``preview_distance``, ``preview_points``, ``road_memory``,
      ``observation``, ``reward_weights``, ``stroke_limit``, ``divergence_penalty``, ``vehicle``:
      as in ``HalfCarMR-v0``; the
      passive dampers are ``vehicle.damping_front`` / ``damping_rear`` (C_f = 400, C_r = 450
      N s/m).

    Every invalid argument raises :class:`halfcar_gym.envs.base.EnvArgumentError` (a
    ``ValueError``) naming it and its allowed range.

    ## Version History

    - v0: initial version.
    """

    def __init__(self, render_mode: str | None = None, *, speed: float | None = None,
                 speed_range: tuple[float, float] | None = None,
                 speed_choices: Sequence[float] | None = None, road: RoadParams | None = None,
                 road_class: str | None = None, control_period: float = 0.005,
                 sub_step: float = 0.0005, integrator: str = "adaptive", preview_distance: float = 5.0,
                 preview_points: int = 10,
                 road_memory: float = 0.0, observation: str = "measured",
                 reward_weights: str | Mapping[str, float] = "paper",
                 stroke_limit: float | None = None, divergence_penalty: float = 1000.0,
                 vehicle: VehicleParams | None = None, force_max: float = 2000.0):
        config = build_config(
            "active", speed=speed, speed_range=speed_range, speed_choices=speed_choices, road=road,
            road_class=road_class,
            control_period=control_period, sub_step=sub_step, integrator=integrator,
            preview_distance=preview_distance,
            preview_points=preview_points, road_memory=road_memory, observation=observation,
            reward_weights=reward_weights,
            stroke_limit=stroke_limit, divergence_penalty=divergence_penalty, vehicle=vehicle,
            force_max=force_max)
        super().__init__(config, render_mode)
