"""Load a policy folder: a stable-baselines3 model, a searched law, a speed schedule or an average.

Composed folders (``schedule.json``, ``average.json``) are loaded member by member here, so that
:mod:`agents.scheduled` and :mod:`agents.averaged` need not load policies themselves.  Every
policy returned knows the environment of its ``config.json`` (:class:`agents.policy.EnvBound`).
"""

from __future__ import annotations

import json
from pathlib import Path

from .common import algo_class, available, policy_folder
from .config import TrainingConfig
from .policy import LearnedPolicy

__all__ = ["load", "load_folder"]


def load(name: str):
    """A shipped policy by name (see :func:`agents.available`), or a training output folder."""
    folder = policy_folder(name)
    if folder is None:
        raise ValueError(f"no trained policy {name!r}; shipped: {available()}")
    return load_folder(folder)


def load_folder(folder: Path):
    """The policy in ``folder``, bound to the environment of its ``config.json``."""
    folder = Path(folder)
    cfg = json.loads((folder / "config.json").read_text())
    if (folder / "schedule.json").exists():
        policy = _load_schedule(folder, cfg)
    elif (folder / "average.json").exists():
        policy = _load_average(folder)
    elif (folder / "law.json").exists():
        from .structured import load_law
        policy = load_law(folder)
    elif (folder / "student.npz").exists():
        from .imitation import env_config_of, load_student
        policy = load_student(folder / "student.npz", env_config_of(cfg["env_id"], cfg.get("env_kwargs", {})),
                              name=folder.name)
    else:
        policy = _load_network(folder, TrainingConfig.from_dict(cfg, str(folder)))
    return policy.bind_env(cfg["env_id"], cfg.get("env_kwargs", {}))


def _load_network(folder: Path, cfg: TrainingConfig) -> LearnedPolicy:
    from .features import feature_map
    from .residual import residual_spec

    norm = json.loads((folder / "normalization.json").read_text())
    model = algo_class(cfg.algo).load(folder / "model.zip", device="cpu",
                                      custom_objects=renamed_objects(folder / "model.zip"))
    return LearnedPolicy(model, norm["mean"], norm["var"], norm["clip_obs"], norm["epsilon"],
                         name=folder.name, residual=residual_spec(cfg), features=feature_map(cfg))


#: the import names of ``halfcar_gym.agents`` and ``halfcar_gym.baselines`` before 0.2
_OLD_TOP_LEVEL = ("agents", "baselines")


def _pickled_globals(raw: bytes) -> set[tuple[str, str]]:
    """(module, name) of every global a pickle refers to (GLOBAL and STACK_GLOBAL opcodes)."""
    import pickletools

    found, strings = set(), []
    for op, arg, _ in pickletools.genops(raw):
        if op.name == "GLOBAL":
            mod, _, name = arg.partition(" ")
            found.add((mod, name))
        elif op.name == "STACK_GLOBAL" and len(strings) >= 2:
            found.add((strings[-2], strings[-1]))
        if isinstance(arg, str):
            strings.append(arg)
    return found


def renamed_objects(model_zip: Path) -> dict:
    """``custom_objects`` for stable-baselines3's ``load`` of a model saved when this package was
    imported as ``agents``: a class (the policy class) is taken from ``halfcar_gym.agents``
    under its new name; a function (the learning-rate schedule, needed only to train further)
    becomes a constant 0, so such a model acts but does not resume training.  Empty for a
    model saved under the current names."""
    import base64
    import importlib
    import zipfile

    with zipfile.ZipFile(model_zip) as z:
        data = json.loads(z.read("data"))
    out = {}
    for key, value in data.items():
        if not (isinstance(value, dict) and ":serialized:" in value):
            continue
        refs = _pickled_globals(base64.b64decode(value[":serialized:"]))
        old = [(m, n) for m, n in refs if m.split(".")[0] in _OLD_TOP_LEVEL]
        if not old:
            continue
        if key == "policy_class":
            (mod, name), = old
            out[key] = getattr(importlib.import_module(f"halfcar_gym.{mod}"), name)
        else:
            out[key] = 0.0 if key == "learning_rate" else (lambda _progress: 0.0)
    return out


def _load_average(folder: Path):
    from .averaged import AVERAGE_FILE, AveragedPolicy, check_members

    names = json.loads((folder / AVERAGE_FILE).read_text())["members"]
    check_members({n: json.loads((folder / n / "config.json").read_text()) for n in names})
    return AveragedPolicy([load_folder(folder / n) for n in names], name=folder.name)


def _load_schedule(folder: Path, cfg: dict):
    from .scheduled import SCHEDULE_FILE, ScheduledPolicy, speed_index

    spec = json.loads((folder / SCHEDULE_FILE).read_text())
    members = [load_folder(folder / m["folder"]) for m in spec["members"]]
    return ScheduledPolicy(members, [m["speed_range"][1] for m in spec["members"]],
                           speed_index(cfg["env_id"], cfg.get("env_kwargs", {})), name=folder.name)
