"""The learned policies' interface: the environment a policy was made for, and the network policies.

Every policy :func:`agents.load` returns knows its environment (:class:`EnvBound`): ``env_id``
and ``env_kwargs`` as trained, ``make_env(**overrides)`` and ``check_env(env)``, a ValueError
when an environment's car model, observation layout or control period differs from its own
(:func:`halfcar_gym.registry.check_env`; :func:`halfcar_gym.evaluation.evaluate` calls it).
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["EnvBound", "NetworkPolicy", "LearnedPolicy"]


class EnvBound:
    """The environment a policy was trained on: ``env_id``, ``env_kwargs`` (empty until
    :meth:`bind_env`), :meth:`make_env` and :meth:`check_env`."""

    env_id: str = ""
    env_kwargs: dict[str, Any] = {}

    def bind_env(self, env_id: str, env_kwargs: dict[str, Any]):
        """Record the environment the policy was made for; returns the policy."""
        self.env_id, self.env_kwargs = str(env_id), dict(env_kwargs)
        return self

    def make_env(self, **overrides):
        """``gymnasium.make(env_id, **env_kwargs, **overrides)``: the policy's own environment."""
        import gymnasium as gym

        import halfcar_gym  # noqa: F401  (registers the environments)

        if not self.env_id:
            raise ValueError(f"policy {getattr(self, 'name', '')!r} has no environment bound (bind_env)")
        return gym.make(self.env_id, **{**self.env_kwargs, **overrides})

    def check_env(self, env) -> None:
        """ValueError unless ``env`` has the car model, observation layout and control period of
        :meth:`make_env`'s environment (speeds and road may differ)."""
        from halfcar_gym.registry import check_env

        if self.env_id:
            check_env(self, env)


class NetworkPolicy(EnvBound):
    """The policies' interface around :meth:`network_action` (actions in [-1, 1]): with a residual
    configuration the action is a correction, held for ``repeat`` control periods and added to
    the reference's action (:mod:`agents.residual`).

    The held corrections are kept per car of the batch; :meth:`predict_rows` acts for some cars
    of a batch of ``n`` only (a speed schedule runs each member on the cars of its band), each car
    exactly as :meth:`predict` on the whole batch would.
    """

    def __init__(self, name: str, residual=None):
        self.name = name
        self.residual = residual          # agents.residual.ResidualSpec or None
        self._held = None
        self._count = None

    def network_action(self, observation, deterministic: bool = True) -> np.ndarray:
        raise NotImplementedError

    def reset(self) -> None:
        """Forget the held residual (start of every episode of a single env)."""
        self._held = None

    @property
    def separable(self) -> bool:
        """Whether a car's action depends on its own observations only, never on other cars' or
        on a reference policy's state (:meth:`predict_rows` is then exact)."""
        return self.residual is None or self.residual.stateless

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """Actions in [-1, 1] for a batch (or a single) observation; SB3's signature."""
        obs = np.asarray(observation)
        if self.residual is None:
            return self.network_action(obs, deterministic=deterministic), state
        single = obs.ndim == 1
        flat = obs.reshape(-1, obs.shape[-1])
        out = self.predict_rows(flat, np.arange(len(flat)), len(flat), episode_start, deterministic)
        return (out[0] if single else out), state

    def predict_rows(self, observation, rows, n: int, episode_start=None, deterministic: bool = True) -> np.ndarray:
        """(len(rows), 2) actions for the cars ``rows`` of a batch of ``n`` cars, their (len(rows),
        size) observations given; ``episode_start`` flags those cars' new episodes."""
        obs = np.asarray(observation).reshape(len(rows), -1)
        act = np.asarray(self.network_action(obs, deterministic=deterministic)).reshape(len(rows), -1)
        if self.residual is None:
            return act
        rows = np.asarray(rows, dtype=np.int64)
        start = np.zeros(len(rows), dtype=bool) if episode_start is None else \
            np.asarray(episode_start, dtype=bool).reshape(len(rows)).copy()
        if self._held is None or len(self._held) != n:
            self._held, self._count = np.zeros((n, act.shape[-1]), act.dtype), np.zeros(n, dtype=np.int64)
            self._fresh = np.ones(n, dtype=bool)
        start |= self._fresh[rows]              # a car this policy has not acted for starts here
        self._fresh[rows] = False
        self._count[rows[start]] = 0
        due = self._count[rows] % self.residual.repeat == 0
        self._held[rows[due]] = act[due]        # a new correction every `repeat` steps
        self._count[rows] += 1
        return self.residual.act(obs, self._held[rows], start)

    def act(self, observation) -> np.ndarray:
        """The deterministic action for one observation."""
        return self.predict(observation, deterministic=True)[0]


class LearnedPolicy(NetworkPolicy):
    """A stable-baselines3 model behind the policies' interface, normalising observations."""

    def __init__(self, model, obs_mean, obs_var, clip_obs: float = 10.0, epsilon: float = 1e-8,
                 name: str = "learned", residual=None, features=None):
        super().__init__(name, residual)
        self.model = model
        self.features = features          # agents.features.FeatureMap or None
        self._mean = np.asarray(obs_mean, dtype=np.float64)
        self._scale = 1.0 / np.sqrt(np.asarray(obs_var, dtype=np.float64) + epsilon)
        self._clip = float(clip_obs)

    def normalize(self, observation: np.ndarray) -> np.ndarray:
        """(obs - mean) / sqrt(var + eps), clipped, float32 (what the network was trained on).

        An observation shorter than the statistics is padded with zeros: the entries beyond it
        are privileged ones that only the critic read in training (:mod:`agents.privileged`).
        """
        obs = np.asarray(observation, dtype=np.float64)
        d = obs.shape[-1]
        z = np.clip((obs - self._mean[:d]) * self._scale[:d], -self._clip, self._clip).astype(np.float32)
        extra = self._mean.size - d
        return z if extra <= 0 else np.concatenate([z, np.zeros((*z.shape[:-1], extra), np.float32)], axis=-1)

    def network_action(self, observation, deterministic: bool = True) -> np.ndarray:
        """The network's action in [-1, 1] (a correction for a residual agent)."""
        seen = observation if self.features is None else self.features(observation)
        return self.action_of_seen(seen, deterministic)

    def action_of_seen(self, seen, deterministic: bool = True) -> np.ndarray:
        """The network's action for what it reads: the observation, or its features."""
        return self.model.predict(self.normalize(seen), deterministic=deterministic)[0]
