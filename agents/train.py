"""Train stable-baselines3 agents on the half-car environments from small JSON configurations.

A configuration (see ``agents/configs/``) names the algorithm (sac, td3, ppo), the environment
and its options, the number of parallel cars, the budget, the seed, network and algorithm
hyper-parameters, the held-out evaluation (speeds, road realisations, seed, period) and the
checkpoint period.  Optional keys: ``"residual"`` (the agent corrects a baseline's action,
:mod:`agents.residual`), ``"shaping": "lq"`` (potential-based shaping with the LQ value
function, :mod:`agents.shaping`), ``"privileged_critic": true`` (SAC's critics also see the
simulator's full state, :mod:`agents.privileged`), ``"reward_scale": "soft-J"`` (rewards
relative to the soft car's J at the episode's speed, :mod:`agents.speed_scale`),
``"features": {"speed_order": k}`` (the actor and critics read physical features, road
velocities instead of road heights, :mod:`agents.features`), ``"actor_delay": N`` (SAC,
TD3: the actor stays fixed for the first N steps while the critics learn the values of the
starting policy, so that its first updates follow a trained critic), ``"actor_phases":
{"actor": A, "critic": C}`` (after the delay the actor learns for A steps, then stays fixed for C
steps while the critics learn its values, in turn: approximate policy iteration),
``"keep_best": true`` (the written policy is the one with the lowest held-out J, not the last),
``"actor_average": tau`` (SAC, TD3: the evaluated and written actor is the Polyak average of the
learning one, ``avg <- (1 - tau) avg + tau actor`` after every vector step, :class:`ActorAverage`),
``"initial_log_std": x`` (SAC: exploration starts at std e^x in every state) and
``"lr_schedule": "linear"`` (the learning rate falls linearly from its value to 0 at the budget).
Training writes into ``out/``:

* ``model.zip`` and ``normalization.json`` (observation mean and variance, clip): the policy;
* ``checkpoints/`` (model, normalisation and replay buffer) to resume an interrupted run;
* ``tb/`` TensorBoard logs; ``learning_curve.csv`` (time steps, wall time, held-out J);
* with ``"keep_best"``: ``best/`` (model, normalisation and ``best.json``: time steps, held-out J).

``"algo": "cma-es"`` instead searches the gains of a structured semi-active law
(:mod:`agents.structured`, keys ``"law"`` (``order``, ``road_rates``, ``memory_rates``, and
``start``: a shipped law to start from) and ``"search"``; the budget is in generations and the
result is ``law.json``).  ``"algo": "schedule"`` trains one agent per speed band and composes
them (:mod:`agents.scheduled`); ``"algo": "average"`` trains one configuration with several seeds
and averages their actions (:mod:`agents.averaged`).

Observations are normalised by a running mean and variance (``VecNormalize``, rewards left as
they are); the held-out evaluation runs the current policy with frozen statistics on fixed road
seeds (:func:`halfcar_gym.evaluation.evaluate`), so the curve is comparable across runs.
"""

from __future__ import annotations

import csv
import json
import os
import time
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

ALGOS = ("sac", "td3", "ppo", "cma-es", "schedule", "average")
CONFIG_DIR = Path(__file__).resolve().parent / "configs"


def load_config(config: str | os.PathLike | dict) -> dict[str, Any]:
    """A configuration from a dict, a JSON path, or the name of a shipped config."""
    if isinstance(config, dict):
        cfg = dict(config)
    else:
        path = Path(config)
        if path.suffix != ".json":          # a shipped config's name (which may hold dots)
            path = CONFIG_DIR / f"{config}.json"
        if not path.exists():
            names = sorted(p.stem for p in CONFIG_DIR.glob("*.json"))
            raise ValueError(f"config {config!r} not found; shipped configs: {names}")
        cfg = json.loads(path.read_text())
    if cfg.get("algo") not in ALGOS:
        raise ValueError(f"config 'algo' must be one of {ALGOS}, got {cfg.get('algo')!r}")
    if cfg["algo"] == "average":
        from .averaged import average_config
        cfg = average_config(cfg)
    return cfg


def _algo_class(name: str):
    try:
        from stable_baselines3 import PPO, SAC, TD3
    except ImportError as exc:          # pragma: no cover - depends on the installation
        from gymnasium.error import DependencyNotInstalled
        raise DependencyNotInstalled('learned agents need the [rl] extra: pip install "halfcar-gym[rl]"') from exc
    return {"sac": SAC, "td3": TD3, "ppo": PPO}[name]


