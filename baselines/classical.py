"""Classical on-off semi-active laws for the MR dampers: skyhook, groundhook and hybrid.

Per corner (of any vehicle: half, quarter or full car), with the body's absolute vertical
velocity there v_b, the wheel's v_w and the stroke rate v_rel = v_b - v_w (all read from the
observation), the damper's force on the body opposes v_rel.  The laws switch the current to
I_max when that force has the sign the ideal reference damper wants, and to 0 A otherwise:

* skyhook (Karnopp): the body is tied to the sky, on if ``v_b v_rel > 0``;
* groundhook: the wheel is tied to the ground, on if ``-v_w v_rel > 0``;
* hybrid: the current ``I_max (alpha S + (1 - alpha) G)`` blends the two switches
  (S, G in {0, 1}); ``alpha = 1`` is skyhook, ``alpha = 0`` groundhook;
* continuous skyhook: while skyhook is on, the current grows with the body's speed,
  ``I_max min(1, |v_b| / v_sat)``, so small body motions are not met with the full yield force
  (which the index pays for in force and acceleration); ``v_sat -> 0`` is on-off skyhook.
"""

from __future__ import annotations

import numpy as np

from halfcar_gym.physics.params import check_real

from .base import Policy

__all__ = ["Skyhook", "Groundhook", "Hybrid", "ContinuousSkyhook"]


class Hybrid(Policy):
    """Hybrid skyhook-groundhook on-off control of every MR damper."""

    models = ("semi-active",)
    vehicles = ("half", "quarter", "full")

    def __init__(self, env, alpha: float = 0.5):
        super().__init__(env)
        self.alpha = check_real("alpha", alpha, 0.0, 1.0)
        self._imax = self.current_max

    def _physical(self, obs: np.ndarray) -> np.ndarray:
        vb, vrel = self.layout.corner_rates(obs)
        vw = vb - vrel
        sky = (vb * vrel > 0).astype(float)
        ground = (-vw * vrel > 0).astype(float)
        return self._imax * (self.alpha * sky + (1.0 - self.alpha) * ground)


class Skyhook(Hybrid):
    """On-off skyhook: I_max when the damper force opposes the body's absolute velocity."""

    def __init__(self, env):
        super().__init__(env, alpha=1.0)


class Groundhook(Hybrid):
    """On-off groundhook: I_max when the damper force on the wheel opposes its velocity."""

    def __init__(self, env):
        super().__init__(env, alpha=0.0)


class ContinuousSkyhook(Hybrid):
    """Skyhook with the current modulated by the body's speed: ``I_max min(1, |v_b| / v_sat)``.

    saturation_speed: v_sat [m/s], the body speed from which the full current is applied
    (0.1 m/s by default, the best of 0.05-0.2 m/s for the paper's index on the paper's road).
    """

    def __init__(self, env, saturation_speed: float = 0.1):
        super().__init__(env, alpha=1.0)
        self.saturation_speed = check_real("saturation_speed", saturation_speed, 0.0, strict_low=True)

    def _physical(self, obs: np.ndarray) -> np.ndarray:
        vb, vrel = self.layout.corner_rates(obs)
        level = np.minimum(1.0, np.abs(vb) / self.saturation_speed)
        return self._imax * np.where(vb * vrel > 0, level, 0.0)
