"""The training configuration: one typed, validated dataclass read from the JSON files.

A configuration (``agents/configs/<name>.json``, or any JSON file or dict) names the algorithm
and its environment, the budget, the seed, network and algorithm hyper-parameters, the held-out
evaluation and the checkpoint period, and the optional training aids (see the fields of
:class:`TrainingConfig`).  :meth:`TrainingConfig.from_dict` rejects an unknown key, a value of
the wrong type and a key that does not apply to the algorithm with a ValueError naming the key and
what it allows.  Three algorithms compose others:

* ``"algo": "average"``: ``"member"`` (a configuration name, path or object) trained with every
  seed of ``"seeds"``, the agents' actions averaged (:mod:`agents.averaged`);
* ``"algo": "schedule"``: ``"member"`` trained on every speed band of ``"bands"`` (each
  ``{"speed_range": [lo, hi], "eval_speeds": [...]}`` [m/s], meeting without gap or overlap), the
  car's speed choosing the agent (:mod:`agents.scheduled`); with ``"seeds"`` every band is an
  average over those seeds.  The band's member is named ``<member name>-<lo>-<hi>``
  (``-average`` appended for an average).
"""

from __future__ import annotations

import dataclasses
import json
import os
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Union

__all__ = ["ALGOS", "SB3_ALGOS", "ACTIVATIONS", "CONFIG_DIR", "EXPERIMENT_CONFIG_DIR", "Band", "EvalConfig",
           "ImitationSpec", "FinetuneSpec", "FORCE_TEACHERS",
           "TrainingConfig", "load_config", "config_path", "training_config"]

SB3_ALGOS = ("sac", "td3", "ppo")
ALGOS = (*SB3_ALGOS, "cma-es", "imitation", "schedule", "average")
CONFIG_DIR = Path(__file__).resolve().parent / "configs"
#: the configurations of experiments whose policies are not shipped (a source checkout only)
EXPERIMENT_CONFIG_DIR = Path(__file__).resolve().parent.parent / "experiments" / "configs"
#: activation functions a JSON config may name in ``policy_kwargs["activation_fn"]``
ACTIVATIONS = ("ReLU", "Tanh", "ELU", "SiLU")


def _type_name(tp) -> str:
    if typing.get_origin(tp) is Literal:
        return " or ".join(repr(a) for a in typing.get_args(tp))
    if typing.get_origin(tp) in (Union, types.UnionType):
        return " or ".join("null" if a is type(None) else _type_name(a) for a in typing.get_args(tp))
    if typing.get_origin(tp) is list:
        return f"a list of {_type_name(typing.get_args(tp)[0])}"
    if dataclasses.is_dataclass(tp):
        return f"an object with keys {[f.name for f in dataclasses.fields(tp)]}"
    return {int: "an integer", float: "a number", bool: "true or false", str: "a string",
            dict: "an object"}.get(tp, getattr(tp, "__name__", str(tp)))


def _conforms(value, tp) -> bool:
    origin = typing.get_origin(tp)
    if origin is Literal:
        return value in typing.get_args(tp)
    if origin in (Union, types.UnionType):
        return any(_conforms(value, a) for a in typing.get_args(tp))
    if origin is list:
        return isinstance(value, list) and all(_conforms(v, typing.get_args(tp)[0]) for v in value)
    if tp is type(None):
        return value is None
    if tp is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if tp is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if dataclasses.is_dataclass(tp):
        return isinstance(value, (dict, tp))
    return isinstance(value, tp)


def _build(cls, data: dict[str, Any], where: str):
    """``cls(**data)`` with every key known and every value of its field's type (ValueError)."""
    if not isinstance(data, dict):
        raise ValueError(f"{where} must be a JSON object, got {data!r}")
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise ValueError(f"{where}: unknown key {unknown[0]!r}; allowed keys: {names}")
    values = {}
    for key, value in data.items():
        tp = hints[key]
        if not _conforms(value, tp):
            raise ValueError(f"{where} {key!r} must be {_type_name(tp)}, got {value!r}")
        values[key] = _nested(value, tp, f"{where} {key!r}:")
    return cls(**values)


