"""Passive MR dampers: constant currents, 0 A ("soft") and I_max ("hard")."""

from __future__ import annotations

import numpy as np

from halfcar_gym.physics.params import check_real

from .base import Policy

__all__ = ["ConstantCurrents", "Soft", "Hard"]


class ConstantCurrents(Policy):
    """Fixed front and rear currents [A] (every front corner the front one, every rear the rear)."""

    models = ("semi-active",)
    vehicles = ("half", "quarter", "full")

    def __init__(self, env, current_front: float = 0.0, current_rear: float | None = None):
        super().__init__(env)
        rear = current_front if current_rear is None else current_rear
        axle = [1 if c.x < 0 else 0 for c in self.vehicle.corners] if self.vehicle is not None else [0, 1]
        self.currents = np.array([
            check_real(f"current_{('front', 'rear')[k]}", (current_front, rear)[k], 0.0, self.current_max[j])
            for j, k in enumerate(axle)])

    def _physical(self, obs: np.ndarray) -> np.ndarray:
        return np.broadcast_to(self.currents, (obs.shape[0], self.currents.size))


class Soft(ConstantCurrents):
    """0 A at both dampers: the passive car of the paper, case (a)."""

    def __init__(self, env):
        super().__init__(env, 0.0, 0.0)


class Hard(ConstantCurrents):
    """I_max at both dampers."""

    def __init__(self, env):
        super().__init__(env, 0.0, 0.0)
        self.currents = self.current_max.copy()
