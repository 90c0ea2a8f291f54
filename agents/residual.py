"""Residual policies: a learned correction added to a classical baseline's action.

Residual policy learning (Silver et al., 2018; Johannink et al., 2019): the agent's action
``r`` in [-1, 1] is added to the action ``b`` of a reference controller from :mod:`baselines`
(for example skyhook, or a structured law of :mod:`agents.structured`) that reads the same
observation,

    a = clip(b + authority * r, -1, 1),

so that ``r = 0`` reproduces the reference exactly and the agent only has to learn where the
reference is wrong.  With ``"space": "force"`` the correction acts on the body force the reference
asks for instead (``f_d`` of :mod:`agents.structured`, in units of the full-current force; the
reference is a structured law or continuous skyhook, ``f_d = -v_b / 0.1 m/s``), and the dampers
apply the share of it they can at every control period,

    f = clip(clip(f_d, -1, 1) + authority * r, -1, 1),    I = I_max clip(-f sign(v_rel), 0, 1),

so a correction held over several periods still pushes only against the stroke, whichever way
the wheel moves meanwhile.  ``authority = 2`` lets the correction reach every current (every
force) from every reference action.  With ``repeat = k`` the agent decides every k control
periods and holds its correction while the reference still acts at every period (a fast inner
law, a slower learned outer loop with a longer horizon per decision).  The configuration key
``"residual": {"base": "skyhook", "authority": 2.0, "repeat": 4, "space": "current"}`` turns
it on; a structured law as the base is copied into the configuration a training saves
(``"law"``), so that the trained agent keeps the base it learnt on.  The same composition runs
in training (:class:`ResidualVecEnv`) and in the loaded policy (:class:`agents.LearnedPolicy`).
"""

from __future__ import annotations

import json
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper

from halfcar_gym import baselines, registry
from halfcar_gym.envs.config import at_fixed_speed

from .common import policy_folder
from .structured import StructuredLaw, law_from_json, passive_share, start_gains

__all__ = ["HeldLaw", "ResidualSpec", "ResidualVecEnv", "compose", "base_law", "residual_spec"]


def compose(base_action: np.ndarray, residual: np.ndarray, authority: float) -> np.ndarray:
    """``clip(base + authority * residual, -1, 1)`` as float32."""
    return np.clip(np.asarray(base_action, dtype=np.float64) + authority * np.asarray(residual, dtype=np.float64),
                   -1.0, 1.0).astype(np.float32)


def base_law(name: str) -> dict[str, Any] | None:
    """The contents of ``law.json`` if ``name`` is a structured law (:mod:`agents.structured`)."""
    folder = policy_folder(name)
    path = None if folder is None else folder / "law.json"
    return json.loads(path.read_text()) if path is not None and path.exists() else None


def residual_spec(cfg) -> ResidualSpec | None:
    """The residual reference policy of a :class:`agents.config.TrainingConfig`, or None."""
    return ResidualSpec(cfg.residual, cfg.env_id, cfg.env_kwargs) if cfg.residual else None


class ResidualSpec:
    """The reference policy and authority of a residual configuration, built for one env layout."""

    def __init__(self, spec: dict[str, Any], env_id: str, env_kwargs: dict[str, Any]):
        self.name = str(spec.get("base", ""))
        self.law = spec.get("law") or base_law(self.name)      # a structured law's gains, or None
        if self.name not in tuple(baselines.support_matrix()) and self.law is None:
            raise ValueError(f"residual 'base' must be one of {tuple(baselines.support_matrix())} or a structured law "
                             f"(agents/policies/<name>/law.json), got {self.name!r}")
        self.authority = float(spec.get("authority", 2.0))
        if not 0.0 < self.authority <= 2.0:
            raise ValueError(f"residual 'authority' must be in (0, 2], got {self.authority}")
        self.repeat = int(spec.get("repeat", 1))
        if self.repeat < 1:
            raise ValueError(f"residual 'repeat' must be a positive integer, got {spec.get('repeat')!r}")
        self.space = str(spec.get("space", "current"))
        if self.space not in ("current", "force"):
            raise ValueError(f"residual 'space' must be 'current' or 'force', got {self.space!r}")
        if self.space == "force" and self.law is None and self.name != "skyhook-continuous":
            raise ValueError("residual 'space': 'force' needs a base that asks for a body force: "
                             f"'skyhook-continuous' or a structured law, got {self.name!r}")
        env = gym.make(env_id, **at_fixed_speed(env_kwargs))
        try:
            if self.law is not None:
                self.base = law_from_json(env.unwrapped, self.law, name=self.name)
            elif self.space == "force":          # continuous skyhook as the structured law it is
                self.base = StructuredLaw(env.unwrapped, start_gains(1, 0), 0, 0.0, 1.0, name=self.name)
            else:
                self.base = registry.make(self.name, env.unwrapped)
        finally:
            env.close()

    @property
    def stateless(self) -> bool:
        """Whether :meth:`act` keeps no state between calls (a force-space residual on a structured
        law: the base's asked force is a function of the observation), so that any subset of cars
        may act alone."""
        return self.space == "force"

    def act(self, observation: np.ndarray, residual: np.ndarray, episode_start=None) -> np.ndarray:
        """The composed action for a batch of raw observations and residuals."""
        if self.space == "current":
            b, _ = self.base.predict(observation, episode_start=episode_start)
            return compose(b, residual, self.authority)
        fd, rate = self.base.desired_force(np.asarray(observation, dtype=np.float64))
        force = np.clip(np.clip(fd, -1.0, 1.0) + self.authority * np.asarray(residual, dtype=np.float64), -1.0, 1.0)
        return self.base.action_of_current(self.base.current_max * passive_share(force, rate))


