"""Potential-based reward shaping with the LQ value function of the active car.

The reward of the environments is minus the cost rate of Eq. (26); a damper setting pays its
force and acceleration cost at once while its benefit, a calmer body, comes over about a
second.  With a discount of 0.98-0.995 per decision the critic sees too little of that benefit
and the agents drift towards soft dampers.  Shaping (Ng, Harada and Russell, 1999) adds
``gamma Phi(s') - Phi(s)`` to each reward, which leaves the optimal policy unchanged for any
potential Phi, and with a potential close to the true value function leaves the critic little
to learn.  Here ``Phi(x) = -x' S x / dt``: S is the Riccati solution of the LQ regulator
(:func:`halfcar_gym.control.hinf.design` with Gamma = inf) of the same index on the active model, whose
integral cost ``int z'z dt = x' S x`` [s] for the state x = (8 vehicle states, h_f, h_r), and dt
[s] is the agent's decision period (the reward is a mean cost rate per decision).

Training-time only: Phi reads the simulator's full state, which the policy never sees.  At the
step that ends an episode (the state after it is already the next episode's) the shaping term
is left out; that is one decision in an episode of hundreds.
"""

from __future__ import annotations

import math

import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper

from .common import vec_env_core

__all__ = ["LQPotentialShaping", "lq_value_matrix"]


def lq_value_matrix(speed: float, vehicle=None, road=None) -> np.ndarray:
    """S (10, 10) of the LQ regulator at ``speed`` [m/s]: cost-to-go x' S x [s x index units]."""
    from halfcar_gym.control import hinf

    return hinf.design(speed, vehicle=vehicle, road=road, gamma=math.inf, with_filter=False).S


class LQPotentialShaping(VecEnvWrapper):
    """Adds ``gamma Phi(s') - Phi(s)``, ``Phi = -x' S(V) x / dt``, to the rewards of a half-car VecEnv.

    :param venv: an SB3 VecEnv over a native half-car vector env (possibly residual-wrapped).
    :param gamma: the agent's discount.  :param dt: the agent's decision period [s].
    """

    def __init__(self, venv, gamma: float, dt: float):
        super().__init__(venv)
        self._core = vec_env_core(venv)
        self.gamma = float(gamma)
        self.dt = float(dt)
        self._S: dict[float, np.ndarray] = {}
        self._phi = np.zeros(venv.num_envs)

    def _matrix(self, speed: float) -> np.ndarray:
        key = round(float(speed) * 4.0) / 4.0       # the design varies slowly with speed
        if key not in self._S:
            c = self._core.config
            self._S[key] = lq_value_matrix(key, c.vehicle, c.road)
        return self._S[key]

    def potential(self) -> np.ndarray:
        """(N,) Phi of every car's current state."""
        b = self._core.batch
        out = np.empty(self.num_envs)
        for i in range(self.num_envs):
            x = np.concatenate([b.state[i, :8], b.wheel_road(i)])
            out[i] = -x @ self._matrix(self._core.speeds[i]) @ x / self.dt
        return out

    def reset(self) -> np.ndarray:
        obs = self.venv.reset()
        self._phi = self.potential()
        return obs

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        phi = self.potential()
        shaped = np.where(dones, rewards, rewards + self.gamma * phi - self._phi)
        self._phi = phi
        return obs, shaped.astype(np.float32), dones, infos
