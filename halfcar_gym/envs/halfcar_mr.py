"""``halfcar_gym/HalfCarMR-v0``: the semi-active half car with two MR dampers on a random road."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from halfcar_gym.physics.params import MRDamperParams, RoadParams, VehicleParams

from .base import HalfCarEnv, build_config

__all__ = ["HalfCarMREnv"]


class HalfCarMREnv(HalfCarEnv):
    """
    ## Description

    The nonlinear half car of the paper (Eqs. 4-13): a body of mass M and pitch inertia I on
    two wheels, front and rear, each with a suspension spring, a tyre spring and a
    magnetorheological (MR) damper described by the modified Bouc-Wen model (Spencer et al.,
    1997), driving at speed V over a random road whose elevation is the exponentially
    correlated process of Eq. (1) (ISO 8608 class D by default).  The rear wheel meets the
    front wheel's road (a + b) / V seconds later.  The agent sets the two coil currents; a
    preview sensor reports the road ahead of the front wheel.  The physics is integrated by the
    compiled kernel of :mod:`halfcar_gym.physics.kernels` (RK4, 0.5 ms sub-steps) through
    :class:`halfcar_gym.physics.simulator.HalfCarBatch`; this class adds nothing to it.

    ## Action Space

    ``Box(-1, 1, (2,), float32)``: the front and rear damper currents, mapped linearly onto
    ``[0, I_max]``: ``I = (a + 1) / 2 * I_max`` [A], ``I_max = MRDamperParams.current_max``
    (1.5 A).  Held constant over the control period (5 ms).  An action outside [-1, 1] is
    clipped and flagged in ``info["action_clipped"]``; a NaN or infinite action raises
    ``ValueError``.  The currents applied are in ``info["currents"]`` [A].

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
    | 10  | front damper current (applied)                | 0     | 1.5  | A       |
    | 11  | rear damper current (applied)                 | 0     | 1.5  | A       |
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
    wheel; the front wheel meets it ``k * preview_distance / (P V)`` seconds later.  With
    ``road_memory = M > 0`` the observation ends with M' = floor(M P / preview_distance) + 1
    more road elevations: what the preview sensor saw, stored, under the front wheel and
    ``j * preview_distance / P`` metres behind it (j = 1..M' - 1): the road the rear wheel
    meets in the next ``a + b - j * preview_distance / P`` metres.  Strokes are
    positive in extension, displacements upward from the static equilibrium on a flat road,
    pitch positive nose up; accelerations are those of the state at the end of the step.

    With ``observation="full"`` the first ten rows are replaced by the mechanical states:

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
    | 8   | front damper current (applied)                | 0     | 1.5  | A       |
    | 9   | rear damper current (applied)                 | 0     | 1.5  | A       |
    | 10  | speed V                                       | 1     | 50   | m/s     |
    | 11  | road elevation 0.5 m ahead of the front wheel | -1    | 1    | m       |
    | ... | (as rows 13-22 above)                         |       |      |         |
    | 20  | road elevation 5 m ahead of the front wheel   | -1    | 1    | m       |

    The MR dampers' internal states (y_1, z) are never observed.  Bounds are for roads up to
    ISO 8608 class D (the largest values simulated there at up to 50 m/s stay below a quarter
    of each bound); on rougher roads every
    bound except those of the current and the speed is multiplied by ``sigma / sigma_D``
    (road standard deviation over that of class D, 0.0184 m).  Values beyond a bound are
    clipped to it.

    ## Rewards

    Minus the paper's performance index, Eq. (26), over the step:
    ``r = -sum_i rho_i E[m_i^2]``, where E is the mean over the step's sub-steps and ``m_i``
    are, in order, the body heave acceleration [m/s^2], the body pitch acceleration [rad/s^2]
    (the printed E[dtheta^2] is a misprint), the front and rear suspension strokes [m], the
    front and rear tyre deflections y_f - h_f, y_r - h_r [m] and the front and rear damper
    forces on the body [N] (the names of :data:`halfcar_gym.physics.metrics.METRIC_NAMES`).  Each term
    ``rho_i E[m_i^2]`` is in ``info`` under the metric's name.  The paper's weights (section 5.3)
    are the default: rho = (1, 1, 31.623, 98.958, 5551.6, 1224.1, 1.64e-6, 2.11e-8).
    ``reward_weights="normalized"`` uses ``rho_i = 1 / E_passive[m_i^2]``, the passive car's
    (0 A) mean squares at the middle of the speed range, so that each term is about 1 for the
    passive car; they come from a short fixed-seed Monte-Carlo run, cached per configuration.

    ## Starting State

    Each episode draws a new road realisation (stationary, Eq. 1) and, with ``speed_range``, a
    speed uniformly in the range, all from ``self.np_random``.  The car starts in static
    equilibrium on the road under its wheels with zero currents, the dampers' internal nodes at
    the wheels and z = 0.  The damper's slow internal mode, about (C1 + C2) / K1 = 4-6 s, makes
    the first seconds a transient.

    ## Episode End

    The episode terminates if ``stroke_limit`` is set and a suspension stroke exceeds it at
    the end of a step, or if the numerical solution blows up (a state beyond 100 SI units or
    NaN, e.g. with a too long fixed ``sub_step``): then ``info["diverged"]`` is True, the observation
    is the last finite one and the reward is ``-divergence_penalty``.  A terminated episode is
    over: a further ``step()`` raises ``gymnasium.error.ResetNeeded`` until ``reset()``.  The
    episode is truncated after ``max_episode_steps`` (2000 steps = 10 s by default, set at
    registration) by gymnasium's ``TimeLimit`` wrapper, which the environment does not see: the
    car can physically drive on, and every further step through the wrapper returns
    ``truncated = True`` again; call ``reset()``.

    ## Arguments

    ```python
    import gymnasium as gym
    import halfcar_gym
    env = gym.make("halfcar_gym/HalfCarMR-v0", speed=15.0, road_class="C", preview_distance=3.0)
    ```

    - ``render_mode``: None, ``"rgb_array"`` (a side view as an RGB array) or ``"human"``
      (the same in a matplotlib window).
    - ``speed``: fixed speed in [1, 50] [m/s]; 10 m/s if neither ``speed`` nor ``speed_range``.
    - ``speed_range``: ``(low, high)`` in [1, 50] [m/s]: a speed drawn per episode.
    - ``speed_choices``: speeds in [1, 50] [m/s], one drawn per episode with equal chances
      (instead of ``speed`` or ``speed_range``).
    - ``road``: :class:`halfcar_gym.physics.params.RoadParams` (alpha_r [rad/m], variance in [0, 1]
      [m^2]); default the paper's road (alpha_r = 0.45 rad/m, sigma^2 = 3e-4 m^2).
    - ``road_class``: an ISO 8608 class "A" to "F" instead of ``road`` (G and H are refused:
      the wheels would leave the ground, see ``halfcar_gym.physics.params.ISO8608_REFUSED``), in either case ("d" is
      class D).
    - ``control_period``: time an action is held, in (0, 1] [s] and a whole multiple of
      ``sub_step`` (default 0.005).
    - ``sub_step``: RK4 integration step in [1e-5, 0.01] [s] (default 0.0005).
    - ``integrator``: ``"adaptive"`` (default) splits a sub-step further, per car and from the
      state alone, where the stiff Bouc-Wen element needs it (large stroke rates), so no speed,
      offered road class or current history diverges; ``"fixed"`` keeps exactly ``sub_step``
      (a 10 ms fixed step diverges).
    - ``preview_distance``: farthest preview point ahead of the front wheel in [0, 50] [m]
      (default 5; 0 switches the preview off, whatever ``preview_points``).
    - ``preview_points``: number of preview points in [1, 500] (default 10); 0 only with
      ``preview_distance = 0`` (a distance without points is refused rather than dropped).
    - ``road_memory``: how far behind the front wheel the previewed road stays in the
      observation, in [0, a + b] [m] (default 0: not at all; needs the preview; at most 500
      stored elevations, M' above).
    - ``observation``: ``"measured"`` (default) or ``"full"`` (mechanical states).
    - ``reward_weights``: ``"paper"`` (default), ``"normalized"`` or a mapping from the eight
      metric names to weights >= 0.
    - ``stroke_limit``: stroke in (0, 1] [m] beyond which the episode terminates (default None).
    - ``divergence_penalty``: minus the reward of a step that blows up (default 1000).
    - ``vehicle``: :class:`halfcar_gym.physics.params.VehicleParams` (paper's values by default;
      wheelbase a + b up to 20 m).
    - ``damper_front``, ``damper_rear``: :class:`halfcar_gym.physics.params.MRDamperParams` (paper's
      values; ``current_max`` sets I_max [A], ``current_time_constant`` a current lag [s]).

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
                 vehicle: VehicleParams | None = None, damper_front: MRDamperParams | None = None,
                 damper_rear: MRDamperParams | None = None):
        config = build_config(
            "semi-active", speed=speed, speed_range=speed_range, speed_choices=speed_choices, road=road,
            road_class=road_class,
            control_period=control_period, sub_step=sub_step, integrator=integrator,
            preview_distance=preview_distance,
            preview_points=preview_points, road_memory=road_memory, observation=observation,
            reward_weights=reward_weights,
            stroke_limit=stroke_limit, divergence_penalty=divergence_penalty, vehicle=vehicle,
            damper_front=damper_front, damper_rear=damper_rear)
        super().__init__(config, render_mode)