def _nested(value, tp, where: str):
    """``value`` with the JSON objects that stand for a dataclass of ``tp`` built into it."""
    if isinstance(value, dict) and dataclasses.is_dataclass(tp):
        return _build(tp, value, where)
    if isinstance(value, list) and typing.get_origin(tp) is list:
        return [_nested(v, typing.get_args(tp)[0], where) for v in value]
    if typing.get_origin(tp) in (Union, types.UnionType):
        for arg in typing.get_args(tp):
            if _conforms(value, arg):
                return _nested(value, arg, where)
    return value


@dataclass(frozen=True)
class EvalConfig:
    """The held-out evaluation: J (Eq. 26) averaged over ``speeds`` [m/s] on ``realizations``
    fixed roads per speed (road seed ``seed``), records of ``duration`` [s] after ``transient``
    [s], every ``every`` training steps (0: never)."""

    speeds: list[float] = field(default_factory=list)
    realizations: int = 0
    duration: float = 0.0
    transient: float = 0.0
    seed: int = 0
    every: int = 0

    def __post_init__(self):
        if self.every < 0:
            raise ValueError(f"config 'eval' 'every' must be >= 0 steps, got {self.every}")
        if self.every and not (self.speeds and self.realizations >= 1 and self.duration > 0 and self.transient >= 0):
            raise ValueError("config 'eval' with 'every' > 0 needs 'speeds' (non-empty, m/s), 'realizations' >= 1, "
                             f"'duration' > 0 s and 'transient' >= 0 s, got {dataclasses.asdict(self)}")


@dataclass(frozen=True)
class Band:
    """One speed band of a schedule: the member's ``speed_range`` [m/s] and the speeds [m/s] of its
    held-out evaluation (default: the member's)."""

    speed_range: list[float]
    eval_speeds: list[float] | None = None

    def __post_init__(self):
        if len(self.speed_range) != 2 or not self.speed_range[1] > self.speed_range[0]:
            raise ValueError(f"schedule band 'speed_range' must be [low, high] with low < high [m/s], "
                             f"got {self.speed_range}")


#: teachers whose force demand can be an imitation's label (``"labels": "force"``)
FORCE_TEACHERS = ("mpc-preview", "mpc")


@dataclass(frozen=True)
class FinetuneSpec:
    """CMA-ES on an imitated network's output layer for J itself (:mod:`agents.imitation`):
    ``generations`` of ``popsize`` candidates, each driving the same ``roads`` training roads at
    each of ``speeds`` [m/s] (default: the imitation's) for ``duration`` [s] after ``transient``
    [s]; the first step ``sigma0`` times the layer's rms weight."""

    generations: int = 0
    popsize: int = 16
    roads: int = 6
    speeds: list[float] | None = None
    duration: float = 8.0
    transient: float = 2.0
    sigma0: float = 0.1

    def __post_init__(self):
        if self.generations < 0 or self.popsize < 2 or self.roads < 1:
            raise ValueError(f"config 'imitation' 'finetune': 'generations' >= 0, 'popsize' >= 2 and 'roads' >= 1 "
                             f"are needed, got {self.generations}, {self.popsize} and {self.roads}")
        if not (self.duration > 0 and self.transient >= 0 and self.sigma0 > 0):
            raise ValueError(f"config 'imitation' 'finetune': 'duration' > 0 s, 'transient' >= 0 s and 'sigma0' > 0 "
                             f"are needed, got {self.duration}, {self.transient} and {self.sigma0}")
        if self.speeds is not None and not (self.speeds and all(v > 0 for v in self.speeds)):
            raise ValueError(f"config 'imitation' 'finetune' 'speeds' must be speeds > 0 [m/s], got {self.speeds}")


