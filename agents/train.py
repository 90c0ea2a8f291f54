"""Train stable-baselines3 agents (SAC, TD3, PPO) on the half-car environments: :func:`train_sb3`.

:func:`agents.trainers.train` reads a :class:`agents.config.TrainingConfig` (from a shipped
config's name, a JSON path or a dict; the keys are documented there) and hands it to the trainer
of its algorithm (:data:`agents.trainers.TRAINERS`): this module's for SAC, TD3 and PPO;
``"cma-es"`` searches a structured law (:mod:`agents.structured`), ``"schedule"`` composes one
agent per speed band (:mod:`agents.scheduled`) and ``"average"`` one configuration trained with
several seeds (:mod:`agents.averaged`).  An SB3 training writes into ``out/``:

* ``model.zip`` and ``normalization.json`` (observation mean and variance, clip): the policy;
* ``config.json`` (the configuration with its seed) and ``metadata.json`` (env, seed, training
  time, held-out J);
* ``checkpoints/`` (model, normalisation and replay buffer) to resume an interrupted run;
* ``tb/`` TensorBoard logs; ``learning_curve.csv`` (time steps, wall time, held-out J);
* with ``"keep_best"``: ``best/`` (model, normalisation and ``best.json``: time steps, held-out J).

Observations are normalised by a running mean and variance (``VecNormalize``, rewards left as
they are unless ``normalize_reward``); the held-out evaluation runs the current policy with frozen
statistics on fixed road seeds (:func:`halfcar_gym.evaluation.evaluate`), so the curve is
comparable across runs.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
import warnings
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from halfcar_gym.support.files import write_atomic

from .common import TrainResult, algo_class, held_out_J_of, read_curve, save_normalization, vec_env_core
from .config import ACTIVATIONS, TrainingConfig, load_config, training_config
from .features import feature_map
from .policy import LearnedPolicy
from .residual import base_law, residual_spec

__all__ = ["train_sb3", "load_config", "TrainResult", "held_out_J", "held_out_J_of", "resume_hint",
           "ActorAverage", "LinearDecay", "actor_schedule", "relative_curve", "plot_learning_curves"]


def resume_hint(out: str | os.PathLike) -> str:
    """What an interrupted run into ``out`` kept, and how to continue it."""
    out = Path(out)
    state = out / "checkpoints" / "state.json"
    if state.exists():
        saved = f"checkpoint at {json.loads(state.read_text())['timesteps']} steps saved in {state.parent}"
    elif any(p.is_file() for p in out.glob("**/checkpoints/*")):
        saved = f"checkpoints saved in {out}"
    else:
        return f"no checkpoint saved yet in {out}; run the same command again to start over"
    return f"{saved}; run the same command with --resume to continue"


# -- one SB3 training run, in named steps --------------------------------------------------------

def train_sb3(cfg: TrainingConfig, out: str | os.PathLike, *, timesteps: int | None = None, resume: bool = False,
              progress: bool = True, seed: int | None = None) -> TrainResult:
    """Train the SAC, TD3 or PPO agent of ``cfg`` into ``out`` (module docstring)."""
    import torch

    out = Path(out)
    cfg = settled_config(cfg, out, resume, seed)
    total = int(cfg.timesteps if timesteps is None else timesteps)
    if total < 1:
        raise ValueError(f"timesteps must be a positive integer, got {total}")
    starts = first_update_step(cfg)
    if starts is not None and total <= starts:
        warnings.warn(f"{total} timesteps are not above learning_starts = {starts}: no gradient step runs, "
                      "the policy stays the initial one", UserWarning, stacklevel=2)
    (out / "checkpoints").mkdir(parents=True, exist_ok=True)
    write_atomic(out / "config.json", json.dumps(cfg.to_dict(), indent=2))
    torch.set_num_threads(1)
    run = Sb3Run(cfg, out, resume)
    run.learn(total, progress)
    return run.finish()


#: stable-baselines3's default ``learning_starts`` of its off-policy algorithms
_SB3_LEARNING_STARTS = {"sac": 100, "td3": 100}


def first_update_step(cfg) -> int | None:
    """The environment step after which an off-policy agent of ``cfg`` (a TrainingConfig or its
    dict) makes its first gradient step (``learning_starts``); None for PPO and the searches."""
    algo = cfg["algo"] if isinstance(cfg, dict) else cfg.algo
    hyper = (cfg.get("hyperparams") or {}) if isinstance(cfg, dict) else cfg.hyperparams
    if algo not in _SB3_LEARNING_STARTS:
        return None
    return int(hyper.get("learning_starts", _SB3_LEARNING_STARTS[algo]))


def settled_config(cfg: TrainingConfig, out: Path, resume: bool, seed: int | None) -> TrainingConfig:
    """``cfg`` as it is trained and saved: with the seed it is trained with, and with a structured
    residual base's gains copied in (those already saved when resuming), so that the trained agent
    keeps the base it learnt on."""
    cfg = dataclasses.replace(cfg, seed=int(cfg.seed if seed is None else seed))
    if cfg.residual and not cfg.residual.get("law"):
        saved = json.loads((out / "config.json").read_text()) if resume and (out / "config.json").exists() else {}
        law = (saved.get("residual") or {}).get("law") or base_law(str(cfg.residual.get("base", "")))
        if law is not None:
            cfg = dataclasses.replace(cfg, residual=dict(cfg.residual, law=law))
    return cfg


def make_training_env(cfg: TrainingConfig, seed: int):
    """The normalised SB3 VecEnv of ``cfg``: the half-car vector env, then the residual, feature,
    privileged-critic, shaping and reward-scale wrappers the configuration asks for."""
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from halfcar_gym.envs.sb3 import make_sb3_vec_env

    venv = make_sb3_vec_env(cfg.env_id, num_envs=cfg.n_envs, seed=seed, terminal_state=cfg.privileged_critic,
                            **cfg.env_kwargs)
    venv = VecMonitor(venv)       # episode return and length: TensorBoard's rollout/ep_rew_mean, ep_len_mean
    spec = residual_spec(cfg)
    if spec is not None:
        from .residual import ResidualVecEnv
        venv = ResidualVecEnv(venv, spec)
    fmap = feature_map(cfg)
    if fmap is not None:
        from .features import FeatureObservation
        venv = FeatureObservation(venv, fmap)
    if cfg.privileged_critic:
        from .privileged import PrivilegedObservation
        venv = PrivilegedObservation(venv)
    gamma = cfg.hyperparams.get("gamma", 0.99)
    if cfg.shaping == "lq":
        from .shaping import LQPotentialShaping
        period = vec_env_core(venv).config.control_period
        venv = LQPotentialShaping(venv, gamma, period * (spec.repeat if spec is not None else 1))
    if cfg.reward_scale == "soft-J":
        from .speed_scale import SpeedScaledReward
        venv = SpeedScaledReward(venv)
    return VecNormalize(venv, norm_obs=True, norm_reward=cfg.normalize_reward, clip_obs=10.0, gamma=gamma)


def new_model(cfg: TrainingConfig, venv, out: Path):
    """A new SB3 model of ``cfg`` on ``venv``; a residual agent's output layer starts at zero (its
    policy is then the reference exactly), SAC's exploration at ``initial_log_std`` if given."""
    extra = {}
    if cfg.action_noise_std:          # Gaussian exploration noise (TD3)
        from stable_baselines3.common.noise import NormalActionNoise
        extra["action_noise"] = NormalActionNoise(np.zeros(2), np.full(2, float(cfg.action_noise_std)))
    policy, policy_kwargs = "MlpPolicy", network_kwargs(cfg)
    if cfg.privileged_critic:
        from .privileged import ObservationActorSACPolicy
        policy = ObservationActorSACPolicy
        policy_kwargs["actor_obs_dim"] = venv.actor_obs_dim       # found through the wrappers
    hyper = dict(cfg.hyperparams)
    if cfg.lr_schedule == "linear":          # lr * progress_remaining: the learning rate ends at 0
        hyper["learning_rate"] = LinearDecay(float(hyper.get("learning_rate", 3e-4)))
    model = algo_class(cfg.algo)(policy, venv, seed=cfg.seed, device="cpu", verbose=0, tensorboard_log=str(out / "tb"),
                                 policy_kwargs=policy_kwargs or None, **hyper, **extra)
    if cfg.residual:
        zero_last_layer(model)
    if cfg.initial_log_std is not None:
        set_initial_log_std(model, cfg.initial_log_std)
    return model