class HeldLaw:
    """A structured law (:mod:`agents.structured`) acted out as a force residual on ``spec``'s base.

    Every ``spec.repeat`` control periods the correction that turns the base's asked force into the
    law's, ``r = clip((clip(f_law, -1, 1) - clip(f_base, -1, 1)) / authority, -1, 1)``, is taken and
    then held, while the base acts at every period, exactly as a trained residual agent acts.  With
    ``repeat = 1`` this is the law itself; with more, its J shows what holding a correction costs the
    best policy the residual agents could learn (the law is one of them when its forces are within
    reach).  Batch policy interface: ``reset()`` and ``predict(observation, episode_start=...)``.
    """

    def __init__(self, spec: ResidualSpec, law):
        if spec.space != "force":
            raise ValueError(f"HeldLaw needs a residual spec with 'space': 'force', got {spec.space!r}")
        self.spec, self.law = spec, law
        self.reset()

    def reset(self) -> None:
        """Start of every episode: the next call takes a new correction."""
        self._count, self._held = 0, None

    def correction(self, observation: np.ndarray) -> np.ndarray:
        """(N, 2) residual in [-1, 1] that gives the law's asked force on top of the base's."""
        obs = np.asarray(observation, dtype=np.float64).reshape(-1, np.shape(observation)[-1])
        f_law, _ = self.law.desired_force(obs)
        f_base, _ = self.spec.base.desired_force(obs)
        return np.clip((np.clip(f_law, -1.0, 1.0) - np.clip(f_base, -1.0, 1.0)) / self.spec.authority, -1.0, 1.0)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """Actions in [-1, 1] for a batch of observations (all cars decide on the same periods)."""
        if episode_start is not None and np.all(episode_start):
            self.reset()
        if self._count % self.spec.repeat == 0:
            self._held = self.correction(observation)
        self._count += 1
        return self.spec.act(np.asarray(observation).reshape(len(self._held), -1), self._held), state


class ResidualVecEnv(VecEnvWrapper):
    """An SB3 VecEnv whose actions are residuals on ``spec``'s reference policy (raw observations).

    One step of this env is ``spec.repeat`` steps of the wrapped one; its reward is their mean
    (the env's reward is already a mean over its step).  A car whose episode ends within the
    step reports that end, with the rewards up to it; its next observation is that of the new
    episode after the remaining inner steps (a random start either way).
    """

    def __init__(self, venv, spec: ResidualSpec):
        super().__init__(venv)
        self.spec = spec
        self._obs: np.ndarray | None = None
        self._start = np.ones(venv.num_envs, dtype=bool)
        self._residual: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        self._obs = self.venv.reset()
        self._start[:] = True
        return self._obs

    def step_async(self, actions: np.ndarray) -> None:
        self._residual = np.asarray(actions)

    def step_wait(self):
        n = self.num_envs
        total, steps = np.zeros(n), np.zeros(n)
        done = np.zeros(n, dtype=bool)
        final = [None] * n
        for _ in range(self.spec.repeat):
            self.venv.step_async(self.spec.act(self._obs, self._residual, self._start))
            obs, rewards, dones, infos = self.venv.step_wait()
            live = ~done
            total[live] += rewards[live]
            steps[live] += 1
            for i in np.flatnonzero(live & dones):
                final[i] = infos[i]
            done |= dones
            self._obs, self._start = obs, np.asarray(dones, dtype=bool).copy()
        infos = [final[i] if final[i] is not None else infos[i] for i in range(n)]
        return self._obs, (total / steps).astype(np.float32), done, infos