def _write_atomic(path: Path, data: str | bytes) -> None:
    """Write through a temporary file and a rename, so that ``path`` is never half written."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_bytes(data.encode() if isinstance(data, str) else data)
    os.replace(tmp, path)


def save_normalization(venv, path: Path) -> None:
    """Observation statistics of a VecNormalize as JSON (written atomically)."""
    rms = venv.obs_rms
    _write_atomic(path, json.dumps({"mean": rms.mean.tolist(), "var": rms.var.tolist(),
                                    "count": float(rms.count), "clip_obs": float(venv.clip_obs),
                                    "epsilon": float(venv.epsilon)}))


@dataclass(frozen=True)
class TrainResult:
    """Where the policy was written, how long training took [s], and the held-out curve."""

    out: Path
    timesteps: int
    wall_time: float
    curve: list[dict[str, float]]


def residual_spec(cfg: dict[str, Any]):
    """The configuration's residual reference policy (:mod:`agents.residual`), or None."""
    if not cfg.get("residual"):
        return None
    from .residual import ResidualSpec
    return ResidualSpec(cfg["residual"], cfg["env_id"], cfg.get("env_kwargs", {}))


def feature_map(cfg: dict[str, Any]):
    """The configuration's observation feature map (:mod:`agents.features`), or None."""
    if cfg.get("features") is None:
        return None
    from .features import FeatureMap
    return FeatureMap(cfg["env_id"], cfg.get("env_kwargs", {}), cfg["features"])


def _privileged(cfg: dict[str, Any]) -> bool:
    flag = cfg.get("privileged_critic", False)
    if not isinstance(flag, bool):
        raise ValueError(f"config 'privileged_critic' must be true or false, got {flag!r}")
    if flag and cfg["algo"] != "sac":
        raise ValueError(f"config 'privileged_critic' is implemented for algo 'sac', not {cfg['algo']!r}")
    return flag


def _make_venv(cfg: dict[str, Any], seed: int):
    from stable_baselines3.common.vec_env import VecNormalize

    from halfcar_gym.envs.sb3 import make_sb3_vec_env

    privileged = _privileged(cfg)
    venv = make_sb3_vec_env(cfg["env_id"], num_envs=int(cfg.get("n_envs", 1)), seed=seed,
                            terminal_state=privileged, **cfg.get("env_kwargs", {}))
    spec = residual_spec(cfg)
    if spec is not None:
        from .residual import ResidualVecEnv
        venv = ResidualVecEnv(venv, spec)
    fmap = feature_map(cfg)
    if fmap is not None:
        from .features import FeatureObservation
        venv = FeatureObservation(venv, fmap)
    if privileged:
        from .privileged import PrivilegedObservation
        venv = PrivilegedObservation(venv)
    shaping = cfg.get("shaping")
    if shaping:
        if shaping != "lq":
            raise ValueError(f"config 'shaping' must be 'lq' or absent, got {shaping!r}")
        from .shaping import LQPotentialShaping
        period = float(cfg.get("env_kwargs", {}).get("control_period", 0.005))
        venv = LQPotentialShaping(venv, cfg["hyperparams"].get("gamma", 0.99),
                                  period * (spec.repeat if spec is not None else 1))
    scale = cfg.get("reward_scale")
    if scale:
        if scale != "soft-J":
            raise ValueError(f"config 'reward_scale' must be 'soft-J' or absent, got {scale!r}")
        from .speed_scale import SpeedScaledReward
        venv = SpeedScaledReward(venv)
    return VecNormalize(venv, norm_obs=True, norm_reward=bool(cfg.get("normalize_reward", False)),
                        clip_obs=10.0, gamma=cfg["hyperparams"].get("gamma", 0.99))


def held_out_J(model, venv_norm, cfg: dict[str, Any], residual=None, features=None) -> float:
    """Mean over the evaluation speeds of J on the held-out roads, statistics frozen."""
    from . import LearnedPolicy

    policy = LearnedPolicy(model, venv_norm.obs_rms.mean, venv_norm.obs_rms.var, venv_norm.clip_obs,
                           venv_norm.epsilon, residual=residual, features=features)
    return held_out_J_of(policy, cfg)


def held_out_J_of(policy, cfg: dict[str, Any]) -> float:
    """Mean over ``cfg["eval"]["speeds"]`` of ``policy``'s J on the held-out roads."""
    from halfcar_gym.evaluation.evaluate import evaluate

    ev = cfg["eval"]
    js = [evaluate(policy, v, env_id=cfg["env_id"], env_kwargs=cfg.get("env_kwargs", {}),
                   realizations=int(ev["realizations"]), duration=float(ev["duration"]),
                   transient=float(ev["transient"]), seed=int(ev["seed"]), speed_index=i).J
          for i, v in enumerate(ev["speeds"])]
    return float(np.mean(js))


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


