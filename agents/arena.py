"""Common random roads for a population: J of P candidate policies on the same R roads per speed.

The direct policy searches (CMA-ES over a structured law's gains, :mod:`agents.structured`; over
an imitated network's output layer, :mod:`agents.imitation`) compare candidates on the same
roads, so that the differences between them are not the roads'.  One native vector env per
speed holds P x R cars, car ``p R + r`` being candidate p on road r (roads of
:func:`halfcar_gym.physics.road.road_seeds`); J is Eq. (26), from the mean squares of the record
after the transient.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from halfcar_gym.envs.config import at_fixed_speed
from halfcar_gym.support.reproducible import weighted_sum

__all__ = ["RoadArena", "DIVERGED_SCORE"]

DIVERGED_SCORE = 1e6       # J given to a car that diverged or hit its stroke limit


class RoadArena:
    """P candidates x R common roads at each of ``speeds`` [m/s] (module docstring).

    ``duration`` [s] recorded after ``transient`` [s]; roads ``road_seeds(seed, i, R)`` at the
    i-th speed.  :meth:`J` drives the cars with ``actor(obs, speed_index)`` (observations (P R, d)
    -> normalised actions (P R, 2)); ``actor.start(speed_index)``, if it exists, is called before
    each drive (a stateful actor forgets its cars there).
    """

    def __init__(self, env_id: str, env_kwargs: dict, *, speeds, realizations: int, duration: float,
                 transient: float, seed: int, popsize: int):
        from halfcar_gym.envs.config import CONTROL_PERIOD
        from halfcar_gym.physics.metrics import METRIC_NAMES, weight_vector
        from halfcar_gym.physics.road import road_seeds

        self.p, self.r = int(popsize), int(realizations)
        kw = at_fixed_speed(env_kwargs)
        period = kw.get("control_period", CONTROL_PERIOD)
        self.n_trans = int(round(float(transient) / period))
        self.n_rec = int(round(float(duration) / period))
        unit = {k: 1.0 for k in METRIC_NAMES}
        self.envs = [gym.make_vec(env_id, num_envs=self.p * self.r, vectorization_mode="vector_entry_point",
                                  max_episode_steps=self.n_trans + self.n_rec + 1, speed=float(v),
                                  reward_weights=unit, **kw) for v in speeds]
        self.seeds = [road_seeds(int(seed), i, self.r) for i in range(len(self.envs))]
        self.names, self.w = METRIC_NAMES, weight_vector()
        self.steps_per_call = len(self.envs) * self.p * self.r * (self.n_trans + self.n_rec)

    def J(self, actor) -> np.ndarray:
        """(S, P, R) J of Eq. (26) of each candidate on each road (DIVERGED_SCORE if it diverged)."""
        out = np.empty((len(self.envs), self.p, self.r))
        for i, env in enumerate(self.envs):
            obs, _ = env.reset(seed=self.seeds[i] * self.p)
            if hasattr(actor, "start"):
                actor.start(i)
            acc = np.zeros((env.num_envs, len(self.names)))
            bad = np.zeros(env.num_envs, dtype=bool)
            for t in range(self.n_trans + self.n_rec):
                obs, _, term, _, info = env.step(actor(obs, i))
                bad |= info["diverged"] | term
                if t >= self.n_trans:
                    acc += np.column_stack([info[k] for k in self.names])
            j = weighted_sum(acc / self.n_rec, self.w)
            j[bad] = DIVERGED_SCORE
            out[i] = j.reshape(self.p, self.r)
        return out

    def close(self) -> None:
        for env in self.envs:
            env.close()