class Sb3Run:
    """One SB3 training run into ``out``: the model and its env (new, or restored from the
    checkpoint when resuming), the held-out curve, the best policy so far and the averaged actor;
    :meth:`checkpoint`, :meth:`record` and :meth:`finish` write them atomically."""

    def __init__(self, cfg: TrainingConfig, out: Path, resume: bool):
        self.cfg, self.out, self.resumed = cfg, out, resume
        self.ckpt, self.best_dir = out / "checkpoints", out / "best"
        self.curve_path = out / "learning_curve.csv"
        venv = make_training_env(cfg, cfg.seed)
        state = self.ckpt / "state.json"
        if resume and state.exists():
            self.model, self.venv = self._restore(venv)
            self.curve = read_curve(self.curve_path)
            self.wall0 = float(json.loads(state.read_text())["wall_time"])
        else:
            self.model, self.venv, self.curve, self.wall0 = new_model(cfg, venv, out), venv, [], 0.0
        best = self.best_dir / "best.json"
        self.best = json.loads(best.read_text()) if resume and best.exists() else None
        self.average = None if cfg.actor_average is None else ActorAverage(
            self.model.actor, cfg.actor_average, self.ckpt / "actor_average.pt" if resume else None)
        self.residual, self.features = residual_spec(cfg), feature_map(cfg)
        self.learns = actor_schedule(cfg.actor_phases, cfg.actor_delay)
        self.t_start = time.perf_counter()

    def _restore(self, venv):
        from stable_baselines3.common.vec_env import VecNormalize

        venv = VecNormalize.load(str(self.ckpt / "vecnormalize.pkl"), venv.venv)
        model = algo_class(self.cfg.algo).load(self.ckpt / "model.zip", env=venv, device="cpu")
        if (self.ckpt / "replay_buffer.pkl").exists() and hasattr(model, "load_replay_buffer"):
            model.load_replay_buffer(self.ckpt / "replay_buffer.pkl")
        return model, venv

    def wall_time(self) -> float:
        """Training wall time so far [s], over all resumed sessions."""
        return self.wall0 + time.perf_counter() - self.t_start

    def averaged(self):
        """The averaged actor in place (or nothing to do without ``actor_average``)."""
        return nullcontext() if self.average is None else self.average.applied()

    def freeze_actor(self, frozen: bool) -> None:
        for p in self.model.actor.parameters():
            p.requires_grad_(not frozen)

    def checkpoint(self) -> None:
        """Model, normalisation, replay buffer, averaged actor and state, as one set."""
        from halfcar_gym.support.interrupt import deferred

        with deferred():                       # a signal waits until the whole set is written
            if self.average is not None:
                self.average.save(self.ckpt / "actor_average.pt")
            self.model.save(self.ckpt / "model.tmp.zip")
            os.replace(self.ckpt / "model.tmp.zip", self.ckpt / "model.zip")
            self.venv.save(str(self.ckpt / "vecnormalize.pkl.tmp"))
            os.replace(self.ckpt / "vecnormalize.pkl.tmp", self.ckpt / "vecnormalize.pkl")
            if hasattr(self.model, "save_replay_buffer"):
                self.model.save_replay_buffer(self.ckpt / "replay_buffer.tmp.pkl")
                os.replace(self.ckpt / "replay_buffer.tmp.pkl", self.ckpt / "replay_buffer.pkl")
            write_atomic(self.ckpt / "state.json", json.dumps({"timesteps": int(self.model.num_timesteps),
                                                               "wall_time": self.wall_time()}))

    def record(self) -> None:
        """A point of the held-out curve (and the best policy so far with ``keep_best``)."""
        model = self.model
        with self.averaged():
            j = held_out_J(model, self.venv, self.cfg, self.residual, self.features)
            improved = self.cfg.keep_best and (self.best is None or j < self.best["J"])
            if improved:
                self.best_dir.mkdir(exist_ok=True)
                model.save(self.best_dir / "model.tmp.zip")
                os.replace(self.best_dir / "model.tmp.zip", self.best_dir / "model.zip")
        if improved:
            save_normalization(self.venv, self.best_dir / "normalization.json")
            self.best = {"timesteps": int(model.num_timesteps), "J": j}
            write_atomic(self.best_dir / "best.json", json.dumps(self.best))
        self.curve.append({"timesteps": float(model.num_timesteps), "wall_time": self.wall_time(), "J": j})
        if getattr(model, "_logger", None) is not None:      # set once learning has started
            model.logger.record("eval/held_out_J", j)
        lines = ["timesteps,wall_time,J"] + [f"{int(c['timesteps'])},{c['wall_time']:.1f},{c['J']:.6g}"
                                              for c in self.curve]
        write_atomic(self.curve_path, "\n".join(lines) + "\n")

    def learn(self, total: int, progress: bool) -> None:
        """Learn up to ``total`` steps, recording and checkpointing on the configured periods."""
        every = self.cfg.eval.every
        if every and not self.curve:
            self.record()                              # the untrained policy: the curve's first point
        remaining = max(total - int(self.model.num_timesteps), 0)
        if remaining:
            self.model.learn(remaining, callback=_periodic_callback(self), progress_bar=progress,
                             reset_num_timesteps=not self.resumed,
                             tb_log_name=self.cfg.name or self.cfg.algo)
            if self.average is not None:
                self.average.update()                  # the callback ran before the last gradient step
        if every and (not self.curve or self.curve[-1]["timesteps"] < self.model.num_timesteps):
            self.record()
        if getattr(self.model, "_logger", None) is not None:
            self.model.logger.dump(self.model.num_timesteps)     # the last held-out J reaches TensorBoard too
        self.checkpoint()

    def finish(self) -> TrainResult:
        """Write the policy (the best one with ``keep_best``) and close the env."""
        if self.cfg.keep_best and self.best is not None:
            for name in ("model.zip", "normalization.json"):
                write_atomic(self.out / name, (self.best_dir / name).read_bytes())
        else:
            with self.averaged():
                self.model.save(self.out / "model.zip")
            save_normalization(self.venv, self.out / "normalization.json")
        wall = self.wall_time()
        self.venv.close()
        return TrainResult(out=self.out, timesteps=int(self.model.num_timesteps), wall_time=wall, curve=self.curve)


