"""Model predictive control with and without road preview (:mod:`halfcar_gym.control.mpc`) as policies.

``mpc-preview`` uses the preview samples of the observation (and their history, so that the
rear wheel's road is known a + b further ahead); ``mpc`` ignores them and predicts the road by
its conditional mean from the Kalman filter's estimate of the road under the wheels.  Both
minimise the paper's index Eq. (26) over the receding horizon with the forces the actuator can
deliver: on ``HalfCarMR-v0`` the MR damper's band between its 0 A and I_max forces (output:
currents), on ``HalfCarActive-v0`` the box +-force_max (output: forces); the same on the quarter
and the full car, one force per corner.  A design is made for each observed speed (cached).

feedback: "filter" (default with measured observations; Kalman filter from strokes, stroke
rates, body rates and accelerations) or "state" (default with full observations: the eight
mechanical states).  horizon: the number of constrained control periods (10 = 50 ms at 5 ms);
the prediction continues over the rest of the preview time and beyond with the cost-to-go of
``tail_damping``: "auto" (default) is the passive law ``u = -c (stroke rate)`` with
c = :data:`TAIL_DAMPING` on the MR car (a tail the damper can realise) and the unconstrained LQ
tail on the active car; None forces the LQ tail, a number [N s/m] a passive tail.
preview_distance: the look-ahead P_D used by ``mpc-preview`` [m] (default: the env's farthest
preview point).  osqp_settings: overrides of the OSQP settings.

After each call, ``force_demand`` (N, 2) holds the force [N] each car's plan asks for now (in the
damper's band on the MR car), from which the currents are found (the labels of an imitation in
force space, :mod:`halfcar_gym.agents.imitation`).
"""

from __future__ import annotations

import functools

import numpy as np

from halfcar_gym.control import mpc
from halfcar_gym.physics.params import VehicleParams, check_real
from halfcar_gym.physics.vehicle_simulator import corner_names

from .base import PerSpeedControllers, Policy

__all__ = ["MPC", "MPCPreview", "cached_controller_parts", "TAIL_DAMPING"]

#: damping of the passive law assumed after the constrained horizon on the MR car [N s/m]
#: (the best of 500, 700, 1000 and 2000 N s/m for J on four roads at 10 m/s; the LQ tail was worse)
TAIL_DAMPING = 1000.0


@functools.lru_cache(maxsize=128)
def cached_controller_parts(speed: float, dt: float, vehicle, road, damper_input: bool, horizon: int, mode: str,
                            preview_points: tuple[float, ...], preview_distance: float, feedback: str,
                            tail_damping: float | None = None, tracks: str | None = None,
                            weights: tuple[float, ...] | None = None):
    """(MPCDesign, KalmanFilter) at one speed [m/s], cached.  ``vehicle``: the half car's
    VehicleParams, or a family :class:`~halfcar_gym.physics.vehicles.Vehicle` on ``tracks`` scored
    with ``weights`` (its observation has no accelerations: the filter measures no tyre deflection)."""
    half = isinstance(vehicle, VehicleParams)
    if half:
        model = mpc.prediction_model(speed, dt, vehicle=vehicle, road=road, damper_input=damper_input)
    else:
        model = mpc.family_prediction_model(vehicle, speed, dt, road=road, tracks=tracks, weights=weights,
                                            damper_input=damper_input)
    design = mpc.mpc_design(model, horizon, mode=mode, preview_points=preview_points,
                            preview_distance=preview_distance, tail_damping=tail_damping)
    kf = mpc.kalman_filter(model, feedback=feedback, road_measured=mode == "preview", tire_measured=half)
    return design, kf


