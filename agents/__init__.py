"""Learned baselines: stable-baselines3 agents and searched laws on the half-car environments.

``agents.load(name)`` returns a trained policy shipped in ``agents/policies/<name>/`` (or a
path to a training output folder): a stable-baselines3 model (``model.zip``) or a structured law
found by CMA-ES (``law.json``, :mod:`agents.structured`) or one agent per speed band
(``schedule.json``, :mod:`agents.scheduled`), with the baselines' interface: ``reset()``,
``act(observation)`` and stable-baselines3's ``predict(observation, state, episode_start,
deterministic)``; the observation normalisation saved beside the model is applied.  Training:
:func:`agents.train.train` or ``halfcar-gym train``.  Needs the ``[rl]`` extra.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

POLICY_DIR = Path(__file__).resolve().parent / "policies"

__all__ = ["LearnedPolicy", "load", "available", "POLICY_DIR"]


class LearnedPolicy:
    """A stable-baselines3 model behind the policies' interface, normalising observations."""

    def __init__(self, model, obs_mean, obs_var, clip_obs: float = 10.0, epsilon: float = 1e-8,
                 name: str = "learned", residual=None, features=None):
        self.model = model
        self.features = features          # agents.features.FeatureMap or None
        self.residual = residual          # agents.residual.ResidualSpec or None
        self._held = None
        self.name = name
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

    def reset(self) -> None:
        """Forget the held residual (start of every episode of a single env)."""
        self._held = None

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """Actions in [-1, 1] for a batch (or a single) observation; SB3's signature."""
        seen = observation if self.features is None else self.features(observation)
        act, state = self.model.predict(self.normalize(seen), state=state,
                                        episode_start=episode_start, deterministic=deterministic)
        if self.residual is None:
            return act, state
        obs = np.asarray(observation)
        single = obs.ndim == 1
        obs, act = obs.reshape(-1, obs.shape[-1]), act.reshape(-1, act.shape[-1])
        start = np.zeros(len(obs), dtype=bool) if episode_start is None else \
            np.asarray(episode_start, dtype=bool).reshape(len(obs))
        if self._held is None or len(self._held) != len(obs):
            self._held, self._count = act.copy(), np.zeros(len(obs), dtype=np.int64)
            start[:] = True
        self._count[start] = 0
        due = self._count % self.residual.repeat == 0
        self._held[due] = act[due]               # a new correction every `repeat` steps
        self._count += 1
        out = self.residual.act(obs, self._held, start)
        return (out[0] if single else out), state

    def act(self, observation) -> np.ndarray:
        """The deterministic action for one observation."""
        return self.predict(observation, deterministic=True)[0]


def _is_policy(folder: Path) -> bool:
    return (folder / "config.json").exists() and any((folder / f).exists()
                                                     for f in ("model.zip", "law.json", "schedule.json"))


def policy_folder(name: str) -> Path | None:
    """The folder of a shipped policy name or a training output path, None if it is neither."""
    for folder in (POLICY_DIR / name, Path(name)):
        if _is_policy(folder):
            return folder
    return None


def available() -> list[str]:
    """Names of the shipped policies."""
    return sorted(p.name for p in POLICY_DIR.iterdir() if _is_policy(p)) if POLICY_DIR.exists() else []


def load(name: str):
    """A shipped policy by name (see :func:`available`), or a training output folder."""
    folder = policy_folder(name)
    if folder is None:
        raise ValueError(f"no trained policy {name!r}; shipped: {available()}")
    if (folder / "schedule.json").exists():
        from .scheduled import load_schedule
        return load_schedule(folder)
    if not (folder / "model.zip").exists():
        from .structured import load_law
        return load_law(folder)
    from .train import _algo_class, feature_map, residual_spec

    norm = json.loads((folder / "normalization.json").read_text())
    cfg = json.loads((folder / "config.json").read_text())
    model = _algo_class(cfg["algo"]).load(folder / "model.zip", device="cpu")
    return LearnedPolicy(model, norm["mean"], norm["var"], norm["clip_obs"], norm["epsilon"],
                         name=folder.name, residual=residual_spec(cfg), features=feature_map(cfg))
