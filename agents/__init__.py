"""Learned baselines: stable-baselines3 agents and searched laws on the half-car environments.

``agents.load(name)`` returns a trained policy shipped in ``agents/policies/<name>/`` (or a
path to a training output folder): a stable-baselines3 model (``model.zip``) or a structured law
found by CMA-ES (``law.json``, :mod:`agents.structured`) or one agent per speed band
(``schedule.json``, :mod:`agents.scheduled`) or the average of agents trained with different seeds
(``average.json``, :mod:`agents.averaged`), with the baselines' interface: ``reset()``,
``act(observation)`` and stable-baselines3's ``predict(observation, state, episode_start,
deterministic)``; the observation normalisation saved beside the model is applied.  Training:
:func:`agents.train.train` or ``halfcar-gym train``.  Needs the ``[rl]`` extra.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

POLICY_DIR = Path(__file__).resolve().parent / "policies"
#: a folder with config.json and one of these is a policy
POLICY_MARKERS = ("model.zip", "law.json", "schedule.json", "average.json")

__all__ = ["LearnedPolicy", "NetworkPolicy", "load", "available", "member_folders", "POLICY_DIR"]


class NetworkPolicy:
    """The policies' interface around :meth:`network_action` (actions in [-1, 1]): with a residual
    configuration the action is a correction, held for ``repeat`` control periods and added to
    the reference's action (:mod:`agents.residual`)."""

    def __init__(self, name: str, residual=None):
        self.name = name
        self.residual = residual          # agents.residual.ResidualSpec or None
        self._held = None

    def network_action(self, observation, deterministic: bool = True) -> np.ndarray:
        raise NotImplementedError

    def reset(self) -> None:
        """Forget the held residual (start of every episode of a single env)."""
        self._held = None

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """Actions in [-1, 1] for a batch (or a single) observation; SB3's signature."""
        act = self.network_action(observation, deterministic=deterministic)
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
        return self.model.predict(self.normalize(seen), deterministic=deterministic)[0]


def _is_policy(folder: Path) -> bool:
    return (folder / "config.json").exists() and any((folder / f).exists()
                                                     for f in POLICY_MARKERS)


def member_folders(folder: Path) -> list[Path]:
    """The policy folders a composed policy (a speed schedule or an average) is made of, at
    every depth; empty for a single agent or law."""
    folder = Path(folder)
    if (folder / "schedule.json").exists():
        subs = [m["folder"] for m in json.loads((folder / "schedule.json").read_text())["members"]]
    elif (folder / "average.json").exists():
        subs = json.loads((folder / "average.json").read_text())["members"]
    else:
        return []
    return [f for sub in subs for f in (folder / sub, *member_folders(folder / sub))]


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
    if (folder / "average.json").exists():
        from .averaged import load_average
        return load_average(folder)
    if not (folder / "model.zip").exists():
        from .structured import load_law
        return load_law(folder)
    from .train import _algo_class, feature_map, residual_spec

    norm = json.loads((folder / "normalization.json").read_text())
    cfg = json.loads((folder / "config.json").read_text())
    model = _algo_class(cfg["algo"]).load(folder / "model.zip", device="cpu")
    return LearnedPolicy(model, norm["mean"], norm["var"], norm["clip_obs"], norm["epsilon"],
                         name=folder.name, residual=residual_spec(cfg), features=feature_map(cfg))


#: the files of a policy folder that define its behaviour (hashed by :func:`policy_digest`)
POLICY_FILES = ("config.json", "law.json", "model.zip", "normalization.json", "schedule.json", "average.json")


def policy_digest(folder: Path) -> str:
    """SHA-256 over a policy folder's :data:`POLICY_FILES`, with those of the members of a speed
    schedule or an average (:mod:`agents.scheduled`, :mod:`agents.averaged`)."""
    import hashlib

    folder = Path(folder)
    h = hashlib.sha256()
    for sub in (folder, *member_folders(folder)):
        for fname in POLICY_FILES:
            if (sub / fname).exists():
                key = fname if sub == folder else f"{sub.relative_to(folder)}/{fname}"
                h.update(key.encode())
                h.update((sub / fname).read_bytes())
    return h.hexdigest()


def _spec(name: str, folder: Path):
    from halfcar_gym.registry import PolicySpec

    cfg = json.loads((folder / "config.json").read_text())
    return PolicySpec(name=name, factory=lambda env, _name=name: load(_name), env_id=cfg["env_id"],
                      env_kwargs=dict(cfg.get("env_kwargs", {})), summary=cfg.get("description", ""),
                      source="halfcar_gym.agents", digest=lambda _f=folder: policy_digest(_f))


def policy_specs():
    """The shipped learned policies as :class:`halfcar_gym.registry.PolicySpec` (entry point of
    the group ``halfcar_gym.policies``), each with the environment it was trained on.  Listing
    them needs no torch; building one needs the ``[rl]`` extra."""
    return [_spec(name, POLICY_DIR / name) for name in available()]


def spec_for_path(name: str):
    """The spec of a training output folder given by its path, None if ``name`` is none
    (entry point of the group ``halfcar_gym.policy_resolvers``)."""
    folder = Path(name)
    return _spec(name, folder) if _is_policy(folder) else None
