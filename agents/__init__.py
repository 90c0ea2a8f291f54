"""Learned baselines: stable-baselines3 agents on the half-car environments.

``agents.load(name)`` returns a trained policy shipped in ``agents/policies/<name>/`` (or a
path to a training output folder) with the baselines' interface: ``reset()``,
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
                 name: str = "learned"):
        self.model = model
        self.name = name
        self._mean = np.asarray(obs_mean, dtype=np.float64)
        self._scale = 1.0 / np.sqrt(np.asarray(obs_var, dtype=np.float64) + epsilon)
        self._clip = float(clip_obs)

    def normalize(self, observation: np.ndarray) -> np.ndarray:
        """(obs - mean) / sqrt(var + eps), clipped, float32 (what the network was trained on)."""
        z = (np.asarray(observation, dtype=np.float64) - self._mean) * self._scale
        return np.clip(z, -self._clip, self._clip).astype(np.float32)

    def reset(self) -> None:
        """Memory-less policy: nothing to reset."""

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """Actions in [-1, 1] for a batch (or a single) observation; SB3's signature."""
        return self.model.predict(self.normalize(observation), state=state, episode_start=episode_start,
                                  deterministic=deterministic)

    def act(self, observation) -> np.ndarray:
        """The deterministic action for one observation."""
        return self.predict(observation, deterministic=True)[0]


def available() -> list[str]:
    """Names of the shipped policies."""
    return sorted(p.name for p in POLICY_DIR.iterdir() if (p / "model.zip").exists()) \
        if POLICY_DIR.exists() else []


def load(name: str) -> LearnedPolicy:
    """A shipped policy by name (see :func:`available`), or a training output folder."""
    from .train import _algo_class

    folder = Path(name)
    if not (folder / "model.zip").exists():
        folder = POLICY_DIR / name
    if not (folder / "model.zip").exists():
        raise ValueError(f"no trained policy {name!r}; shipped: {available()}")
    norm = json.loads((folder / "normalization.json").read_text())
    cfg = json.loads((folder / "config.json").read_text())
    model = _algo_class(cfg["algo"]).load(folder / "model.zip", device="cpu")
    return LearnedPolicy(model, norm["mean"], norm["var"], norm["clip_obs"], norm["epsilon"],
                         name=folder.name)
