"""Imitation of a teacher policy by a small network: behaviour cloning, then DAgger rounds.

The **student** reads what a real car can compute (:class:`StudentFeatures`): the observation
(with the stored road of ``road_memory`` where the environment keeps one), the ``history``
previous steps' observations (default 1), the MR dampers' internal states estimated by integrating the damper model
(Eqs. 8-13) along the measured strokes and applied currents
(:func:`halfcar_gym.control.mpc.damper_advance`, the observer the MPC keeps) and the force band
[f(0 A), f(I_max)] of each damper at that estimate (:func:`~halfcar_gym.control.mpc.force_bands`).
An MLP maps them to

* ``labels="current"``: the two currents, as the environment's normalised action (tanh output), or
* ``labels="force"`` (teachers with a force demand, ``mpc-preview`` and ``mpc``): the force each
  damper is asked for [kN], turned into a current by the inverse damper model at the student's
  own estimate (:func:`~halfcar_gym.control.mpc.currents_for_forces`).  The MPC's currents are
  bang-bang (0 A or I_max most of the time); its force demand is a continuous function of the
  state, and the inverse model supplies the switching.

**Rounds** (:func:`train_imitation`): round 0 drives the teacher on ``roads`` training roads at
each of ``speeds`` and labels the states it visits; round k >= 1 drives the student of round
k - 1 on new roads while the teacher, fed the same observations (whose applied currents are the
student's), labels them: the aggregated dataset holds the student's own states.  After each
round the network is trained on every round so far.  The roads are those of
:func:`halfcar_gym.physics.road.road_seeds` with seed ``TRAIN_SEED + seed`` (never a seed the
benchmark or a held-out evaluation uses).  Each round's dataset (``data/round-<k>.npz``) and
student (``rounds/student-<k>.npz``) are written atomically; ``resume`` continues after the last
complete round, with the result an uninterrupted run gives (every round's randomness is seeded by
its number).  The policy folder holds ``config.json``, ``learning_curve.csv`` (per round and
fine-tuning generation: environment steps, wall time [s], imitation loss or fine-tuning
objective, held-out J) and, once every step is done, ``student.npz``.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
from numba import njit

from halfcar_gym import MR_ENV
from halfcar_gym.control import mpc
from halfcar_gym.support.files import write_atomic

from .common import TrainResult, held_out_J_of, read_curve
from .config import FORCE_TEACHERS
from .policy import EnvBound

__all__ = ["StudentFeatures", "StudentPolicy", "train_imitation", "imitate", "load_student", "TRAIN_SEED",
           "STUDENT_FILE", "FORCE_TEACHERS", "env_config_of"]

#: road seeds of the training drives: ``road_seeds(TRAIN_SEED + seed, k, roads)``
TRAIN_SEED = 7_000_000
#: the weights, input normalisation and label kind of a student (the policy folder's marker)
STUDENT_FILE = "student.npz"
#: bound on the normalised inputs (as stable-baselines3's VecNormalize clips observations)
CLIP = 10.0
#: RK4 sub-steps of the damper observer per control period (as the MPC's)
DAMPER_SUBSTEPS = 10


class StudentFeatures:
    """The student's inputs for N cars, one call per control step (module docstring).

    Keeps, per car, the damper-state estimate and the previous observation; a car's first call
    (``start`` or ``reset_rows``) starts the dampers at rest and repeats its observation as the
    previous one.  ``config`` is the environment's :class:`halfcar_gym.envs.config.EnvConfig`.
    """

    def __init__(self, config, history: int = 1):
        from halfcar_gym.envs.observation import ObservationLayout

        if config.model != "semi-active":
            raise ValueError(f"env: the student drives MR dampers (semi-active model), not the {config.model!r} one")
        self.layout = ObservationLayout(config)
        self.dparams = np.stack([mpc.damper_vector(config.damper_front), mpc.damper_vector(config.damper_rear)])
        self.dt = float(config.control_period)
        if config.observation != "measured":
            raise ValueError("env: the student reads measured observations (observation='measured'), "
                             f"not {config.observation!r} ones")
        if isinstance(history, bool) or not isinstance(history, (int, np.integer)) or history < 1:
            raise ValueError(f"history must be an integer >= 1 (previous observations), got {history!r}")
        self.history = int(history)
        self.size = (1 + self.history) * self.layout.size + 8
        lay = self.layout
        self._cols = np.array([lay.column(k) for k in ("stroke_front", "stroke_rear", "stroke_rate_front",
                                                        "stroke_rate_rear", "applied_front", "applied_rear")])
        self.start(0)

    def start(self, n: int) -> None:
        """Forget every car (n cars from now on)."""
        self.state = np.zeros((n, 2, 2))
        self.strokes = np.zeros((n, 4))
        self._prev = np.zeros((n, self.history, self.layout.size))
        self._fresh = np.ones(n, dtype=bool)

    def reset_rows(self, mask) -> None:
        """Start the cars in ``mask`` again at their next call."""
        self._fresh[np.asarray(mask, dtype=bool)] = True

    def __call__(self, obs: np.ndarray, rows=None, n: int | None = None) -> np.ndarray:
        """(R, size) features of the cars ``rows`` (default all) of a batch of ``n`` cars, their
        observations (R, d) given; advances their damper estimates by one period."""
        obs = np.ascontiguousarray(obs, dtype=np.float64)
        rows = np.arange(obs.shape[0]) if rows is None else np.asarray(rows, dtype=np.int64)
        n = obs.shape[0] if n is None else int(n)
        if self.state.shape[0] != n:
            self.start(n)
        out = np.empty((obs.shape[0], self.size))
        _features(obs, rows, self._cols, self._prev, self.state, self.strokes, self._fresh, self.dparams, self.dt,
                  DAMPER_SUBSTEPS, out)
        return out


@njit(cache=True)
def _features(obs, rows, cols, prev, state, strokes, fresh, dparams, dt, n_sub, out):
    """:meth:`StudentFeatures.__call__` for the cars ``rows``: reads the strokes, rates and applied
    currents at columns ``cols`` of ``obs``, advances the damper states from the previous strokes
    ``strokes`` (then updated), and writes [obs, previous obs, damper states, bands / FORCE_SCALE]."""
    n, d = obs.shape
    new = np.empty((n, 4))
    cur = np.empty((n, 2))
    old = np.empty((n, 4))
    st = np.empty((n, 2, 2))
    for i in range(n):
        for q in range(4):
            new[i, q] = obs[i, cols[q]]
        cur[i, 0] = obs[i, cols[4]]
        cur[i, 1] = obs[i, cols[5]]
        old[i] = strokes[rows[i]]
        st[i] = state[rows[i]]
    mpc.damper_advance(st, old[:, :2], old[:, 2:], new[:, :2], new[:, 2:], cur, dparams, dt, n_sub)
    k = prev.shape[1]
    for i in range(n):
        if fresh[rows[i]]:
            st[i] = 0.0
            for j in range(k):
                prev[rows[i], j] = obs[i]
    bands = np.empty((n, 4))
    mpc.force_bands(new, st, dparams, bands)
    for i in range(n):
        car = rows[i]
        out[i, :d] = obs[i]
        for j in range(k):
            out[i, (1 + j) * d:(2 + j) * d] = prev[car, j]
        e = (1 + k) * d
        for c in range(2):
            out[i, e + 2 * c] = st[i, c, 0]
            out[i, e + 2 * c + 1] = st[i, c, 1]
        for q in range(4):
            out[i, e + 4 + q] = bands[i, q] / mpc.FORCE_SCALE
        for j in range(k - 1, 0, -1):
            prev[car, j] = prev[car, j - 1]
        prev[car, 0] = obs[i]
        strokes[car] = new[i]
        state[car] = st[i]
        fresh[car] = False


@njit(cache=True)
def _dense(h, w, b, silu, out):
    """One layer in float32: ``out = h @ w + b`` for rows h (N, n) and weights w (n, m), each
    output summed over the inputs in their order with fused multiply-adds (the same instructions
    for every row, so a row's result does not depend on the other rows), then SiLU if ``silu``."""
    for i in range(h.shape[0]):
        out[i, :] = b
    for c in range(h.shape[1]):
        wc = w[c]
        for i in range(h.shape[0]):
            hc = h[i, c]
            oi = out[i]
            for r in range(wc.shape[0]):
                oi[r] += wc[r] * hc
    if silu:
        for i in range(h.shape[0]):
            for r in range(out.shape[1]):
                v = out[i, r]
                out[i, r] = v / (np.float32(1.0) + np.exp(-v))


@njit(cache=True)
def _mlp(x, mean, scale, clip, ws, bs, n_layers, out):
    """The first ``n_layers`` layers of the MLP (weights ``ws`` (n, m), biases ``bs``, float32;
    SiLU after every layer but the network's last) on rows x normalised as
    ``clip((x - mean) scale)``, into ``out`` (float32)."""
    h = np.empty((x.shape[0], x.shape[1]), dtype=np.float32)
    for i in range(x.shape[0]):
        for c in range(x.shape[1]):
            h[i, c] = min(max((x[i, c] - mean[c]) * scale[c], -clip), clip)
    for k in range(n_layers):
        z = out if k == n_layers - 1 else np.empty((x.shape[0], ws[k].shape[1]), dtype=np.float32)
        _dense(h, ws[k], bs[k], k < len(ws) - 1, z)
        h = z


@njit(cache=True)
def _actions(y, rows, strokes, state, dparams, force, offset, scale, out):
    """Normalised actions (R, 2) into ``out`` for the network's outputs y of the cars ``rows``:
    tanh(y), or for force labels the currents of the forces y [kN] by the inverse damper model
    at the cars' current strokes and damper states."""
    for i in range(y.shape[0]):
        car = rows[i]
        for c in range(2):
            if force:
                cur = mpc.current_for_force(y[i, c] * mpc.FORCE_SCALE, strokes[car, c], strokes[car, 2 + c],
                                            state[car, c, 0], state[car, c, 1], dparams[c])
                out[i, c] = min(max((cur - offset[c]) / scale[c], -1.0), 1.0)
            else:
                out[i, c] = math.tanh(y[i, c])


@njit(cache=True)
def _decide(obs, rows, cols, prev, state, strokes, fresh, dparams, dt, n_sub, mean, scale, clip, ws, bs, force,
            offset, act_scale, out):
    """:meth:`StudentPolicy.predict_rows` in one call: features, network, actions."""
    x = np.empty((obs.shape[0], mean.shape[0]))
    _features(obs, rows, cols, prev, state, strokes, fresh, dparams, dt, n_sub, x)
    y = np.empty((obs.shape[0], bs[len(bs) - 1].shape[0]), dtype=np.float32)
    _mlp(x, mean, scale, clip, ws, bs, len(ws), y)
    _actions(y, rows, strokes, state, dparams, force, offset, act_scale, out)


class StudentPolicy(EnvBound):
    """An imitated policy: :class:`StudentFeatures`, the MLP, and the map of its output to actions.

    ``weights``: [(W, b), ...] of the layers; ``mean``, ``scale``: the input normalisation
    ``(x - mean) * scale``; ``labels``: "current" or "force" (module docstring).  The network runs
    in float32, the precision it is trained in.  Acts on the environment of ``config`` (an
    EnvConfig): ``predict`` has stable-baselines3's signature.
    """

    def __init__(self, config, weights, mean, scale, labels: str, name: str = "student", history: int = 1):
        if labels not in ("current", "force"):
            raise ValueError(f"labels must be 'current' or 'force', got {labels!r}")
        self.name = name
        self.features_config = config
        self.features = StudentFeatures(config, history)
        self.weights = [(np.ascontiguousarray(w, dtype=np.float64), np.ascontiguousarray(b, dtype=np.float64))
                        for w, b in weights]
        self._ws = tuple(np.ascontiguousarray(w.T, dtype=np.float32) for w, _ in self.weights)
        self._bs = tuple(b.astype(np.float32) for _, b in self.weights)
        self.mean = np.asarray(mean, dtype=np.float64)
        self.scale = np.asarray(scale, dtype=np.float64)
        self.labels = labels
        self._offset = np.asarray(config.action_offset, dtype=float)
        self._act_scale = np.asarray(config.action_scale, dtype=float)

    def reset(self) -> None:
        """Forget every car's estimate (start of an episode of a single env)."""
        self.features.start(0)

    def raw_output(self, x: np.ndarray, n_layers: int | None = None) -> np.ndarray:
        """(N, m) float32 output of the first ``n_layers`` layers (default all) for features x."""
        n_layers = len(self._ws) if n_layers is None else n_layers
        y = np.empty((x.shape[0], self._ws[n_layers - 1].shape[1]), dtype=np.float32)
        _mlp(np.ascontiguousarray(x, dtype=np.float64), self.mean, self.scale, CLIP, self._ws, self._bs, n_layers, y)
        return y

    def output(self, x: np.ndarray) -> np.ndarray:
        """The network's output (N, 2) for features x: normalised actions or forces [kN]."""
        y = self.raw_output(x).astype(np.float64)
        return np.tanh(y) if self.labels == "current" else y

    def action_of(self, x: np.ndarray, rows=None) -> np.ndarray:
        """Normalised actions (R, 2) float32 for features x of the cars ``rows`` (default all)
        just computed by :attr:`features`."""
        return self.action_of_output(self.raw_output(x), rows)

    def action_of_output(self, y: np.ndarray, rows=None) -> np.ndarray:
        """Normalised actions (R, 2) float32 for the network's raw outputs y (:meth:`raw_output`)
        of the cars ``rows`` (default all)."""
        rows = np.arange(len(y)) if rows is None else np.asarray(rows, dtype=np.int64)
        out = np.empty((len(y), 2), dtype=np.float32)
        f = self.features
        _actions(np.ascontiguousarray(y, dtype=np.float32), rows, f.strokes, f.state, f.dparams,
                 self.labels == "force", self._offset, self._act_scale, out)
        return out

    #: a car's action depends on its own observations only (a speed schedule runs it on its rows)
    separable = True

    def predict_rows(self, observation, rows, n: int, episode_start=None, deterministic: bool = True) -> np.ndarray:
        """(len(rows), 2) actions for the cars ``rows`` of a batch of ``n`` cars, their observations
        given; ``episode_start`` flags those cars' new episodes."""
        f = self.features
        obs = np.ascontiguousarray(observation, dtype=np.float64).reshape(len(rows), -1)
        if obs.shape[1] != f.layout.size:
            raise ValueError(f"observation must have {f.layout.size} entries, got {obs.shape[1]}")
        rows = np.asarray(rows, dtype=np.int64)
        if f.state.shape[0] != n:
            f.start(n)
        elif episode_start is not None:
            f._fresh[rows] |= np.asarray(episode_start, dtype=bool).reshape(len(rows))
        out = np.empty((len(rows), 2), dtype=np.float32)
        _decide(obs, rows, f._cols, f._prev, f.state, f.strokes, f._fresh, f.dparams, f.dt, DAMPER_SUBSTEPS,
                self.mean, self.scale, CLIP, self._ws, self._bs, self.labels == "force", self._offset,
                self._act_scale, out)
        return out

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """Actions (N, 2) float32 in [-1, 1] for observations (N, d) (or (d,)), and ``state``."""
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        flat = obs.reshape(-1, obs.shape[-1])
        act = self.predict_rows(flat, np.arange(len(flat)), len(flat), episode_start, deterministic)
        return (act[0] if single else act), state

    def act(self, observation) -> np.ndarray:
        """The action (2,) for one observation."""
        return self.predict(observation)[0]

    # -- storage -------------------------------------------------------------------------------

    def to_bytes(self) -> bytes:
        """The student as an ``.npz`` file's bytes (:func:`load_student` reads them)."""
        arrays = {"mean": self.mean, "scale": self.scale, "labels": np.array(self.labels),
                  "history": np.array(self.features.history)}
        for k, (w, b) in enumerate(self.weights):
            arrays[f"w{k}"], arrays[f"b{k}"] = w, b
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        return buf.getvalue()


def load_student(path: str | os.PathLike, config, name: str = "student") -> StudentPolicy:
    """The :class:`StudentPolicy` stored in ``path`` (``student.npz``) for the env of ``config``."""
    with np.load(path) as z:
        n = sum(1 for k in z.files if k.startswith("w"))
        weights = [(z[f"w{k}"], z[f"b{k}"]) for k in range(n)]
        history = int(z["history"]) if "history" in z.files else 1
        return StudentPolicy(config, weights, z["mean"], z["scale"], str(z["labels"]), name=name, history=history)


# -- training -----------------------------------------------------------------------------------


def env_config_of(env_id: str, env_kwargs: dict):
    """The EnvConfig of ``gymnasium.make(env_id, **env_kwargs)``."""
    import gymnasium as gym

    from halfcar_gym.envs.config import env_config

    env = gym.make(env_id, **env_kwargs)
    try:
        return env_config(env)
    finally:
        env.close()


def _drive(spec, env_id, env_kwargs, student_features, student, round_index: int, seed: int):
    """One round's drives: (features, labels) of every step of every training road and speed.

    The teacher acts in round 0 and the student afterwards; the teacher labels every state."""
    import gymnasium as gym

    from halfcar_gym.envs.config import at_fixed_speed
    from halfcar_gym.physics.road import road_seeds
    from halfcar_gym.registry import make as make_policy

    xs, ys = [], []
    kw = at_fixed_speed(env_kwargs)
    for i, v in enumerate(spec.speeds):
        period = env_config_of(env_id, {**kw, "speed": float(v)}).control_period
        n_steps = int(round(spec.duration / period))
        env = gym.make_vec(env_id, num_envs=spec.roads, vectorization_mode="vector_entry_point",
                           max_episode_steps=n_steps + 1, speed=float(v), **kw)
        try:
            teacher = make_policy(spec.teacher, env)
            feats = student.features if student is not None else student_features
            obs, _ = env.reset(seed=road_seeds(TRAIN_SEED + seed, round_index * len(spec.speeds) + i, spec.roads))
            feats.start(spec.roads)
            if hasattr(teacher, "reset"):
                teacher.reset()
            alive = np.ones(spec.roads, dtype=bool)
            start = np.ones(spec.roads, dtype=bool)
            for _ in range(n_steps):
                act, _ = teacher.predict(obs, episode_start=start, deterministic=True)
                start[:] = False
                label = teacher.force_demand / mpc.FORCE_SCALE if spec.labels == "force" else act
                x = feats(obs)
                xs.append(x[alive])
                ys.append(np.asarray(label, dtype=np.float64)[alive])
                if student is not None:
                    act = student.action_of(x)
                obs, _, term, trunc, info = env.step(act)
                alive &= ~(np.asarray(info["diverged"]) | term | trunc)
                if not alive.any():
                    break
        finally:
            env.close()
    return np.concatenate(xs).astype(np.float32), np.concatenate(ys).astype(np.float32)


def _fit(spec, x: np.ndarray, y: np.ndarray, mean, scale, init, seed: int, round_index: int):
    """Train the MLP on (x, y) (Adam, MSE, ``spec.epochs`` passes), from ``init`` weights or new
    ones; returns (weights, loss before, loss after) with the losses on the whole dataset."""
    import torch

    torch.manual_seed(int(np.random.SeedSequence([seed, round_index]).generate_state(1)[0]))
    sizes = [x.shape[1], *spec.hidden, 2]
    layers = []
    for k in range(len(sizes) - 1):
        layers.append(torch.nn.Linear(sizes[k], sizes[k + 1]))          # float32: twice as fast as float64
        if k < len(sizes) - 2:
            layers.append(torch.nn.SiLU())
    net = torch.nn.Sequential(*layers)
    linears = [m for m in net if isinstance(m, torch.nn.Linear)]
    if init is not None:
        with torch.no_grad():
            for m, (w, b) in zip(linears, init):
                m.weight.copy_(torch.from_numpy(w))
                m.bias.copy_(torch.from_numpy(b))
    xt = torch.from_numpy(np.clip((x.astype(np.float64) - mean) * scale, -CLIP, CLIP).astype(np.float32))
    yt = torch.from_numpy(y.astype(np.float32))
    squash = torch.tanh if spec.labels == "current" else (lambda t: t)

    def loss_all() -> float:
        with torch.no_grad():
            return float(torch.mean((squash(net(xt)) - yt) ** 2))

    before = loss_all()
    opt = torch.optim.Adam(net.parameters(), lr=spec.learning_rate)
    rng = np.random.default_rng([seed, round_index])
    n = len(xt)
    for _ in range(spec.epochs):
        order = torch.from_numpy(rng.permutation(n))
        for k in range(0, n, spec.batch_size):
            idx = order[k:k + spec.batch_size]
            opt.zero_grad()
            loss = torch.mean((squash(net(xt[idx])) - yt[idx]) ** 2)
            loss.backward()
            opt.step()
    weights = [(m.weight.detach().numpy().astype(np.float64), m.bias.detach().numpy().astype(np.float64))
               for m in linears]
    return weights, before, loss_all()


def _save_npz(path: Path, **arrays) -> None:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    write_atomic(path, buf.getvalue())


def train_imitation(cfg, out: str | os.PathLike, *, timesteps: int | None = None, resume: bool = False,
                    progress: bool = True, seed: int | None = None) -> TrainResult:
    """The trainer of ``"algo": "imitation"`` (:data:`agents.trainers.TRAINERS`): the rounds of the
    module docstring, ``timesteps`` (if given) replacing the number of DAgger rounds."""
    import dataclasses

    import torch
    from tqdm.auto import tqdm

    spec = cfg.imitation
    if timesteps is not None:
        spec = dataclasses.replace(spec, rounds=int(timesteps))
    seed = cfg.seed if seed is None else int(seed)
    cfg = cfg.replace(seed=seed, imitation=asdict(spec))
    out = Path(out)
    (out / "data").mkdir(parents=True, exist_ok=True)
    (out / "rounds").mkdir(exist_ok=True)
    config = env_config_of(cfg.env_id, cfg.env_kwargs)
    write_atomic(out / "config.json", json.dumps(cfg.to_dict(), indent=2) + "\n")
    curve_path = out / "learning_curve.csv"
    done = 0
    if resume:
        while (out / "rounds" / f"student-{done}.npz").exists():
            done += 1
    elif (out / "rounds" / "student-0.npz").exists():
        raise ValueError(f"--out {out} holds an imitation run already; resume it (--resume) or choose another folder")
    curve = [c for c in read_curve(curve_path) if c["round"] < done and not c.get("generation", 0)] if resume else []
    student = load_student(out / "rounds" / f"student-{done - 1}.npz", config) if done else None
    features = StudentFeatures(config, spec.history)
    elapsed = curve[-1]["wall_time"] if curve else 0.0
    threads = torch.get_num_threads()
    torch.set_num_threads(1)          # one thread: the same weights on any machine and in a resumed run
    bar = tqdm(total=spec.rounds + 1, initial=done, disable=not progress, desc="imitation rounds")
    try:
        for k in range(done, spec.rounds + 1):
            t0 = time.perf_counter()
            data = out / "data" / f"round-{k}.npz"
            if data.exists():
                with np.load(data) as z:
                    x_new, y_new = z["x"], z["y"]
            else:
                x_new, y_new = _drive(spec, cfg.env_id, cfg.env_kwargs, features, student, k, seed)
                _save_npz(data, x=x_new, y=y_new)
            xs, ys = [], []
            for j in range(k + 1):
                with np.load(out / "data" / f"round-{j}.npz") as z:
                    xs.append(z["x"])
                    ys.append(z["y"])
            x, y = np.concatenate(xs), np.concatenate(ys)
            if student is None:         # the input normalisation of round 0's (the teacher's) states
                mean = x.astype(np.float64).mean(axis=0)
                std = x.astype(np.float64).std(axis=0)
                scale = np.where(std > 1e-12, 1.0 / np.maximum(std, 1e-12), 0.0)   # a constant input is left out
                init = None
            else:
                mean, scale, init = student.mean, student.scale, student.weights
            weights, before, after = _fit(spec, x, y, mean, scale, init, seed, k)
            student = StudentPolicy(config, weights, mean, scale, spec.labels, name=out.name, history=spec.history)
            write_atomic(out / "rounds" / f"student-{k}.npz", student.to_bytes())
            elapsed += time.perf_counter() - t0
            j_held = held_out_J_of(student.bind_env(cfg.env_id, cfg.env_kwargs), cfg) if cfg.eval.speeds else \
                float("nan")
            curve.append({"round": k, "generation": 0, "timesteps": len(x), "wall_time": round(elapsed, 2),
                          "loss_before": before, "loss": after, "objective": math.nan, "J": j_held})
            _write_curve(curve_path, curve)
            bar.set_postfix(loss=f"{after:.3g}", J=f"{j_held:.4g}")
            bar.update()
    finally:
        bar.close()
        torch.set_num_threads(threads)
    if spec.finetune is not None and spec.finetune.generations > 0:
        student, curve, elapsed = _finetune(cfg, student, out, curve, resume=resume, progress=progress)
    write_atomic(out / STUDENT_FILE, student.to_bytes())       # the folder is a policy once every step is done
    return TrainResult(out=out, timesteps=int(curve[-1]["timesteps"]), wall_time=float(elapsed), curve=curve)


class _OutputLayerActor:
    """P copies of a student that differ in the output layer, driving P x R cars of a
    :class:`agents.arena.RoadArena` (car ``p R + r`` is candidate p); ``theta`` (P, 2, H + 1).

    Candidate p's actions are those of ``with_output_layer(student, theta[p])`` (the same
    float32 arithmetic, row by row)."""

    def __init__(self, student: StudentPolicy, popsize: int, roads: int):
        self.student, self.p, self.r = student, int(popsize), int(roads)
        self.theta = None

    def start(self, _speed_index: int) -> None:
        self.student.features.start(self.p * self.r)

    def __call__(self, obs, _speed_index: int) -> np.ndarray:
        st = self.student
        h = st.raw_output(st.features(obs), len(st._ws) - 1)
        w = np.ascontiguousarray(self.theta[:, :, :-1].transpose(0, 2, 1), dtype=np.float32)
        b = np.ascontiguousarray(self.theta[:, :, -1], dtype=np.float32)
        y = np.empty((len(h), w.shape[2]), dtype=np.float32)
        for p in range(self.p):
            part = slice(p * self.r, (p + 1) * self.r)
            _dense(h[part], w[p], b[p], False, y[part])
        return st.action_of_output(y)


def output_layer(student: StudentPolicy) -> np.ndarray:
    """(2, H + 1) the student's output layer: weights, then the bias."""
    w, b = student.weights[-1]
    return np.hstack([w, b[:, None]])


def with_output_layer(student: StudentPolicy, theta: np.ndarray) -> StudentPolicy:
    """The student with output layer ``theta`` (2, H + 1)."""
    weights = [*student.weights[:-1], (theta[:, :-1], theta[:, -1])]
    return StudentPolicy(student.features_config, weights, student.mean, student.scale, student.labels,
                         name=student.name, history=student.features.history)


def _finetune(cfg, student: StudentPolicy, out: Path, rounds_curve: list[dict], *, resume: bool, progress: bool):
    """CMA-ES on the output layer of ``student`` for J itself (the spec's ``finetune``) on common
    training roads, its generations appended to the rounds' learning curve ``rounds_curve``;
    returns (the best student, the whole curve, the wall time [s] so far)."""
    import pickle

    import cma
    from tqdm.auto import tqdm

    from .arena import RoadArena

    ft = cfg.imitation.finetune
    speeds = ft.speeds or cfg.imitation.speeds
    arena = RoadArena(cfg.env_id, cfg.env_kwargs, speeds=speeds, realizations=ft.roads, duration=ft.duration,
                      transient=ft.transient, seed=TRAIN_SEED + cfg.seed + 1, popsize=ft.popsize)
    actor = _OutputLayerActor(student, ft.popsize, ft.roads)
    theta0 = output_layer(student)
    ckpt = out / "finetune.pkl"
    curve_path = out / "learning_curve.csv"
    elapsed, steps0 = rounds_curve[-1]["wall_time"], rounds_curve[-1]["timesteps"]
    t0 = time.perf_counter()
    try:
        if resume and ckpt.exists():
            state = pickle.loads(ckpt.read_bytes())
            es, ref, curve, best_f, best = state["es"], state["ref"], state["curve"], state["best_f"], state["best"]
            elapsed = state["wall_time"]
            np.random.set_state(state["rng"])         # cma samples from numpy's global generator
        else:
            actor.theta = np.broadcast_to(theta0, (ft.popsize, *theta0.shape))
            ref = arena.J(actor)[:, 0, :]              # (S, R): the imitated student on each road
            es = cma.CMAEvolutionStrategy(theta0.ravel(), ft.sigma0 * float(np.sqrt(np.mean(theta0 ** 2))),
                                          {"popsize": ft.popsize, "seed": cfg.seed + 1, "verbose": -9})
            curve, best_f, best = [], 1.0, theta0
        bar = tqdm(total=ft.generations, initial=es.countiter, disable=not progress, desc="fine-tuning generations")
        try:
            while es.countiter < ft.generations:
                xs = es.ask()
                actor.theta = np.array(xs).reshape(ft.popsize, *theta0.shape)
                j = arena.J(actor)
                es.tell(xs, np.mean(j / ref[:, None, :], axis=(0, 2)).tolist())
                if es.result.fbest < best_f:
                    best_f, best = float(es.result.fbest), np.asarray(es.result.xbest).reshape(theta0.shape)
                gen = es.countiter
                every = cfg.eval.every
                j_held = float("nan")
                if cfg.eval.speeds and every and (gen % every == 0 or gen == ft.generations):
                    j_held = held_out_J_of(with_output_layer(student, best).bind_env(cfg.env_id, cfg.env_kwargs), cfg)
                curve.append({"round": cfg.imitation.rounds, "generation": gen,
                              "timesteps": steps0 + gen * arena.steps_per_call,
                              "wall_time": round(elapsed + time.perf_counter() - t0, 2), "loss_before": math.nan,
                              "loss": math.nan, "objective": best_f, "J": j_held})
                _write_curve(curve_path, rounds_curve + curve)
                write_atomic(ckpt, pickle.dumps({"es": es, "ref": ref, "curve": curve, "best_f": best_f, "best": best,
                                                 "rng": np.random.get_state(),
                                                 "wall_time": elapsed + time.perf_counter() - t0}))
                bar.update(1)
                bar.set_postfix(objective=f"{best_f:.4f}")
        finally:
            bar.close()
    finally:
        arena.close()
    _write_curve(curve_path, rounds_curve + curve)
    return with_output_layer(student, best), rounds_curve + curve, elapsed + time.perf_counter() - t0


def _write_curve(path: Path, rows: list[dict]) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
    write_atomic(path, buf.getvalue())


def imitate(teacher: str, out: str | os.PathLike, *, labels: str = "force", rounds: int = 3,
            speeds=(5.0, 10.0, 15.0, 20.0, 24.0), roads: int = 8, duration: float = 12.0, env_kwargs=None,
            seed: int = 1, eval_roads: int = 4, resume: bool = False, progress: bool = True, **spec) -> TrainResult:
    """Imitate the registry policy ``teacher`` into ``out`` (module docstring); the Python face of
    ``halfcar-gym imitate``.  ``env_kwargs`` default: the preview and stored road of
    ``es-preview-memory``'s environment; ``spec`` other :class:`agents.config.ImitationSpec` keys.
    After every round the student is evaluated on ``eval_roads`` held-out roads per speed (10 s
    after 2 s, road seed 12345 as the shipped configurations'; 0: no evaluation)."""
    from .common import write_metadata
    from .config import training_config

    kw = dict(DEFAULT_ENV_KWARGS if env_kwargs is None else env_kwargs)
    cfg = training_config({"name": Path(out).name, "algo": "imitation", "env_id": MR_ENV,
                           "env_kwargs": kw, "seed": int(seed),
                           "eval": {"speeds": [float(v) for v in speeds], "realizations": int(eval_roads),
                                    "duration": 10.0, "transient": 2.0, "seed": 12345, "every": 1} if eval_roads
                           else {},
                           "imitation": {"teacher": teacher, "labels": labels, "rounds": int(rounds),
                                         "speeds": [float(v) for v in speeds], "roads": int(roads),
                                         "duration": float(duration), **spec}})
    result = train_imitation(cfg, out, resume=resume, progress=progress)
    write_metadata(result.out)
    return result


#: the environment of an imitation by default: preview 5 m (20 points) and a wheelbase of stored road
DEFAULT_ENV_KWARGS = {"speed_range": [5.0, 24.0], "preview_distance": 5.0, "preview_points": 20,
                      "control_period": 0.005, "road_memory": 2.814}