def _periodic_callback(run: Sb3Run):
    """The SB3 callback of ``run``: actor phases, the actor average, the held-out curve and
    checkpoints, each on its period in time steps."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Periodic(BaseCallback):
        def _on_training_start(self) -> None:
            if run.learns is not None:
                run.freeze_actor(not run.learns(self.num_timesteps))

        def _on_step(self) -> bool:
            n, k = self.num_timesteps, self.training_env.num_envs
            if run.learns is not None and run.learns(n) != run.learns(n - k):
                run.freeze_actor(not run.learns(n))    # the critic has learnt the current policy's values
            if run.average is not None:
                run.average.update()
            every, ck_every = run.cfg.eval.every, run.cfg.checkpoint_every
            if every and n // every != (n - k) // every:
                run.record()
            if ck_every and n // ck_every != (n - k) // ck_every:
                run.checkpoint()
            return True

    return Periodic()


def held_out_J(model, venv_norm, cfg: TrainingConfig, residual=None, features=None) -> float:
    """Mean over the evaluation speeds of J on the held-out roads, statistics frozen."""
    policy = LearnedPolicy(model, venv_norm.obs_rms.mean, venv_norm.obs_rms.var, venv_norm.clip_obs,
                           venv_norm.epsilon, residual=residual, features=features)
    return held_out_J_of(policy, cfg)


@dataclass(frozen=True)
class LinearDecay:
    """stable-baselines3 schedule ``start * progress_remaining``: from ``start`` to 0 at the budget."""

    start: float

    def __call__(self, progress_remaining: float) -> float:
        return self.start * progress_remaining


class ActorAverage:
    """Polyak average of an actor's parameters (Polyak and Juditsky, 1992), against the noise of
    the critic's gradient; ``applied()`` puts the average into the actor for a while."""

    def __init__(self, actor, tau: float, path: Path | None = None):
        import torch
        if not 0.0 < tau <= 1.0:
            raise ValueError(f"config 'actor_average' must be in (0, 1], got {tau}")
        self.tau, self._params = float(tau), list(actor.parameters())
        self.average = [p.detach().clone() for p in self._params]
        if path is not None and path.exists():
            for a, saved in zip(self.average, torch.load(path)):
                a.copy_(saved)

    def update(self) -> None:
        import torch
        with torch.no_grad():
            for a, p in zip(self.average, self._params):
                a.mul_(1.0 - self.tau).add_(p, alpha=self.tau)

    def _swap(self) -> None:
        import torch
        with torch.no_grad():
            for a, p in zip(self.average, self._params):
                live = p.detach().clone()
                p.copy_(a)
                a.copy_(live)

    @contextmanager
    def applied(self):
        self._swap()
        try:
            yield
        finally:
            self._swap()

    def save(self, path: Path) -> None:
        import torch
        tmp = path.with_suffix(".tmp")
        torch.save(self.average, tmp)
        os.replace(tmp, path)