def actor_schedule(cfg: dict[str, Any], delay: int):
    """``learns(n)``: whether the actor learns at time step n, or None if it always does.

    It is fixed for the first ``delay`` steps; with ``"actor_phases": {"actor": A, "critic": C}``
    it then learns for A steps and stays fixed for C steps, in turn."""
    phases = cfg.get("actor_phases")
    if phases is None:
        return (lambda n: n >= delay) if delay else None
    a, c = (phases.get(k) if isinstance(phases, dict) else None for k in ("actor", "critic"))
    if not all(isinstance(x, int) and x > 0 for x in (a, c)):
        raise ValueError(f"config 'actor_phases' must be {{'actor': A, 'critic': C}} with positive "
                         f"integer steps, got {phases!r}")
    return lambda n: n >= delay and (n - delay) % (a + c) < a


#: activation functions a JSON config may name in ``policy_kwargs["activation_fn"]``
ACTIVATIONS = ("ReLU", "Tanh", "ELU", "SiLU")


def _policy_kwargs(cfg: dict[str, Any]) -> dict[str, Any]:
    """``cfg["policy_kwargs"]`` with the activation's name replaced by its torch class.

    With ReLU a critic is piecewise linear in the action (its action gradient piecewise
    constant); with SiLU or Tanh it is smooth.
    """
    import torch
    kwargs = dict(cfg.get("policy_kwargs") or {})
    name = kwargs.get("activation_fn")
    if name is not None:
        if name not in ACTIVATIONS:
            raise ValueError(f"config 'policy_kwargs.activation_fn' must be one of {ACTIVATIONS}, got {name!r}")
        kwargs["activation_fn"] = getattr(torch.nn, name)
    return kwargs


def _zero_last_layer(model) -> None:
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


def _set_initial_log_std(model, cfg: dict[str, Any]) -> None:
    """SAC's exploration starts at std = exp(initial_log_std) (pre-tanh) in every state.

    stable-baselines3's ``policy_kwargs["log_std_init"]`` acts only with gSDE; without it the
    log-std is a linear layer of the features whose random initialisation gives std ~ 1, so a
    residual agent would explore over the whole action range around its reference.
    """
    import torch
    value = float(cfg["initial_log_std"])
    layer = getattr(getattr(model, "actor", None), "log_std", None)
    if cfg["algo"] != "sac" or not isinstance(layer, torch.nn.Linear):
        raise ValueError(f"config 'initial_log_std' needs algo 'sac' without gSDE, got {cfg['algo']!r}")
    if not -20.0 <= value <= 2.0:               # SB3 clips log-std to [-20, 2]
        raise ValueError(f"config 'initial_log_std' must be in [-20, 2], got {value}")
    with torch.no_grad():
        layer.weight.zero_()
        layer.bias.fill_(value)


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


def train(config, out: str | os.PathLike, *, timesteps: int | None = None, resume: bool = False,
          progress: bool = True, seed: int | None = None) -> TrainResult:
    """Train per ``config`` into ``out``; ``resume`` continues from the newest checkpoint.

    ``timesteps`` overrides the config's budget (generations for ``cma-es``).  Interrupted by
    SIGINT or SIGTERM, it raises :class:`halfcar_gym.support.interrupt.Interrupted` with :func:`resume_hint`."""
    from halfcar_gym.support.interrupt import on_interrupt

    with on_interrupt(lambda: resume_hint(out)):
        return _train(config, out, timesteps=timesteps, resume=resume, progress=progress, seed=seed)


