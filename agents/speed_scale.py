"""Rewards relative to the soft car's J at the episode's speed, so that every speed counts alike.

J of Eq. (26) grows with the speed (the soft car's J is 2.5 at 5 m/s and 9.6 at 24 m/s), so with
speeds drawn from 5-24 m/s the fast episodes dominate the critic's errors and the policy's
gradient, and the agent learns the slow speeds last.  :class:`SpeedScaledReward` divides each
reward by ``J_soft(V)``, the equivalent-linearization J of the car at 0 A
(:func:`halfcar_gym.analysis.linearization.equivalent_linearization`) at the speed of the episode the
reward belongs to.  The speed is constant within an episode, so this is a positive constant
per episode and leaves each speed's optimal policy unchanged.  Training only; configuration
key ``"reward_scale": "soft-J"``.
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper

from .common import vec_env_core

__all__ = ["SpeedScaledReward", "soft_J"]


def soft_J(speed: float, config) -> float:
    """J (Eq. 26, paper's weights) of the car at 0 A and ``speed`` [m/s], equivalent linearization."""
    from halfcar_gym.analysis.linearization import equivalent_linearization

    return float(equivalent_linearization(speed, 0.0, 0.0, vehicle=config.vehicle, road=config.road,
                                          damper_front=config.damper_front, damper_rear=config.damper_rear).J)


class SpeedScaledReward(VecEnvWrapper):
    """Divides each car's reward by ``J_soft`` at its episode's speed (rounded to 0.25 m/s)."""

    def __init__(self, venv):
        super().__init__(venv)
        self._core = vec_env_core(venv)
        self._scale: dict[float, float] = {}
        self._speeds = np.zeros(venv.num_envs)

    def scale(self, speed: float) -> float:
        """J_soft at ``speed`` rounded to 0.25 m/s (it varies slowly with speed), cached."""
        key = round(float(speed) * 4.0) / 4.0
        if key not in self._scale:
            self._scale[key] = soft_J(key, self._core.config)
        return self._scale[key]

    def reset(self) -> np.ndarray:
        obs = self.venv.reset()
        self._speeds = self._core.speeds.copy()
        return obs

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        scale = np.array([self.scale(v) for v in self._speeds])    # the speeds before any reset
        self._speeds = self._core.speeds.copy()
        return obs, (rewards / scale).astype(np.float32), dones, infos
