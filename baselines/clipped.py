"""Clipped-optimal control of the MR dampers (Dyke et al. 1996) tracking the H-infinity force.

On the quarter and the full car (no H-infinity design there) the desired force of each corner
is the optimal active force: the LQ regulator with preview of Eq. (26) for the forces on the body
(:meth:`halfcar_gym.baselines.mpc.MPCPreview.optimal_forces`, the MPC's filter and damper
observer with the LQ tail), and the damper's force f is the observer's; Dyke's switch as below.

The desired force at each corner is the force on the body of the paper's H-infinity preview
design for the active car (section 5): actuator plus passive damper,
``f_d = u - C (stroke rate)`` (the combined force of Eqs. 39-40 with its physical sign).  The
MR damper's force f is measured from the observation: the body accelerations give the two
suspension forces on the body, ``s_f = (b M a_c + I a_theta) / (a + b)``,
``s_r = (a M a_c - I a_theta) / (a + b)``, and ``f = s + K (stroke)``.  Dyke's law switches the
current to I_max when ``(f_d - f) f > 0`` (the damper should push harder in the direction it
already pushes) and to 0 A otherwise.  The H-infinity filter is fed the active-model force
that produces the same force on the body, ``u = f + C (stroke rate)``.
"""

from __future__ import annotations

import numpy as np

from halfcar_gym.physics.params import PREVIEW_DISTANCE, check_real

from .active import HinfTracker
from .base import Policy

__all__ = ["ClippedOptimal"]


class ClippedOptimal(Policy):
    """Dyke's clipped-optimal on-off law tracking the H-infinity preview force on HalfCarMR-v0."""

    models = ("semi-active",)
    observations = ("measured",)
    vehicles = ("half", "quarter", "full")

    def __init__(self, env, preview_distance: float = PREVIEW_DISTANCE, *, rear_preview="auto", margin: float = 1.1,
                 adjoint: str = "closed-loop"):
        super().__init__(env)
        pd = check_real("preview_distance", preview_distance, 0.0)
        if pd > 0:
            if not self.config.preview:
                pd = 0.0
            else:
                pd = min(pd, self.config.preview[-1])
        self._imax = self.current_max
        if self.vehicle is not None:                 # the family: the LQ preview force as the target
            from .mpc import MPC, MPCPreview

            self.optimum = (MPCPreview(env, horizon=1, preview_distance=pd, tail_damping=None) if pd > 0 else
                            MPC(env, horizon=1, tail_damping=None))
            return
        self.tracker = HinfTracker(self, pd, rear_preview, "filter", margin, adjoint, False, None)
        v = self.config.vehicle
        self._k = np.array([v.spring_front, v.spring_rear])
        self._c = np.array([v.damping_front, v.damping_rear])

    def _start(self, n: int) -> None:
        if self.vehicle is not None:
            self.optimum._start(n)
        else:
            self.tracker.start(n)

    def _reset_rows(self, mask: np.ndarray) -> None:
        if self.vehicle is not None:
            self.optimum._reset_rows(mask)
        else:
            self.tracker.reset_rows(mask)

    def damper_forces(self, obs: np.ndarray) -> np.ndarray:
        """(N, 2) MR damper forces on the body [N] measured from accelerations and strokes."""
        v = self.config.vehicle
        lay = self.layout
        ac, ath = lay.get(obs, "heave_acc"), lay.get(obs, "pitch_acc")
        sf = (v.b * v.sprung_mass * ac + v.pitch_inertia * ath) / v.wheelbase
        sr = (v.a * v.sprung_mass * ac - v.pitch_inertia * ath) / v.wheelbase
        return np.column_stack([sf, sr]) + self._k * lay.strokes(obs)[:, :2]

    def _physical(self, obs: np.ndarray) -> np.ndarray:
        if self.vehicle is not None:
            desired, f = self.optimum.optimal_forces(obs)
            return np.where((desired - f) * f > 0, self._imax, 0.0)
        f = self.damper_forces(obs)
        rate = self.layout.strokes(obs)[:, 2:]
        u = self.tracker.forces(obs, f + self._c * rate)
        desired = u - self._c * rate
        return np.where((desired - f) * f > 0, self._imax, 0.0)