@dataclass(frozen=True)
class ImitationSpec:
    """An imitation (:mod:`agents.imitation`): the registry policy ``teacher``, the ``labels``
    ("current" or "force"), ``rounds`` DAgger rounds after the teacher's own drives, each round
    ``roads`` training roads of ``duration`` [s] at every one of ``speeds`` [m/s]; the MLP's
    ``hidden`` layer widths, trained ``epochs`` passes per round by Adam (``learning_rate``,
    ``batch_size``), reading ``history`` previous observations; then, with ``finetune``
    (:class:`FinetuneSpec`), CMA-ES on the output layer."""

    teacher: str = "mpc-preview"
    labels: Literal["current", "force"] = "force"
    rounds: int = 3
    speeds: list[float] = field(default_factory=lambda: [5.0, 10.0, 15.0, 20.0, 24.0])
    roads: int = 8
    duration: float = 12.0
    hidden: list[int] = field(default_factory=lambda: [128, 128])
    epochs: int = 20
    batch_size: int = 512
    learning_rate: float = 1e-3
    history: int = 1
    finetune: FinetuneSpec | None = None

    def __post_init__(self):
        from halfcar_gym.registry import names

        def need(ok: bool, text: str) -> None:
            if not ok:
                raise ValueError(f"config 'imitation' {text}")

        need(self.teacher in names(), f"'teacher' must be a registry policy, one of {names()}, got {self.teacher!r}")
        need(self.labels == "current" or self.teacher in FORCE_TEACHERS,
             f"'labels' 'force' needs a teacher with a force demand {FORCE_TEACHERS}, got {self.teacher!r}")
        need(self.rounds >= 0, f"'rounds' must be an integer >= 0, got {self.rounds}")
        need(bool(self.speeds) and all(v > 0 for v in self.speeds),
             f"'speeds' must be a non-empty list of speeds > 0 [m/s], got {self.speeds}")
        need(self.roads >= 1, f"'roads' must be an integer >= 1, got {self.roads}")
        need(self.duration > 0, f"'duration' must be > 0 s, got {self.duration}")
        need(bool(self.hidden) and all(h >= 1 for h in self.hidden),
             f"'hidden' must be a non-empty list of layer widths >= 1, got {self.hidden}")
        need(self.epochs >= 1 and self.batch_size >= 1, f"'epochs' and 'batch_size' must be integers >= 1, "
                                                        f"got {self.epochs} and {self.batch_size}")
        need(self.learning_rate > 0, f"'learning_rate' must be > 0, got {self.learning_rate}")
        need(1 <= self.history <= 50, f"'history' must be an integer in [1, 50] (previous observations), "
                                      f"got {self.history}")


#: the keys that apply to some algorithms only (every other key applies to all)
_ONLY = {
    **{k: SB3_ALGOS for k in ("timesteps", "n_envs", "policy_kwargs", "hyperparams", "normalize_reward",
                              "checkpoint_every", "residual", "features", "shaping", "privileged_critic",
                              "actor_delay", "actor_phases", "reward_scale", "lr_schedule", "keep_best",
                              "actor_average", "initial_log_std", "action_noise_std")},
    "law": ("cma-es",), "search": ("cma-es",), "imitation": ("imitation",),
    "member": ("schedule", "average"), "seeds": ("schedule", "average"), "bands": ("schedule",),
    "members": ("schedule",),
}