def _train(config, out: str | os.PathLike, *, timesteps: int | None, resume: bool, progress: bool,
           seed: int | None) -> TrainResult:
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    from halfcar_gym.support.interrupt import deferred

    cfg = load_config(config)
    if cfg["algo"] == "cma-es":
        from .structured import search
        return search(cfg, out, generations=timesteps, resume=resume, progress=progress, seed=seed)
    if cfg["algo"] == "schedule":
        from .scheduled import train_schedule
        return train_schedule(cfg, out, timesteps=timesteps, resume=resume, progress=progress, seed=seed)
    if cfg["algo"] == "average":
        from .averaged import train_average
        return train_average(cfg, out, timesteps=timesteps, resume=resume, progress=progress, seed=seed)
    seed = int(cfg.get("seed", 0) if seed is None else seed)
    cfg = dict(cfg, seed=seed)                  # the saved config names the seed it was trained with
    total = int(cfg["timesteps"] if timesteps is None else timesteps)
    if total < 1:
        raise ValueError(f"timesteps must be a positive integer, got {total}")
    out = Path(out)
    if cfg.get("residual") and not cfg["residual"].get("law"):
        from .residual import base_law
        saved = json.loads((out / "config.json").read_text()) if resume and (out / "config.json").exists() else {}
        law = saved.get("residual", {}).get("law") or base_law(str(cfg["residual"].get("base", "")))
        if law is not None:                    # keep the structured base the agent learns on
            cfg = dict(cfg, residual=dict(cfg["residual"], law=law))
    ckpt = out / "checkpoints"
    ckpt.mkdir(parents=True, exist_ok=True)
    _write_atomic(out / "config.json", json.dumps(cfg, indent=2))
    torch.set_num_threads(1)
    algo = _algo_class(cfg["algo"])
    venv = _make_venv(cfg, seed)
    curve_path = out / "learning_curve.csv"
    curve: list[dict[str, float]] = []
    state_path = ckpt / "state.json"
    if resume and state_path.exists():
        from stable_baselines3.common.vec_env import VecNormalize
        state = json.loads(state_path.read_text())
        venv = VecNormalize.load(str(ckpt / "vecnormalize.pkl"), venv.venv)
        model = algo.load(ckpt / "model.zip", env=venv, device="cpu")
        if (ckpt / "replay_buffer.pkl").exists() and hasattr(model, "load_replay_buffer"):
            model.load_replay_buffer(ckpt / "replay_buffer.pkl")
        if curve_path.exists():
            with curve_path.open() as f:
                curve = [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]
        wall0 = float(state["wall_time"])
    else:
        extra = {}
        if cfg.get("action_noise_std"):          # Gaussian exploration noise (TD3)
            from stable_baselines3.common.noise import NormalActionNoise
            extra["action_noise"] = NormalActionNoise(np.zeros(2), np.full(2, float(cfg["action_noise_std"])))
        policy, policy_kwargs = "MlpPolicy", _policy_kwargs(cfg)
        if _privileged(cfg):
            from .privileged import ObservationActorSACPolicy
            policy = ObservationActorSACPolicy
            policy_kwargs["actor_obs_dim"] = venv.actor_obs_dim       # found through the wrappers
        hyper = dict(cfg.get("hyperparams", {}))
        decay = cfg.get("lr_schedule", "constant")
        if decay not in ("constant", "linear"):
            raise ValueError(f"config 'lr_schedule' must be 'constant' or 'linear', got {decay!r}")
        if decay == "linear":                    # lr * progress_remaining: the learning rate ends at 0
            hyper["learning_rate"] = LinearDecay(float(hyper.get("learning_rate", 3e-4)))
        model = algo(policy, venv, seed=seed, device="cpu", verbose=0,
                     tensorboard_log=str(out / "tb"), policy_kwargs=policy_kwargs or None,
                     **hyper, **extra)
        if cfg.get("residual"):
            _zero_last_layer(model)              # r = 0: the policy starts as its reference
        if cfg.get("initial_log_std") is not None:
            _set_initial_log_std(model, cfg)
        wall0 = 0.0
    ev = cfg.get("eval", {})
    spec, fmap = residual_spec(cfg), feature_map(cfg)
    every = int(ev.get("every", 0))
    ck_every = int(cfg.get("checkpoint_every", 0))
    t_start = time.perf_counter()
    average = None
    if cfg.get("actor_average") is not None:
        if not hasattr(model, "actor"):
            raise ValueError(f"config 'actor_average' needs an off-policy actor (sac, td3), got {cfg['algo']!r}")
        average = ActorAverage(model.actor, float(cfg["actor_average"]),
                               ckpt / "actor_average.pt" if resume else None)

    def averaged():
        """The averaged actor in place (or nothing to do without ``actor_average``)."""
        return nullcontext() if average is None else average.applied()

    def checkpoint() -> None:
        with deferred():                       # a signal waits until the whole set is written
            if average is not None:
                average.save(ckpt / "actor_average.pt")
            model.save(ckpt / "model.tmp.zip")
            os.replace(ckpt / "model.tmp.zip", ckpt / "model.zip")
            venv.save(str(ckpt / "vecnormalize.pkl.tmp"))
            os.replace(ckpt / "vecnormalize.pkl.tmp", ckpt / "vecnormalize.pkl")
            if hasattr(model, "save_replay_buffer"):
                model.save_replay_buffer(ckpt / "replay_buffer.tmp.pkl")
                os.replace(ckpt / "replay_buffer.tmp.pkl", ckpt / "replay_buffer.pkl")
            _write_atomic(state_path, json.dumps({"timesteps": int(model.num_timesteps),
                                                  "wall_time": wall0 + time.perf_counter() - t_start}))

    keep_best = bool(cfg.get("keep_best", False))
    best_dir = out / "best"
    best = json.loads((best_dir / "best.json").read_text()) if resume and (best_dir / "best.json").exists() else None

    def record() -> None:
        nonlocal best
        with averaged():
            j = held_out_J(model, venv, cfg, spec, fmap)
            improved = keep_best and (best is None or j < best["J"])
            if improved:
                best_dir.mkdir(exist_ok=True)
                model.save(best_dir / "model.tmp.zip")
                os.replace(best_dir / "model.tmp.zip", best_dir / "model.zip")
        if improved:
            save_normalization(venv, best_dir / "normalization.json")
            best = {"timesteps": int(model.num_timesteps), "J": j}
            _write_atomic(best_dir / "best.json", json.dumps(best))
        curve.append({"timesteps": float(model.num_timesteps),
                      "wall_time": wall0 + time.perf_counter() - t_start, "J": j})
        if getattr(model, "_logger", None) is not None:      # set once learning has started
            model.logger.record("eval/held_out_J", j)
        lines = ["timesteps,wall_time,J"] + [f"{int(c['timesteps'])},{c['wall_time']:.1f},{c['J']:.6g}"
                                              for c in curve]
        _write_atomic(curve_path, "\n".join(lines) + "\n")

    delay = int(cfg.get("actor_delay", 0))
    if delay < 0 or ((delay or cfg.get("actor_phases")) and not hasattr(model, "actor")):
        raise ValueError(f"config 'actor_delay' must be >= 0 steps and 'actor_phases' absent unless "
                         f"the actor is off-policy (sac, td3), got {delay} for {cfg['algo']!r}")

    learns = actor_schedule(cfg, delay)

    def freeze_actor(frozen: bool) -> None:
        for p in model.actor.parameters():
            p.requires_grad_(not frozen)

    class Periodic(BaseCallback):
        def _on_training_start(self) -> None:
            if learns is not None:
                freeze_actor(not learns(self.num_timesteps))

        def _on_step(self) -> bool:
            n, k = self.num_timesteps, self.training_env.num_envs
            if learns is not None and learns(n) != learns(n - k):
                freeze_actor(not learns(n))    # the critic has learnt the current policy's values
            if average is not None:
                average.update()
            if every and n // every != (n - k) // every:
                record()
            if ck_every and n // ck_every != (n - k) // ck_every:
                checkpoint()
            return True

    if every and not curve:
        record()                               # the untrained policy: the curve's first point
    remaining = max(total - int(model.num_timesteps), 0)
    if remaining:
        model.learn(remaining, callback=Periodic(), progress_bar=progress,
                    reset_num_timesteps=not resume, tb_log_name=cfg.get("name", cfg["algo"]))
        if average is not None:
            average.update()                   # the callback ran before the last gradient step
    if every and (not curve or curve[-1]["timesteps"] < model.num_timesteps):
        record()
    checkpoint()
    if keep_best and best is not None:
        for name in ("model.zip", "normalization.json"):
            _write_atomic(out / name, (best_dir / name).read_bytes())
    else:
        with averaged():
            model.save(out / "model.zip")
        save_normalization(venv, out / "normalization.json")
    wall = wall0 + time.perf_counter() - t_start
    venv.close()
    return TrainResult(out=out, timesteps=int(model.num_timesteps), wall_time=wall, curve=curve)


def relative_curve(folder: str | os.PathLike, reference: str = "skyhook-continuous"):
    """Wall time [min], held-out J / the reference policy's J, and the last time step of a run.

    Runs evaluate on different road sets (``eval`` in their config.json), so their J are put on
    one scale by the J of a baseline policy (``baselines.available()``) in each run's environment
    on its held-out roads."""
    import gymnasium as gym

    from halfcar_gym import baselines

    folder = Path(folder)
    cfg = json.loads((folder / "config.json").read_text())
    with (folder / "learning_curve.csv").open() as f:
        rows = list(csv.DictReader(f))
    env = gym.make(cfg["env_id"], **cfg.get("env_kwargs", {}))
    try:
        ref = held_out_J_of(baselines.make(reference, env), cfg)      # in the run's env, on its roads
    finally:
        env.close()
    return ([float(r["wall_time"]) / 60.0 for r in rows], [float(r["J"]) / ref for r in rows],
            float(rows[-1]["timesteps"]))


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