class MPCPreview(Policy):
    """Receding-horizon control of Eq. (26) with road preview (module docstring)."""

    models = ("semi-active", "active")
    vehicles = ("half", "quarter", "full")
    needs_preview = True
    mode = "preview"

    def __init__(self, env, *, horizon: int = 10, feedback: str | None = None, preview_distance: float | None = None,
                 tail_damping: float | str | None = "auto", osqp_settings: dict | None = None):
        super().__init__(env)
        if isinstance(tail_damping, str):
            if tail_damping != "auto":
                raise ValueError(f"tail_damping must be 'auto', None or a damping >= 0 [N s/m], got {tail_damping!r}")
            tail_damping = TAIL_DAMPING if self.config.model == "semi-active" else None
        elif tail_damping is not None:
            tail_damping = check_real("tail_damping", tail_damping, 0.0)
        self.tail_damping = tail_damping
        cfg = self.config
        observation = "measured" if self.vehicle is not None else cfg.observation
        if feedback is None:
            feedback = "state" if observation == "full" else "filter"
        if feedback not in mpc.FEEDBACKS:
            raise ValueError(f"feedback must be one of {mpc.FEEDBACKS}, got {feedback!r}")
        if feedback == "filter" and observation != "measured":
            raise ValueError("feedback='filter' needs observation='measured' (accelerations)")
        if feedback == "state" and observation != "full":
            raise ValueError("feedback='state' needs observation='full' (the mechanical states)")
        self.feedback = feedback
        if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or not 1 <= horizon <= 1000:
            raise ValueError(f"horizon must be an integer in [1, 1000] (control periods), got {horizon!r}")
        self.horizon = int(horizon)
        if self.mode == "preview":
            far = cfg.preview[-1]
            pd = far if preview_distance is None else check_real("preview_distance", preview_distance, 0.0, far,
                                                                  strict_low=True)
        else:
            pd = 0.0
        self.preview_distance = pd
        self.osqp_settings = dict(osqp_settings or {})
        self.semi_active = cfg.model == "semi-active"
        if self.vehicle is not None:
            self._init_family_columns()
        else:
            v = cfg.vehicle
            self._mw = np.array([v.unsprung_mass_front, v.unsprung_mass_rear])
            self._kt = np.array([v.tire_front, v.tire_rear])
            self._k = np.array([v.spring_front, v.spring_rear])
        self.controllers = PerSpeedControllers(self._controller)

    def _init_family_columns(self) -> None:
        """The observation's columns a family vehicle's controller reads (strokes, rates, body
        rates, applied actions, preview of each track)."""
        lay, veh = self.layout, self.vehicle
        names = [c or "corner" for c in corner_names(veh)]
        self._stroke_cols = [lay.column(f"stroke_{c}") for c in names] + [lay.column(f"stroke_rate_{c}") for c in names]
        self._body_cols = [lay.column(k) for k in ("heave_rate", "pitch_rate", "roll_rate")[: veh.body_dofs]]
        self._applied_cols = [lay.column(f"applied_{c}") for c in names]
        self._preview_cols = [i for k, i in lay.index.items() if k.startswith("preview_")]

    def _start(self, n: int) -> None:
        self.controllers.start(n)

    def _reset_rows(self, mask: np.ndarray) -> None:
        self.controllers.reset_rows(mask)

    def _controller(self, speed: float, n: int) -> mpc.MPCController:
        cfg = self.config
        family = self.vehicle is not None
        design, kf = cached_controller_parts(speed, cfg.control_period, cfg.vehicle, cfg.road, self.semi_active,
                                             self.horizon, self.mode, tuple(cfg.preview),
                                             self.preview_distance, self.feedback, self.tail_damping,
                                             cfg.tracks if family else None, tuple(cfg.weights) if family else None)
        if not self.semi_active:
            dampers = None
        elif family:
            dampers = tuple(c.damper for c in cfg.vehicle.corners)
        else:
            dampers = (cfg.damper_front, cfg.damper_rear)
        return mpc.MPCController(design, kf, n, dampers=dampers, force_max=cfg.force_max,
                                 preview_points=len(cfg.preview), osqp_settings=self.osqp_settings)

    def _measurements(self, obs: np.ndarray):
        """Filter measurements (N, m) and measured damper forces (N, 2) [N] (None without accelerations)."""
        lay = self.layout
        if self.vehicle is not None:
            return np.column_stack([obs[:, self._stroke_cols], obs[:, self._body_cols]]).astype(np.float64), None
        if self.feedback == "state":
            return lay.states(obs), None
        v = self.config.vehicle
        st = lay.strokes(obs)
        ac, ath = lay.get(obs, "heave_acc"), lay.get(obs, "pitch_acc")
        s = np.column_stack([(v.b * v.sprung_mass * ac + v.pitch_inertia * ath) / v.wheelbase,
                             (v.a * v.sprung_mass * ac - v.pitch_inertia * ath) / v.wheelbase])
        aw = lay.columns(obs, "wheel_acc_front", "wheel_acc_rear")
        tire = -(self._mw * aw + s) / self._kt
        y = np.column_stack([st, lay.get(obs, "heave_rate"), lay.get(obs, "pitch_rate"), tire])
        return y, s + self._k * st[:, :2]

    def _inputs(self, obs: np.ndarray):
        """(speed, filter measurements, measured damper forces or None, strokes, applied, road) of
        the observations, as the controllers take them."""
        lay = self.layout
        y, force = self._measurements(obs)
        if self.vehicle is not None:
            strokes = obs[:, self._stroke_cols].astype(np.float64)
            applied = obs[:, self._applied_cols].astype(np.float64)
            preview = self._preview_cols
        else:
            strokes = lay.strokes(obs)
            applied = lay.columns(obs, "applied_front", "applied_rear")
            preview = lay.preview
        road = obs[:, preview].astype(np.float64) if self.mode == "preview" else None
        return lay.get(obs, "speed"), y, None if not self.semi_active else force, strokes, applied, road

    def _groups(self, obs: np.ndarray):
        """Yield ``(rows, controller, arguments of its call)`` per speed of the observations."""
        speed, y, force, strokes, applied, road = self._inputs(obs)
        for rows, ctl in self.controllers.groups(speed):
            yield rows, ctl, (rows, y[rows], strokes[rows], None if force is None else force[rows],
                              None if road is None else road[rows], applied[rows])

    def _physical(self, obs: np.ndarray) -> np.ndarray:
        n, nc = obs.shape[0], self.current_max.size
        out = np.empty((n, nc))
        self.force_demand = np.empty((n, nc))
        for rows, ctl, args in self._groups(obs):
            out[rows] = ctl(*args)
            self.force_demand[rows] = ctl.force[rows]
        return out

    def optimal_forces(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The unconstrained optimum's first forces [N] (N, C) (with ``tail_damping=None``: the LQ
        regulator with preview, the optimal active force) and the damper forces now [N] (N, C)."""
        n, nc = obs.shape[0], self.current_max.size
        opt, now = np.empty((n, nc)), np.empty((n, nc))
        for rows, ctl, args in self._groups(obs):
            opt[rows], now[rows] = ctl.unconstrained(*args)
        return opt, now


class MPC(MPCPreview):
    """The same without look-ahead: the road predicted by its conditional mean (module docstring)."""

    needs_preview = False
    mode = "mean"
