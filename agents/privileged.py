"""Asymmetric actor-critic: the critic sees the simulator's full state, the actor only the observation.

The measured observation leaves out the tyre deflections, the wheels' absolute motion, the MR
dampers' internal Bouc-Wen states and the road under the wheels, so the reward of a decision is
only partly predictable from it and the critic's targets are noisy.  During training the critic
may see them (Pinto et al., 2018, "Asymmetric actor critic for image-based robot learning"):
:class:`PrivilegedObservation` appends the 14 entries of
:meth:`halfcar_gym.envs.core.HalfCarCore.full_state` to every observation (also to the final
observation of an episode, read before the car is reset), and :class:`ObservationActorSACPolicy`
is SAC's policy whose actor reads only the first ``actor_obs_dim`` entries.  The trained actor
therefore needs nothing but the environment's observation; :class:`agents.LearnedPolicy` pads
the privileged part with zeros, which the actor never reads.  Configuration key
``"privileged_critic": true`` (SAC only).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.vec_env import VecEnvWrapper
from stable_baselines3.sac.policies import Actor, SACPolicy

from .common import vec_env_core

__all__ = ["PrivilegedObservation", "LeadingSlice", "ObservationActorSACPolicy", "N_PRIVILEGED"]

#: entries appended: 12 simulator states and the road heights under both wheels
N_PRIVILEGED = 14


class PrivilegedObservation(VecEnvWrapper):
    """Appends the simulator's full state (14 SI entries) to the observations of a half-car VecEnv.

    The underlying :class:`halfcar_gym.envs.sb3.HalfCarSB3VecEnv` must be built with
    ``terminal_state=True``, so that final observations get the state at the episode's end.
    """

    def __init__(self, venv):
        self._core = vec_env_core(venv)
        inner = venv
        while not hasattr(inner, "_terminal_state"):
            inner = inner.venv
        if not inner._terminal_state:
            raise ValueError("the half-car SB3 VecEnv must be built with terminal_state=True")
        low = venv.observation_space.low
        space = gym.spaces.Box(np.concatenate([low, np.full(N_PRIVILEGED, -np.inf, np.float32)]),
                               np.concatenate([venv.observation_space.high,
                                               np.full(N_PRIVILEGED, np.inf, np.float32)]),
                               dtype=np.float32)
        super().__init__(venv, observation_space=space)
        self.actor_obs_dim = int(low.size)

    def _augment(self, obs: np.ndarray) -> np.ndarray:
        return np.concatenate([obs, self._core.full_state().astype(np.float32)], axis=1)

    def reset(self) -> np.ndarray:
        return self._augment(self.venv.reset())

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for i in np.flatnonzero(dones):
            info = infos[i]
            if "terminal_observation" in info:
                info["terminal_observation"] = np.concatenate(
                    [info["terminal_observation"], np.asarray(info["terminal_state"], dtype=np.float32)])
        return self._augment(obs), rewards, dones, infos


class LeadingSlice(BaseFeaturesExtractor):
    """The first ``n`` entries of a flat observation as features."""

    def __init__(self, observation_space: gym.spaces.Box, n: int):
        n = int(n)
        if not 0 < n <= observation_space.shape[0]:
            raise ValueError(f"n must be in [1, {observation_space.shape[0]}], got {n}")
        super().__init__(observation_space, features_dim=n)
        self.n = n

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return observations[:, :self.n]


class ObservationActorSACPolicy(SACPolicy):
    """SAC policy whose actor reads the first ``actor_obs_dim`` entries; the critics read all."""

    def __init__(self, *args, actor_obs_dim: int, **kwargs):
        self.actor_obs_dim = int(actor_obs_dim)
        if kwargs.get("share_features_extractor"):
            raise ValueError("share_features_extractor must be False: the actor and critics see different inputs")
        super().__init__(*args, **kwargs)

    def make_actor(self, features_extractor: BaseFeaturesExtractor | None = None) -> Actor:
        extractor = LeadingSlice(self.observation_space, self.actor_obs_dim)
        return Actor(**self._update_features_extractor(self.actor_kwargs, extractor)).to(self.device)

    def _get_constructor_parameters(self) -> dict:
        data = super()._get_constructor_parameters()
        data["actor_obs_dim"] = self.actor_obs_dim
        return data