def actor_schedule(phases: dict[str, int] | None, delay: int):
    """``learns(n)``: whether the actor learns at time step n, or None if it always does.

    It is fixed for the first ``delay`` steps; with ``phases`` ``{"actor": A, "critic": C}`` (the
    config's ``actor_phases``, validated by :class:`TrainingConfig`) it then learns for A steps and
    stays fixed for C steps, in turn."""
    if phases is None:
        return (lambda n: n >= delay) if delay else None
    a, c = phases["actor"], phases["critic"]
    return lambda n: n >= delay and (n - delay) % (a + c) < a


def network_kwargs(cfg: TrainingConfig) -> dict[str, Any]:
    """``cfg.policy_kwargs`` with the activation's name replaced by its torch class.

    With ReLU a critic is piecewise linear in the action (its action gradient piecewise
    constant); with SiLU or Tanh it is smooth.
    """
    import torch
    kwargs = dict(cfg.policy_kwargs)
    name = kwargs.get("activation_fn")
    if name is not None:
        if name not in ACTIVATIONS:
            raise ValueError(f"config 'policy_kwargs.activation_fn' must be one of {ACTIVATIONS}, got {name!r}")
        kwargs["activation_fn"] = getattr(torch.nn, name)
    return kwargs


def zero_last_layer(model) -> None:
    """Zero the actor's output layer, so that the deterministic action starts at 0."""
    import torch
    actor = getattr(model, "actor", None)
    net = actor.mu if actor is not None else model.policy.action_net
    layer = [m for m in net.modules() if isinstance(m, torch.nn.Linear)][-1]
    with torch.no_grad():
        layer.weight.zero_()
        layer.bias.zero_()
    if actor is not None and hasattr(model, "actor_target"):
        model.actor_target.load_state_dict(actor.state_dict())