@dataclass(frozen=True)
class TrainingConfig:
    """A training configuration (module docstring); every field is a JSON key of the same name.

    SB3 agents (``sac``, ``td3``, ``ppo``): ``timesteps`` (budget, steps of the SB3 env),
    ``n_envs`` (parallel cars), ``policy_kwargs`` (``activation_fn`` one of :data:`ACTIVATIONS`)
    and ``hyperparams`` (passed to the algorithm), ``normalize_reward``, ``checkpoint_every``
    [steps], ``residual`` (:mod:`agents.residual`), ``features`` (:mod:`agents.features`),
    ``shaping`` (``"lq"``, :mod:`agents.shaping`), ``privileged_critic`` (SAC,
    :mod:`agents.privileged`), ``reward_scale`` (``"soft-J"``, :mod:`agents.speed_scale`),
    ``actor_delay`` [steps] and ``actor_phases`` (``{"actor": A, "critic": C}``: the actor learns
    A steps, then stays fixed C steps, in turn), ``lr_schedule`` (``"linear"``: down to 0 at the
    budget), ``keep_best`` (write the policy of the lowest held-out J), ``actor_average`` (Polyak
    rate tau of the written actor), ``initial_log_std`` (SAC's initial exploration, pre-tanh),
    ``action_noise_std`` (TD3).  CMA-ES: ``law`` and ``search`` (:mod:`agents.structured`, the
    budget in generations).  Imitation: ``imitation`` (:class:`ImitationSpec`,
    :mod:`agents.imitation`).  Schedules and averages: ``member``, ``seeds`` and ``bands`` (or, for a
    schedule, ``members``: configurations that differ only in their speed range).
    """

    algo: Literal["sac", "td3", "ppo", "cma-es", "imitation", "schedule", "average"]
    name: str = ""
    description: str = ""
    env_id: str = ""
    env_kwargs: dict = field(default_factory=dict)
    seed: int = 0
    eval: EvalConfig = field(default_factory=EvalConfig)
    timesteps: int | None = None
    n_envs: int = 1
    policy_kwargs: dict = field(default_factory=dict)
    hyperparams: dict = field(default_factory=dict)
    normalize_reward: bool = False
    checkpoint_every: int = 0
    residual: dict | None = None
    features: dict | None = None
    shaping: Literal["lq"] | None = None
    privileged_critic: bool = False
    actor_delay: int = 0
    actor_phases: dict | None = None
    reward_scale: Literal["soft-J"] | None = None
    lr_schedule: Literal["constant", "linear"] = "constant"
    keep_best: bool = False
    actor_average: float | None = None
    initial_log_std: float | None = None
    action_noise_std: float | None = None
    law: dict = field(default_factory=dict)
    search: dict | None = None
    imitation: ImitationSpec | None = None
    member: str | dict | None = None
    seeds: list[int] | None = None
    bands: list[Band] | None = None
    members: list[str | dict] | None = None

    # -- reading and writing -------------------------------------------------------------------

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "") -> TrainingConfig:
        """The validated configuration of a JSON object (``source`` names it in errors)."""
        where = f"config {source!r}" if source else "config"
        if not isinstance(data, dict):
            raise ValueError(f"{where} must be a JSON object, got {type(data).__name__}")
        if data.get("algo") not in ALGOS:
            raise ValueError(f"{where} 'algo' must be one of {ALGOS}, got {data.get('algo')!r}")
        defaults = {f.name: f.default if f.default is not dataclasses.MISSING else f.default_factory()
                    for f in dataclasses.fields(cls) if f.name != "algo"}
        for key in data:
            if key in _ONLY and data[key] != defaults.get(key) and data["algo"] not in _ONLY[key]:
                raise ValueError(f"{where} {key!r} applies to algo {' or '.join(_ONLY[key])}, not {data['algo']!r}")
        cfg = _build(cls, data, where)
        cfg._validate(where)
        if cfg.algo in ("schedule", "average") and not cfg.env_id:       # the members' environment
            env_id, env_kwargs = cfg._member_env()
            cfg = dataclasses.replace(cfg, env_id=env_id, env_kwargs=env_kwargs)
        return cfg

    def to_dict(self) -> dict[str, Any]:
        """The JSON object (the keys of other algorithms and those left at None omitted);
        ``from_dict`` of it gives this config."""
        return {k: v for k, v in dataclasses.asdict(self).items()
                if v is not None and (k not in _ONLY or self.algo in _ONLY[k])}

    def replace(self, **changes) -> TrainingConfig:
        """This configuration with ``changes``, validated again."""
        return TrainingConfig.from_dict({**self.to_dict(), **changes}, self.name)

    # -- validation ----------------------------------------------------------------------------

    def _validate(self, where: str) -> None:
        def need(ok: bool, text: str) -> None:
            if not ok:
                raise ValueError(f"{where} {text}")

        need(self.seed >= 0, f"'seed' must be an integer >= 0, got {self.seed}")
        if self.algo == "imitation":
            need(isinstance(self.imitation, ImitationSpec), "'imitation' must be an object (teacher, labels, rounds, "
                                                           "speeds, roads, duration, ...)")
        if self.algo in SB3_ALGOS + ("cma-es", "imitation"):
            need(bool(self.env_id), "'env_id' must name a registered environment, e.g. 'halfcar_gym/HalfCarMR-v0'")
        if self.algo in SB3_ALGOS:
            need(self.timesteps is not None and self.timesteps >= 1,
                 f"'timesteps' must be an integer >= 1, got {self.timesteps!r}")
            need(self.n_envs >= 1, f"'n_envs' must be an integer >= 1, got {self.n_envs}")
            need(self.checkpoint_every >= 0, f"'checkpoint_every' must be >= 0 steps, got {self.checkpoint_every}")
            act = self.policy_kwargs.get("activation_fn")
            need(act is None or act in ACTIVATIONS,
                 f"'policy_kwargs.activation_fn' must be one of {ACTIVATIONS}, got {act!r}")
            need(not self.privileged_critic or self.algo == "sac",
                 f"'privileged_critic' is implemented for algo 'sac', not {self.algo!r}")
            off_policy = self.algo in ("sac", "td3")
            need(self.actor_delay >= 0, f"'actor_delay' must be >= 0 steps, got {self.actor_delay}")
            need(off_policy or not (self.actor_delay or self.actor_phases),
                 f"'actor_delay' and 'actor_phases' need an off-policy actor (sac, td3), got {self.algo!r}")
            if self.actor_phases is not None:
                a, c = (self.actor_phases.get(k) for k in ("actor", "critic"))
                need(set(self.actor_phases) == {"actor", "critic"}
                     and all(isinstance(x, int) and not isinstance(x, bool) and x > 0 for x in (a, c)),
                     f"'actor_phases' must be {{'actor': A, 'critic': C}} with positive integer steps, "
                     f"got {self.actor_phases!r}")
            if self.actor_average is not None:
                need(off_policy, f"'actor_average' needs an off-policy actor (sac, td3), got {self.algo!r}")
                need(0.0 < self.actor_average <= 1.0, f"'actor_average' must be in (0, 1], got {self.actor_average}")
            if self.initial_log_std is not None:
                need(self.algo == "sac", f"'initial_log_std' needs algo 'sac', got {self.algo!r}")
                need(-20.0 <= self.initial_log_std <= 2.0,          # SB3 clips log-std to [-20, 2]
                     f"'initial_log_std' must be in [-20, 2], got {self.initial_log_std}")
            need(self.action_noise_std is None or self.action_noise_std >= 0,
                 f"'action_noise_std' must be >= 0, got {self.action_noise_std}")
        if self.algo == "cma-es":
            need(isinstance(self.search, dict), "'search' must be an object (popsize, generations, realizations, "
                                                "duration, transient, seed, speeds)")
        if self.algo == "average" or (self.algo == "schedule" and self.members is None):
            need(isinstance(self.member, (str, dict)) and bool(self.member),
                 f"'member' must name a training configuration (name, JSON path or object), got {self.member!r}")
        if self.algo == "average" or self.seeds is not None:
            s = self.seeds
            need(isinstance(s, list) and bool(s) and len(set(s)) == len(s) and all(x >= 0 for x in s),
                 f"'seeds' must be a non-empty list of distinct integers >= 0, got {s!r}")
        if self.algo == "schedule" and self.members is not None:
            need(bool(self.members) and self.member is None and self.bands is None and self.seeds is None,
                 f"'members' must be a non-empty list of configurations, without 'member', 'bands' or 'seeds', "
                 f"got {self.members!r}")
        elif self.algo == "schedule":
            need(bool(self.bands), f"'bands' must be a non-empty list of speed bands, got {self.bands!r}")
            ranges = sorted(tuple(b.speed_range) for b in self.bands)
            for (_, hi), (lo, _) in zip(ranges, ranges[1:]):
                need(lo == hi, f"'bands' must meet without gap or overlap; one ends at {hi} m/s and the next "
                               f"starts at {lo} m/s")
        if self.member is not None:
            member = self.member_config()
            need(member.algo in SB3_ALGOS, f"'member' must be a stable-baselines3 training configuration "
                                           f"({', '.join(SB3_ALGOS)}), got algo {member.algo!r}")

    # -- composed configurations ---------------------------------------------------------------

    def member_config(self) -> TrainingConfig:
        """The configuration ``member`` names (schedules and averages)."""
        return training_config(self.member)

    def _member_env(self) -> tuple[str, dict]:
        if self.members is not None:
            configs = [training_config(m) for m in self.members]
            ranges = [c.env_kwargs.get("speed_range", [0.0, 0.0]) for c in configs]
        else:
            configs = [self.member_config()]
            ranges = [b.speed_range for b in self.bands] if self.algo == "schedule" else None
        kwargs = dict(configs[0].env_kwargs)
        if ranges is not None:
            kwargs["speed_range"] = [float(min(r[0] for r in ranges)), float(max(r[1] for r in ranges))]
        return configs[0].env_id, kwargs

    def band_members(self) -> list[tuple[str, TrainingConfig]]:
        """(folder name, configuration) of every band of a schedule, slowest first: the member with
        the band's speed range and evaluation speeds, an average of it over ``seeds`` if given."""
        member = self.member_config()
        out = []
        for band in sorted(self.bands, key=lambda b: b.speed_range[0]):
            lo, hi = (float(v) for v in band.speed_range)
            name = f"{member.name or member.algo}-{lo:g}-{hi:g}"
            ev = member.eval if band.eval_speeds is None else dataclasses.replace(
                member.eval, speeds=[float(v) for v in band.eval_speeds])
            one = dataclasses.replace(member, name=name, env_kwargs=dict(member.env_kwargs, speed_range=[lo, hi]),
                                      eval=ev)
            if self.seeds is not None:
                name = f"{name}-average"
                one = TrainingConfig.from_dict({"name": name, "algo": "average", "member": one.to_dict(),
                                                "seeds": list(self.seeds)}, name)
            out.append((name, one))
        return out

    def seed_members(self) -> list[tuple[str, TrainingConfig]]:
        """(folder name ``seed-<s>``, the member with seed s) of every seed of an average."""
        member = self.member_config()
        return [(f"seed-{s}", dataclasses.replace(member, seed=int(s))) for s in self.seeds]


