"""Learned baselines: stable-baselines3 agents and searched laws on the half-car environments.

``agents.load(name)`` returns a trained policy shipped in ``agents/policies/<name>/`` (or a
path to a training output folder): a stable-baselines3 model (``model.zip``) or a structured law
found by CMA-ES (``law.json``, :mod:`agents.structured`) or one agent per speed band
(``schedule.json``, :mod:`agents.scheduled`) or the average of agents trained with different seeds
(``average.json``, :mod:`agents.averaged`), with the baselines' interface: ``reset()``,
``act(observation)`` and stable-baselines3's ``predict(observation, state, episode_start,
deterministic)``; the observation normalisation saved beside the model is applied.  Every policy
knows the environment it was trained on: ``env_id``, ``env_kwargs``, ``make_env(**overrides)``
and ``check_env(env)`` (:mod:`agents.policy`).  Each shipped folder's ``metadata.json`` gives its
env, seed, training time and held-out J.  Training: :func:`agents.trainers.train` or ``halfcar-gym
train``, from a :class:`agents.config.TrainingConfig`.  Needs the ``[rl]`` extra.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from halfcar_gym.registry import PolicySpec

from .common import POLICY_DIR, POLICY_FILES, POLICY_MARKERS, available, is_policy, member_folders, policy_folder
from .loading import load
from .policy import EnvBound, LearnedPolicy, NetworkPolicy

__all__ = ["LearnedPolicy", "NetworkPolicy", "EnvBound", "load", "available", "member_folders", "policy_folder",
           "is_policy", "policy_digest", "policy_specs", "spec_for_path", "POLICY_DIR", "POLICY_FILES",
           "POLICY_MARKERS"]


def policy_digest(folder: Path) -> str:
    """SHA-256 over a policy folder's :data:`POLICY_FILES`, with those of the members of a speed
    schedule or an average (:mod:`agents.scheduled`, :mod:`agents.averaged`)."""
    folder = Path(folder)
    h = hashlib.sha256()
    for sub in (folder, *member_folders(folder)):
        for fname in POLICY_FILES:
            if (sub / fname).exists():
                key = fname if sub == folder else f"{sub.relative_to(folder)}/{fname}"
                h.update(key.encode())
                h.update((sub / fname).read_bytes())
    return h.hexdigest()


#: what building a network policy needs beyond the core (a searched law needs neither)
NETWORK_MODULES = ("torch", "stable_baselines3")


def _spec(name: str, folder: Path) -> PolicySpec:
    cfg = json.loads((folder / "config.json").read_text())
    networks = any((f / "model.zip").exists() for f in (folder, *member_folders(folder)))
    return PolicySpec(name=name, factory=lambda env, _name=name: load(_name), env_id=cfg["env_id"],
                      env_kwargs=dict(cfg.get("env_kwargs", {})), summary=cfg.get("description", ""),
                      source="halfcar_gym.agents", digest=lambda _f=folder: policy_digest(_f),
                      requires=NETWORK_MODULES if networks else ())


def policy_specs():
    """The shipped learned policies as :class:`halfcar_gym.registry.PolicySpec` (entry point of
    the group ``halfcar_gym.policies``), each with the environment it was trained on.  Listing
    them needs no torch; building a network needs the ``[rl]`` extra (:attr:`PolicySpec.requires`)."""
    return [_spec(name, POLICY_DIR / name) for name in available()]


def spec_for_path(name: str):
    """The spec of a training output folder given by its path, None if ``name`` is none
    (entry point of the group ``halfcar_gym.policy_resolvers``)."""
    folder = Path(name)
    return _spec(name, folder) if is_policy(folder) else None
