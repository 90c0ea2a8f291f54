"""Which function trains which algorithm, and the one entry point that trains a configuration.

:data:`TRAINERS` maps the ``"algo"`` of a :class:`agents.config.TrainingConfig` to the function
that trains it: stable-baselines3's SAC, TD3 and PPO (:func:`agents.train.train_sb3`), the CMA-ES
search of a structured law (:func:`agents.structured.train_search`), the imitation of a teacher
(:func:`agents.imitation.train_imitation`), and the composed policies, a speed schedule
(:func:`agents.scheduled.train_schedule`) and a seed average (:func:`agents.averaged.train_average`),
which train their members through :func:`run_trainer` itself (handed to them as ``train_member``).
"""

from __future__ import annotations

import os

from .averaged import train_average
from .common import TrainResult, write_metadata
from .config import training_config
from .imitation import train_imitation
from .scheduled import train_schedule
from .structured import train_search
from .train import resume_hint, train_sb3

__all__ = ["TRAINERS", "COMPOSED", "run_trainer", "train"]

#: algo -> the function ``f(cfg, out, *, timesteps, resume, progress, seed)`` that trains it
TRAINERS = {"sac": train_sb3, "td3": train_sb3, "ppo": train_sb3, "cma-es": train_search,
            "imitation": train_imitation, "schedule": train_schedule, "average": train_average}
#: the algorithms whose trainer trains member configurations (they get ``train_member``)
COMPOSED = ("schedule", "average")


def run_trainer(cfg, out: str | os.PathLike, *, timesteps: int | None = None, resume: bool = False,
                progress: bool = True, seed: int | None = None) -> TrainResult:
    """Train the :class:`agents.config.TrainingConfig` ``cfg`` into ``out`` with its algorithm's
    trainer (:data:`TRAINERS`), then write the folder's metadata (:func:`agents.common.write_metadata`)."""
    extra = {"train_member": run_trainer} if cfg.algo in COMPOSED else {}
    result = TRAINERS[cfg.algo](cfg, out, timesteps=timesteps, resume=resume, progress=progress, seed=seed, **extra)
    write_metadata(result.out)
    return result


def train(config, out: str | os.PathLike, *, timesteps: int | None = None, resume: bool = False,
          progress: bool = True, seed: int | None = None) -> TrainResult:
    """Train per ``config`` (a name, JSON path, dict or :class:`agents.config.TrainingConfig`) into ``out``;
    ``resume`` continues from the newest checkpoint.

    ``timesteps`` overrides the config's budget (generations for ``cma-es``), ``seed`` its seed.
    Interrupted by SIGINT or SIGTERM, it raises :class:`halfcar_gym.support.interrupt.Interrupted`
    with :func:`agents.train.resume_hint`."""
    from halfcar_gym.support.interrupt import on_interrupt

    cfg = training_config(config)
    with on_interrupt(lambda: resume_hint(out)):
        return run_trainer(cfg, out, timesteps=timesteps, resume=resume, progress=progress, seed=seed)
