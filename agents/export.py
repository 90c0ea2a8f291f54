"""A learned policy as one ONNX graph: the environment's observation in, its action out.

:func:`export_onnx` writes the whole decision of a network policy (the observation
normalisation, the network, the deterministic action; for an average of seeds the mean of the
members' actions, for a speed schedule the member of the car's speed band) as an ONNX model
with one input ``observation`` (N, d) float32 and one output ``action`` (N, 2) float32 in
[-1, 1], the environment's normalised action.  The model's metadata hold the environment id and
options, the observation's entries in order and the policy's name, so that a controller board or
another language reads the observation layout from the file itself.

Loading an ONNX file runs no Python code: it is the safe way to share a policy.  A
stable-baselines3 ``model.zip`` (a training folder given as ``--policies PATH``) is unpickled
when it is loaded and can run any code: load only folders you trust.

Policies that keep state between steps (a residual with held corrections, the imitated
students' damper observer and observation history) or read features computed outside the
network are refused with a ValueError naming the reason.  Needs the ``[rl]`` extra (torch) and
``onnx``; ``onnxruntime`` runs the file.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

__all__ = ["export_onnx", "metadata_of"]

#: the ONNX opset written (onnxruntime >= 1.18 runs it)
OPSET = 17


def _refuse(policy, why: str):
    raise ValueError(f"policy {getattr(policy, 'name', policy)!r} cannot be exported to ONNX: {why}")


def _module(policy):
    """A torch module computing ``policy``'s deterministic action from a batch of observations."""
    import torch

    from .averaged import AveragedPolicy
    from .policy import LearnedPolicy
    from .scheduled import ScheduledPolicy

    if isinstance(policy, ScheduledPolicy):
        if not policy.by_rows:
            _refuse(policy, "a member keeps state across the batch")
        return _Schedule([_module(m) for m in policy.members], policy._bounds, policy._speed)
    if isinstance(policy, AveragedPolicy):
        if policy.residual is not None:
            _refuse(policy, "a residual keeps corrections between steps")
        return _Average([_module(m) for m in policy.members])
    if isinstance(policy, LearnedPolicy):
        if policy.residual is not None:
            _refuse(policy, "a residual keeps corrections between steps and adds a reference policy's action")
        if policy.features is not None:
            _refuse(policy, "its features are computed outside the network")
        return _Network(policy)
    _refuse(policy, f"a {type(policy).__name__} is not a network on the observation (the imitated students "
                    "keep a damper observer and an observation history between steps; the searched laws "
                    "are not networks)")
    return torch.nn.Identity()          # not reached


def _network_class():
    import torch

    class Network(torch.nn.Module):
        """Normalisation (clip((obs - mean) / sqrt(var + eps))), then the actor's deterministic action."""

        def __init__(self, policy):
            super().__init__()
            from stable_baselines3 import PPO, SAC, TD3

            model = policy.model
            if not isinstance(model, (SAC, TD3, PPO)):
                _refuse(policy, f"{type(model).__name__} networks are not supported (SAC, TD3, PPO are)")
            self.kind = type(model).__name__
            self.policy = model.policy.to("cpu").eval()
            d = len(policy._mean)
            self.register_buffer("mean", torch.as_tensor(policy._mean, dtype=torch.float32))
            self.register_buffer("scale", torch.as_tensor(policy._scale, dtype=torch.float32))
            self.clip = float(policy._clip)
            self.size = d

        def forward(self, obs):
            n = obs.shape[1]
            z = torch.clamp((obs - self.mean[:n]) * self.scale[:n], -self.clip, self.clip)
            if n < self.size:                # privileged entries only the critic read: zeros
                z = torch.cat([z, torch.zeros(obs.shape[0], self.size - n, dtype=z.dtype)], dim=1)
            if self.kind == "SAC":
                return self.policy.actor(z, deterministic=True)
            if self.kind == "TD3":
                return self.policy.actor(z)
            return torch.clamp(self.policy.get_distribution(z).mode(), -1.0, 1.0)   # PPO: the mean, clipped

    return Network


def _Network(policy):
    return _network_class()(policy)


def _Average(members):
    import torch

    class Average(torch.nn.Module):
        def __init__(self, members):
            super().__init__()
            self.members = torch.nn.ModuleList(members)

        def forward(self, obs):
            return torch.stack([m(obs) for m in self.members]).mean(dim=0)

    return Average(members)


def _Schedule(members, bounds, speed_column: int):
    import torch

    class Schedule(torch.nn.Module):
        """The member of each car's speed band (a speed on a boundary belongs to the lower band)."""

        def __init__(self, members, bounds, speed_column):
            super().__init__()
            self.members = torch.nn.ModuleList(members)
            self.register_buffer("bounds", torch.as_tensor(np.asarray(bounds, dtype=np.float32)))
            self.column = int(speed_column)

        def forward(self, obs):
            v = obs[:, self.column:self.column + 1]
            out = self.members[-1](obs)
            for k in range(len(self.members) - 2, -1, -1):
                out = torch.where(v <= self.bounds[k], self.members[k](obs), out)
            return out

    return Schedule(members, bounds, speed_column)


def metadata_of(policy) -> dict[str, str]:
    """The metadata written into the ONNX file: policy name, env id and options, the observation's
    entries in order (key and unit)."""
    from halfcar_gym.envs.config import env_config
    from halfcar_gym.envs.observation import observation_entries

    env = policy.make_env()
    try:
        entries = [f"{e.key} [{e.unit}]" for e in observation_entries(env_config(env))]
    finally:
        env.close()
    return {"policy": str(policy.name), "env_id": policy.env_id, "env_kwargs": json.dumps(policy.env_kwargs),
            "observation": json.dumps(entries), "action": "normalised currents or forces in [-1, 1] (front, rear)"}


def export_onnx(policy, path: str | os.PathLike) -> Path:
    """Write ``policy`` (a loaded learned policy, :func:`agents.load`) to the ONNX file ``path``
    (written atomically, its folder made if missing); ValueError for a policy that cannot be one
    graph (module docstring), before anything is written."""
    import io
    import warnings

    import onnx
    import torch

    from halfcar_gym.support.files import write_atomic

    module = _module(policy).eval()
    meta = metadata_of(policy)
    d = len(json.loads(meta["observation"]))
    buf = io.BytesIO()
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore", torch.jit.TracerWarning)     # the observation's width is fixed
        torch.onnx.export(module, (torch.zeros(1, d),), buf, input_names=["observation"], output_names=["action"],
                          dynamic_axes={"observation": {0: "batch"}, "action": {0: "batch"}}, opset_version=OPSET,
                          dynamo=False)
    model = onnx.load_from_string(buf.getvalue())
    for key, value in meta.items():
        model.metadata_props.add(key=key, value=value)
    onnx.checker.check_model(model)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, model.SerializeToString())
    return path