def set_initial_log_std(model, value: float) -> None:
    """SAC's exploration starts at std = exp(value) (pre-tanh) in every state.

    stable-baselines3's ``policy_kwargs["log_std_init"]`` acts only with gSDE; without it the
    log-std is a linear layer of the features whose random initialisation gives std ~ 1, so a
    residual agent would explore over the whole action range around its reference.
    """
    import torch
    layer = getattr(getattr(model, "actor", None), "log_std", None)
    if not isinstance(layer, torch.nn.Linear):
        raise ValueError("config 'initial_log_std' needs algo 'sac' without gSDE")
    with torch.no_grad():
        layer.weight.zero_()
        layer.bias.fill_(float(value))


def relative_curve(folder: str | os.PathLike, reference: str = "skyhook-continuous"):
    """Wall time [min], held-out J / the reference policy's J, and the last time step of a run.

    Runs evaluate on different road sets (``eval`` in their config.json), so their J are put on
    one scale by the J of a baseline policy (``tuple(baselines.support_matrix())``) in each run's environment
    on its held-out roads."""
    import gymnasium as gym

    from halfcar_gym import registry

    folder = Path(folder)
    cfg = training_config(json.loads((folder / "config.json").read_text()))
    rows = read_curve(folder / "learning_curve.csv")
    env = gym.make(cfg.env_id, **cfg.env_kwargs)
    try:
        ref = held_out_J_of(registry.make(reference, env), cfg)      # in the run's env, on its roads
    finally:
        env.close()
    return [r["wall_time"] / 60.0 for r in rows], [r["J"] / ref for r in rows], rows[-1]["timesteps"]


def plot_learning_curves(folders, path: str | os.PathLike, reference: str = "skyhook-continuous",
                         labels=None, title: str = "Learning curves on fixed held-out roads") -> Path:
    """PNG of held-out J relative to ``reference`` (:func:`relative_curve`) against wall time.

    Wall time is the common axis: an SB3 agent's steps are decisions, a CMA-ES search's are the
    simulated car steps of all its candidates. ``labels`` name the curves (default: the
    folders' names)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.0, 4.0))
    folders = list(folders)
    labels = [Path(f).name for f in folders] if labels is None else list(labels)
    if len(labels) != len(folders):
        raise ValueError(f"labels: {len(labels)} given for {len(folders)} folders; need one per folder")
    for folder, label in zip(folders, labels):
        minutes, ratio, steps = relative_curve(folder, reference)
        ax.plot(minutes, ratio, marker="o", ms=3, label=f"{label} ({steps / 1e6:.4g} M steps)")
    ax.set_xlabel("training wall time on this machine [min]")
    ax.set_ylabel(f"held-out J / J of {reference} [-]")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
