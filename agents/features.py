"""Physical features as the agent's observation: road velocities instead of road heights.

The structured law (:mod:`agents.structured`) reads the road as vertical velocities,
``V (h_{i+1} - h_i) / (d_{i+1} - d_i)`` between successive preview (and stored) samples, each
signal divided by a scale that makes it of order one.  A network reading the raw observation has
to learn these products of the speed and height differences itself.  :class:`FeatureMap` gives it
the law's features instead (the bias left out), multiplied by the powers ``s^0 .. s^(k-1)`` of the
normalised speed ``s = (V - V_mid) / V_half`` over the training speeds (s = 0 at one speed) (the law's gains are
polynomials in s), followed by s and the applied currents over ``I_max``.  A linear function of
this map with ``k`` = the law's order is exactly the law's asked force ``f_d``.

Configuration key ``"features": {"speed_order": k}`` (SB3 agents); the same map runs in training
(:class:`FeatureObservation`, after the residual wrapper, which reads the raw observation) and in
the loaded policy (:class:`agents.LearnedPolicy`).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper

from .structured import StructuredLaw, start_gains

__all__ = ["FeatureMap", "FeatureObservation", "feature_map"]


def feature_map(cfg) -> FeatureMap | None:
    """The observation feature map of a :class:`agents.config.TrainingConfig`, or None."""
    return None if cfg.features is None else FeatureMap(cfg.env_id, cfg.env_kwargs, cfg.features)


class FeatureMap:
    """Raw HalfCarMR observations (N, size) -> (N, D) float32 physical features (module docstring).

    env_id, env_kwargs: the environment the agent acts on (its preview and stored road give the
    road velocities); spec: ``{"speed_order": k}`` with k >= 1.
    """

    def __init__(self, env_id: str, env_kwargs: dict[str, Any], spec: dict[str, Any]):
        if not isinstance(spec, dict):
            raise ValueError(f"config 'features' must be an object like {{'speed_order': 1}}, got {spec!r}")
        self.speed_order = spec.get("speed_order", 1)
        if not isinstance(self.speed_order, int) or not 1 <= self.speed_order <= 4:
            raise ValueError(f"features 'speed_order' must be an integer in [1, 4], got {self.speed_order!r}")
        env = gym.make(env_id, **env_kwargs)
        try:
            core = env.unwrapped
            if core.config.model != "semi-active" or core.config.observation != "measured":
                raise ValueError("config 'features' needs the semi-active env with measured observations")
            lo, hi = core.config.speed_low, core.config.speed_high
            rates, memory = max(len(core.config.preview) - 1, 0), len(core.config.memory)
            self.law = StructuredLaw(core, start_gains(1, rates, memory), rates, 0.5 * (lo + hi),
                                     0.5 * (hi - lo) if hi > lo else 1.0, memory_rates=memory)
            self.obs_size = int(env.observation_space.shape[0])
        finally:
            env.close()
        lay = self.law.layout
        self._applied = [lay.index["applied_front"], lay.index["applied_rear"]]
        n_phi = len(self.law.gains[0, 0]) - 1
        self.size = n_phi * self.speed_order + 3

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        obs = np.asarray(observation)
        if obs.shape[-1] != self.obs_size:
            raise ValueError(f"observation must have {self.obs_size} entries, got {obs.shape[-1]}")
        flat = obs.reshape(-1, self.obs_size)
        phi, _, s = self.law.features(flat)
        phi = phi[:, :-1]
        cols = [phi * s[:, None] ** k for k in range(self.speed_order)]
        cols += [s[:, None], flat[:, self._applied].astype(np.float64) / self.law.current_max]
        out = np.concatenate(cols, axis=1).astype(np.float32)
        return out.reshape(*obs.shape[:-1], self.size)


class FeatureObservation(VecEnvWrapper):
    """An SB3 VecEnv whose observations (and final observations) are :class:`FeatureMap` features."""

    def __init__(self, venv, feature_map: FeatureMap):
        space = gym.spaces.Box(-np.inf, np.inf, shape=(feature_map.size,), dtype=np.float32)
        super().__init__(venv, observation_space=space)
        self.map = feature_map

    def reset(self) -> np.ndarray:
        return self.map(self.venv.reset())

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for i in np.flatnonzero(dones):
            if "terminal_observation" in infos[i]:
                infos[i]["terminal_observation"] = self.map(infos[i]["terminal_observation"])
        return self.map(obs), rewards, dones, infos
