"""Passive MR dampers: constant currents, 0 A ("soft") and I_max ("hard")."""

from __future__ import annotations

import numpy as np

from halfcar_gym.physics.params import check_real

from .base import Policy

__all__ = ["ConstantCurrents", "Soft", "Hard"]


class ConstantCurrents(Policy):
    """Fixed front and rear currents [A] on HalfCarMR-v0."""

    models = ("semi-active",)

    def __init__(self, env, current_front: float = 0.0, current_rear: float | None = None):
        super().__init__(env)
        rear = current_front if current_rear is None else current_rear
        self.currents = np.array([
            check_real("current_front", current_front, 0.0, self.config.damper_front.current_max),
            check_real("current_rear", rear, 0.0, self.config.damper_rear.current_max)])

    def _physical(self, obs: np.ndarray) -> np.ndarray:
        return np.broadcast_to(self.currents, (obs.shape[0], 2))


class Soft(ConstantCurrents):
    """0 A at both dampers: the passive car of the paper, case (a)."""

    def __init__(self, env):
        super().__init__(env, 0.0, 0.0)


class Hard(ConstantCurrents):
    """I_max at both dampers."""

    def __init__(self, env):
        super().__init__(env, 0.0, 0.0)
        self.currents = np.array([self.config.damper_front.current_max, self.config.damper_rear.current_max])