def config_path(name: str | os.PathLike) -> Path:
    """The JSON file of a configuration's name (``agents/configs/``, then ``experiments/configs/``
    of a source checkout), or the path given (ValueError if none)."""
    path = Path(name)
    if path.suffix != ".json":          # a config's name (which may hold dots)
        path = next((d / f"{name}.json" for d in (CONFIG_DIR, EXPERIMENT_CONFIG_DIR) if (d / f"{name}.json").exists()),
                    CONFIG_DIR / f"{name}.json")
    if not path.exists():
        names = sorted(p.stem for p in CONFIG_DIR.glob("*.json"))
        raise ValueError(f"config {str(name)!r} not found; shipped configs: {names} (and in a source checkout "
                         f"those of experiments/configs/)")
    return path


def load_config(config: str | os.PathLike | dict) -> dict[str, Any]:
    """The JSON object of a configuration (a dict, a JSON path, or a shipped config's name),
    validated by :class:`TrainingConfig`; edit it and pass it to :func:`agents.trainers.train`."""
    if isinstance(config, TrainingConfig):
        return config.to_dict()
    data = dict(config) if isinstance(config, dict) else json.loads(config_path(config).read_text())
    TrainingConfig.from_dict(data, data.get("name", "") if isinstance(config, dict) else str(config))
    return data


def training_config(config: str | os.PathLike | dict | TrainingConfig) -> TrainingConfig:
    """The :class:`TrainingConfig` of a dict, a JSON path or a shipped config's name."""
    if isinstance(config, TrainingConfig):
        return config
    if isinstance(config, dict):
        return TrainingConfig.from_dict(config, config.get("name", ""))
    return TrainingConfig.from_dict(json.loads(config_path(config).read_text()), str(config))
