"""A learned policy as one ONNX graph: the environment's observation in, its action out.

:func:`export_onnx` writes the whole decision of a learned policy as an ONNX model with the input
``observation`` (N, d) float32 and the output ``action`` (N, 2) float32 in [-1, 1], the
environment's normalised action:

* a network (SAC, TD3, PPO): the observation normalisation, the network, the deterministic
  action; an average of seeds: the mean of the members' actions; a speed schedule: the member of
  the car's speed band;
* an imitated student (:mod:`agents.imitation`, current labels; ``learned-fast``): its damper
  observer, force bands and observation history, the float32 network and tanh, with the state
  as a second input ``state`` (N, S) float64 and output ``next_state``: feed ``next_state`` back
  at the next step and the metadata's ``initial_state`` at the start of an episode.  The damper
  model in the graph is :func:`halfcar_gym.physics.damper.mr_damper`'s own source, run on torch
  tensors while the graph is traced.

The model's metadata hold the environment id and options, the observation's entries in order
(key and unit) and the policy's name, so that a controller board or another language reads the
observation layout from the file itself.

Loading an ONNX file runs no Python code: it is the safe way to share a policy.  A
stable-baselines3 ``model.zip`` (a training folder given as ``--policies PATH``) is unpickled
when it is loaded and can run any code: load only folders you trust.

Refused with a ValueError naming the reason: residual agents (they hold a correction for several
steps and add a reference policy's action), networks on features computed outside them, students
with force labels (the inverse model's root search), and the searched laws.  Needs the ``[rl]``
extra (torch) and ``onnx``; ``onnxruntime`` runs the file.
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
    from .imitation import StudentPolicy
    from .policy import LearnedPolicy
    from .scheduled import ScheduledPolicy

    if isinstance(policy, ScheduledPolicy):
        if not policy.by_rows:
            _refuse(policy, "a member keeps state across the batch")
        if all(isinstance(m, StudentPolicy) for m in policy.members):
            for m in policy.members:
                _module(m)                   # refuses a member that cannot be exported
            return _student_class()(policy.members, policy._bounds, policy._speed)
        return _Schedule([_module(m) for m in policy.members], policy._bounds, policy._speed)
    if isinstance(policy, AveragedPolicy):
        if policy.residual is not None:
            _refuse(policy, "a residual keeps corrections between steps")
        return _Average([_module(m) for m in policy.members])
    if isinstance(policy, StudentPolicy):
        if policy.labels != "current":
            _refuse(policy, "a student with force labels needs the inverse damper model's root search in the "
                            "graph (not exported; students with current labels are)")
        return _student_class()([policy])
    if isinstance(policy, LearnedPolicy):
        if policy.residual is not None:
            _refuse(policy, "a residual keeps corrections between steps and adds a reference policy's action")
        if policy.features is not None:
            _refuse(policy, "its features are computed outside the network")
        return _Network(policy)
    _refuse(policy, f"a {type(policy).__name__} is not a network on the observation (the searched laws are "
                    "not networks)")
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


def _student_class():
    import torch

    from halfcar_gym.control.mpc import FORCE_SCALE
    from halfcar_gym.physics import damper

    from .imitation import CLIP, DAMPER_SUBSTEPS

    mr_damper, coefficients = damper.mr_damper.py_func, damper.coefficients.py_func    # the model's own source

    def stroke_force(e, de, y1, z, current, d):
        alpha, c1, c2, ic = coefficients(d, 0, current)
        return mr_damper(e, de, 0.0, 0.0, y1, z, d[0], d[1], alpha, c1, c2, ic, d[8], d[9], d[10], d[11], 0.0, 0.0)[0]

    def advance(y1, z, e0, de0, e1, de1, cur, d, dt, n_sub):
        """mpc.damper_advance for one damper: RK4 along the cubic Hermite stroke."""
        al, c1, c2, ic = coefficients(d, 0, cur)
        h = dt / n_sub
        for j in range(n_sub):
            y1k, zk = y1, z
            ry, rz = [], []
            for stage in range(4):
                if stage == 0:
                    tau, ys, zs = j / n_sub, y1k, zk
                elif stage < 3:
                    tau, ys, zs = (j + 0.5) / n_sub, y1k + 0.5 * h * ry[-1], zk + 0.5 * h * rz[-1]
                else:
                    tau, ys, zs = (j + 1.0) / n_sub, y1k + h * ry[-1], zk + h * rz[-1]
                t2 = tau * tau
                t3 = t2 * tau
                e = (2 * t3 - 3 * t2 + 1) * e0 + (t3 - 2 * t2 + tau) * dt * de0 + (-2 * t3 + 3 * t2) * e1 \
                    + (t3 - t2) * dt * de1
                de = ((6 * t2 - 6 * tau) * e0 + (3 * t2 - 4 * tau + 1) * dt * de0 + (-6 * t2 + 6 * tau) * e1
                      + (3 * t2 - 2 * tau) * dt * de1) / dt
                _, dy1, dz = mr_damper(e, de, 0.0, 0.0, ys, zs, d[0], d[1], al, c1, c2, ic, d[8], d[9], d[10], d[11],
                                       0.0, 0.0)
                ry.append(dy1)
                rz.append(dz)
            y1 = y1k + h / 6.0 * (ry[0] + 2.0 * (ry[1] + ry[2]) + ry[3])
            z = zk + h / 6.0 * (rz[0] + 2.0 * (rz[1] + rz[2]) + rz[3])
        return y1, z

    def band(e, de, y1, z, d):
        """mpc.force_band for one damper: the forces at 0 A, I_max and where dF/dI = 0 inside."""
        imax = d[damper.SIZE]
        f0, f1 = stroke_force(e, de, y1, z, 0.0, d), stroke_force(e, de, y1, z, imax, d)
        lo, hi = torch.minimum(f0, f1), torch.maximum(f0, f1)
        currents = (0.0, 1.0, 2.0)          # damper.rational_form's nodes
        q = [-stroke_force(0.0 * e, de, y1, z, i, d) * (coefficients(d, 0, i)[1] + coefficients(d, 0, i)[2])
             for i in currents]
        n2 = 0.5 * (q[2] - 2.0 * q[1] + q[0])
        n0, n1 = q[0], q[1] - q[0] - n2
        c = [coefficients(d, 0, i) for i in (0.0, 1.0)]
        d0, d1 = c[0][1] + c[0][2], (c[1][1] + c[1][2]) - (c[0][1] + c[0][2])
        qa, qb, qc = n2 * d1, 2.0 * n2 * d0, n1 * d0 - n0 * d1
        disc = qb * qb - 4.0 * qa * qc
        ok = (qa != 0.0) & (disc >= 0.0)
        sq = torch.sqrt(torch.clamp(disc, min=0.0))
        den = torch.where(qa != 0.0, 2.0 * qa, torch.ones_like(qa))
        for r in ((-qb - sq) / den, (-qb + sq) / den):
            inside = ok & (r > 0.0) & (r < imax)
            fr = stroke_force(e, de, y1, z, torch.where(inside, r, torch.zeros_like(r)), d)
            lo, hi = torch.where(inside, torch.minimum(lo, fr), lo), torch.where(inside, torch.maximum(hi, fr), hi)
        return lo, hi

    class Features(torch.nn.Module):
        """agents.imitation.StudentFeatures in the graph: both dampers at once (N, 2).  State per car,
        float64: [start flag, the previous strokes and rates (4), the damper states y1 front, rear
        and z front, rear (4), the previous observations, newest first]."""

        def __init__(self, f):
            super().__init__()
            self.cols = [int(c) for c in f._cols]
            front, rear = f.dparams
            if front[11] != rear[11]:
                raise ValueError("dampers with different Bouc-Wen exponents n are not exported")
            # one entry per parameter: a float where front and rear agree, else a (2,) tensor
            self.dp = [float(a) if a == b else torch.tensor([a, b], dtype=torch.float64) for a, b in zip(front, rear)]
            self.dt, self.n_sub, self.k, self.d = float(f.dt), DAMPER_SUBSTEPS, f.history, f.layout.size
            self.state_size = 9 + self.k * self.d
            self.key = (tuple(self.cols), tuple(map(tuple, f.dparams)), self.dt, self.k)

        def initial_state(self):
            st = torch.zeros(self.state_size, dtype=torch.float64)
            st[0] = 1.0
            return st

        def forward(self, obs, state):
            n, d, k = obs.shape[0], self.d, self.k
            fresh = state[:, 0:1] > 0.5
            old, dst, prev = state[:, 1:5], state[:, 5:9], state[:, 9:].reshape(n, k, d)
            new = obs[:, self.cols[:4]]
            y1, z = advance(dst[:, 0:2], dst[:, 2:4], old[:, 0:2], old[:, 2:4], new[:, 0:2], new[:, 2:4],
                            obs[:, self.cols[4:6]], self.dp, self.dt, self.n_sub)
            y1, z = torch.where(fresh, 0.0 * y1, y1), torch.where(fresh, 0.0 * z, z)
            lo, hi = band(new[:, 0:2], new[:, 2:4], y1, z, self.dp)
            prev = torch.where(fresh[:, :, None], obs[:, None, :].expand(n, k, d), prev)
            ys = torch.stack([y1[:, 0], z[:, 0], y1[:, 1], z[:, 1]], dim=1)
            bands = torch.stack([lo[:, 0], hi[:, 0], lo[:, 1], hi[:, 1]], dim=1) / FORCE_SCALE
            x = torch.cat([obs, prev.reshape(n, k * d), ys, bands], dim=1)
            nxt = torch.cat([torch.zeros(n, 1, dtype=torch.float64), new, torch.cat([y1, z], dim=1),
                             torch.cat([obs[:, None, :], prev[:, :k - 1, :]], dim=1).reshape(n, k * d)], dim=1)
            return x, nxt

    class Head(torch.nn.Module):
        """The normalisation, the float32 network and tanh (current labels)."""

        def __init__(self, policy):
            super().__init__()
            self.register_buffer("mean", torch.as_tensor(policy.mean, dtype=torch.float64))
            self.register_buffer("scale", torch.as_tensor(policy.scale, dtype=torch.float64))
            self.weights = torch.nn.ParameterList([torch.nn.Parameter(torch.as_tensor(w), requires_grad=False)
                                                   for w in policy._ws])
            self.biases = torch.nn.ParameterList([torch.nn.Parameter(torch.as_tensor(b), requires_grad=False)
                                                  for b in policy._bs])

        def forward(self, x):
            h = torch.clamp((x - self.mean) * self.scale, -CLIP, CLIP).to(torch.float32)
            for i, (w, b) in enumerate(zip(self.weights, self.biases)):
                h = h @ w + b
                if i < len(self.weights) - 1:
                    h = h / (1.0 + torch.exp(-h))
            return torch.tanh(h.to(torch.float64)).to(torch.float32)

    class Students(torch.nn.Module):
        """Students sharing one feature map; with ``bounds``, the member of each car's speed band
        (a speed on a boundary belongs to the lower band), else the only member."""

        def __init__(self, policies, bounds=(), speed_column=0):
            super().__init__()
            self.features = Features(policies[0].features)
            if any(Features(p.features).key != self.features.key for p in policies[1:]):
                raise ValueError("a schedule of students with different features is not exported")
            self.heads = torch.nn.ModuleList([Head(p) for p in policies])
            self.bounds = [float(b) for b in bounds]
            self.column = int(speed_column)
            self.state_size = self.features.state_size

        def initial_state(self):
            return self.features.initial_state()

        def forward(self, obs32, state):
            obs = obs32.to(torch.float64)
            x, nxt = self.features(obs, state)
            out = self.heads[-1](x)
            v = obs32[:, self.column:self.column + 1]
            for k in range(len(self.heads) - 2, -1, -1):
                out = torch.where(v <= self.bounds[k], self.heads[k](x), out)
            return out, nxt

    return Students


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

    if any(getattr(m, "state_size", 0) for m in members):
        raise ValueError("an average of policies with state between steps is not exported")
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
            #: the members' states side by side (each member follows every car: the band is chosen after)
            self.sizes = [getattr(m, "state_size", 0) for m in members]
            self.state_size = sum(self.sizes)
            if self.state_size and not all(self.sizes):
                raise ValueError("a schedule mixing members with and without state is not exported")

        def initial_state(self):
            return torch.cat([m.initial_state() for m in self.members])

        def forward(self, obs, state=None):
            v = obs[:, self.column:self.column + 1]
            acts, states, start = [], [], 0
            for m, size in zip(self.members, self.sizes):
                if size:
                    a, st = m(obs, state[:, start:start + size])
                    states.append(st)
                    start += size
                else:
                    a = m(obs)
                acts.append(a)
            out = acts[-1]
            for k in range(len(acts) - 2, -1, -1):
                out = torch.where(v <= self.bounds[k], acts[k], out)
            return (out, torch.cat(states, dim=1)) if self.state_size else out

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
    size = getattr(module, "state_size", 0)
    buf = io.BytesIO()
    if size:
        init = module.initial_state()
        args, names, outs = (torch.zeros(1, d), init[None]), ["observation", "state"], ["action", "next_state"]
        meta.update(state_size=str(size), initial_state=json.dumps(init.tolist()),
                    state="float64 (N, state_size): feed next_state back as state at the next step; "
                          "initial_state at the start of an episode")
    else:
        args, names, outs = (torch.zeros(1, d),), ["observation"], ["action"]
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore", torch.jit.TracerWarning)     # the observation's width is fixed
        torch.onnx.export(module, args, buf, input_names=names, output_names=outs,
                          dynamic_axes={n: {0: "batch"} for n in names + outs}, opset_version=OPSET, dynamo=False)
    model = onnx.load_from_string(buf.getvalue())
    for key, value in meta.items():
        model.metadata_props.add(key=key, value=value)
    onnx.checker.check_model(model)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, model.SerializeToString())
    return path
