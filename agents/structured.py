"""A semi-active law with physical features, found by direct policy search (CMA-ES).

A damper can only push against its own stroke rate: the force it puts on the body at a corner
has the sign of ``-v_rel`` (``v_rel`` the stroke rate, positive in extension).  The law asks at
each corner for a body force ``f_d`` in units of what the full current gives, linear in a few
measured features ``phi`` with gains that are polynomials in the speed, and applies the share of
the current that pushes the right way:

    f_d = sum_k s^k  G_k phi,        s = (V - V_mid) / V_half over the training speeds,
    I   = I_max clip(-f_d sign(v_rel), 0, 1).

Features (SI, divided by the scale in brackets to be of order one on the paper's road): the two
strokes [0.02 m] and stroke rates [0.3 m/s], the absolute body velocities over the front and rear
wheels [0.1 m/s], heave [1 m/s^2] and pitch [1 rad/s^2] accelerations, the two wheel
accelerations [30 m/s^2], the road's vertical velocities ahead of the front wheel from the
preview, ``V (h_{i+1} - h_i) / (d_{i+1} - d_i)`` between successive samples [0.3 m/s], the same
velocities of the stored road under and behind the front wheel (``road_memory``: the road the rear
wheel meets next) [0.3 m/s], and 1.
With ``"law": {"signed": true}`` (off by default) each corner also reads its measured features
and 1 multiplied by ``sign(v_rel)`` of its own stroke rate.  Through ``-f_d sign(v_rel)`` these
give a share of current that does not flip with the stroke's direction: the Bouc-Wen damper's
force lags a reversal of the stroke (its hysteretic state z, Eqs. 8-13) and its 0 A force is
there either way, so the current that gives a wanted force is not odd in ``v_rel`` as the plain
law assumes.
Continuous skyhook (:class:`baselines.ContinuousSkyhook`, ``f_d = -v_b / v_sat``) is one point
of this family, and the search starts there unless ``"law": {"start": name}`` names a shipped law
(its gains, zero on the features it lacks; the law is copied into the run's ``config.json``).

The gains are searched with CMA-ES (Hansen's ``cma`` package) on common random roads: every
candidate of a generation drives the same roads at every training speed, and the objective is
the mean over roads and speeds of J (Eq. 26) relative to the starting law on the same road.  A
search of a few hundred generations needs no gradient, no replay and no critic, and its result
is a few hundred numbers that can be read: the shipped laws are in
``agents/policies/<name>/law.json``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import pickle
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from halfcar_gym.baselines.base import Policy

from halfcar_gym.envs.config import at_fixed_speed, env_config
from halfcar_gym.support.files import write_atomic
from halfcar_gym.support.reproducible import matmul_rows

from .arena import RoadArena
from .common import TrainResult, held_out_J_of, policy_folder
from .policy import EnvBound

__all__ = ["StructuredLaw", "FEATURE_NAMES", "feature_names", "passive_share", "search", "train_search", "load_law",
           "layout_env", "law_from_json", "start_gains", "start_steps", "warm_gains"]

#: measured features before the road velocities, and the scale each is divided by [SI]
FEATURE_NAMES: tuple[tuple[str, float], ...] = (
    ("stroke_front", 0.02), ("stroke_rear", 0.02),
    ("stroke_rate_front", 0.3), ("stroke_rate_rear", 0.3),
    ("body_rate_front", 0.1), ("body_rate_rear", 0.1),
    ("heave_acc", 1.0), ("pitch_acc", 1.0),
    ("wheel_acc_front", 30.0), ("wheel_acc_rear", 30.0),
)
#: measured features (and the bias) the option ``signed`` multiplies by the corner's sign(v_rel)
SIGNED_FEATURES: tuple[str, ...] = (*(n for n, _ in FEATURE_NAMES), "bias")
ROAD_RATE_SCALE = 0.3      # m/s
SKYHOOK_SATURATION = 0.1   # m/s, the continuous skyhook the search starts from


def passive_share(force: np.ndarray, stroke_rate: np.ndarray) -> np.ndarray:
    """``clip(-f_d sign(v_rel), 0, 1)``: the share of the full current that gives as much as a
    damper can of the body force ``f_d`` (units of the full-current force) at stroke rate v_rel."""
    return np.clip(-force * np.sign(stroke_rate), 0.0, 1.0)


def feature_names(road_rates: int, memory_rates: int = 0, signed: bool = False) -> list[str]:
    """Names of the law's features in order: measured, ``road_rates`` preview velocities
    (nearest first), ``memory_rates`` stored-road velocities (nearest first), the bias, and with
    ``signed`` the :data:`SIGNED_FEATURES` times the corner's sign(v_rel) (``<name>*sign``)."""
    return ([n for n, _ in FEATURE_NAMES] + [f"road_rate_{i}" for i in range(road_rates)]
            + [f"stored_rate_{i}" for i in range(memory_rates)] + ["bias"]
            + ([f"{n}*sign" for n in SIGNED_FEATURES] if signed else []))


def start_gains(order: int, road_rates: int, memory_rates: int = 0, signed: bool = False) -> np.ndarray:
    """Gains (order, 2, F) of continuous skyhook with v_sat = 0.1 m/s: ``f_d = -v_b / v_sat``."""
    g = np.zeros((order, 2, len(feature_names(road_rates, memory_rates, signed))))
    scale = dict(FEATURE_NAMES)["body_rate_front"]
    g[0, 0, 4] = g[0, 1, 5] = -scale / SKYHOOK_SATURATION
    return g


class StructuredLaw(Policy, EnvBound):
    """The law of the module docstring with gains (order, 2, F) on HalfCarMR-v0 (measured signals).

    gains: G_k for the front (row 0) and rear (row 1) corner; road_rates: how many preview
    velocities it reads (0 for none; at most the env's preview samples - 1); memory_rates: how
    many velocities of the stored road (at most the env's stored samples); speed_center and
    speed_half_range [m/s]: the normalisation of the speed in the polynomial; signed: the option
    of the module docstring (each corner's features times its sign(v_rel)).
    """

    models = ("semi-active",)
    observations = ("measured",)

    def __init__(self, env, gains, road_rates: int, speed_center: float, speed_half_range: float,
                 name: str = "structured", memory_rates: int = 0, signed: bool = False):
        super().__init__(env)
        self.road_rates, self.memory_rates = int(road_rates), int(memory_rates)
        if not isinstance(signed, (bool, np.bool_)):
            raise ValueError(f"signed must be true or false, got {signed!r}")
        self.signed = bool(signed)
        n_rates = max(len(self.config.preview) - 1, 0)
        if not 0 <= self.road_rates <= n_rates:
            raise ValueError(f"road_rates must be in [0, {n_rates}] for this env's "
                             f"{len(self.config.preview)} preview samples, got {road_rates}")
        n_mem = len(self.config.memory)
        if not 0 <= self.memory_rates <= n_mem:
            raise ValueError(f"memory_rates must be in [0, {n_mem}] for this env's {n_mem} stored "
                             f"road samples (road_memory), got {memory_rates}")
        g = np.asarray(gains, dtype=np.float64)
        nf = len(feature_names(self.road_rates, self.memory_rates, self.signed))
        if g.ndim != 3 or g.shape[1:] != (2, nf) or not np.all(np.isfinite(g)):
            raise ValueError(f"gains must be finite with shape (order, 2, {nf}), got {g.shape}")
        if not speed_half_range > 0:
            raise ValueError(f"speed_half_range must be > 0 m/s, got {speed_half_range}")
        self.gains = g
        self.speed_center, self.speed_half_range = float(speed_center), float(speed_half_range)
        self.name = name
        #: (2,) full currents of the front and rear dampers [A]
        self.current_max = np.array([self.config.damper_front.current_max, self.config.damper_rear.current_max])
        self._scales = np.array([s for _, s in FEATURE_NAMES])
        plain = feature_names(self.road_rates, self.memory_rates)
        #: columns of :meth:`features` that the ``signed`` option multiplies by sign(v_rel)
        self.signed_columns = [plain.index(n) for n in SIGNED_FEATURES]

    def features(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(N, F) features shared by both corners (without the ``signed`` ones, which
        :meth:`desired_force` adds per corner), (N, 2) stroke rates [m/s] and (N,) normalised speed s."""
        lay = self.layout
        st = lay.strokes(obs)
        acc = obs[:, [lay.index[k] for k in ("heave_acc", "pitch_acc", "wheel_acc_front",
                                               "wheel_acc_rear")]].astype(np.float64)
        raw = np.column_stack([st, lay.body_rates(obs), acc])
        speed = lay.get(obs, "speed")
        cols = [raw / self._scales]
        if self.road_rates:
            h = obs[:, lay.preview].astype(np.float64)
            rates = speed[:, None] * np.diff(h, axis=1) / np.diff(lay.preview_points)[None, :]
            cols.append(rates[:, : self.road_rates] / ROAD_RATE_SCALE)
        if self.memory_rates:       # stored road and the first preview sample, nearest first
            h = np.concatenate([obs[:, lay.preview][:, :1], obs[:, lay.memory]], axis=1).astype(np.float64)
            d = np.concatenate([lay.preview_points[:1], lay.memory_points])
            rates = speed[:, None] * np.diff(h, axis=1) / np.diff(d)[None, :]
            cols.append(rates[:, : self.memory_rates] / ROAD_RATE_SCALE)
        cols.append(np.ones((len(obs), 1)))
        s = (speed - self.speed_center) / self.speed_half_range
        return np.concatenate(cols, axis=1), st[:, 2:], s

    def desired_force(self, obs: np.ndarray, gains: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(N, 2) body forces ``f_d`` asked at the front and rear corners, in units of what the
        full current gives (positive upwards on the body), and the (N, 2) stroke rates [m/s];
        ``gains`` (P, order, 2, F) gives each of P equal blocks of the N rows its own gains."""
        phi, rate, s = self.features(obs)
        g = self.gains[None] if gains is None else np.asarray(gains, dtype=np.float64)
        p, n = g.shape[0], len(obs)
        phi, s = phi.reshape(p, n // p, -1), s.reshape(p, n // p, 1)
        if self.signed:
            return self._signed_force(phi, rate, s, g), rate
        fd = sum(s ** k * np.stack([matmul_rows(phi[q], g[q, k]) for q in range(p)]) for k in range(g.shape[1]))
        return fd.reshape(n, 2), rate

    def _signed_force(self, phi: np.ndarray, rate: np.ndarray, s: np.ndarray, g: np.ndarray) -> np.ndarray:
        """(N, 2) ``f_d`` of the ``signed`` law: corner c reads phi and its SIGNED_FEATURES times
        sign(v_rel,c); phi (P, N/P, F), s (P, N/P, 1), g (P, order, 2, F + len(SIGNED_FEATURES)).
        Both corners' signed features go into one row ``[phi, phi_s sign_f, phi_s sign_r]``, each
        corner's gains zero on the other's: one ordered product per candidate and power of s."""
        p, m, nf = phi.shape
        ns = len(SIGNED_FEATURES)
        sign = np.sign(rate).reshape(p, m, 2)
        signed = phi[:, :, self.signed_columns]
        row = np.concatenate([phi, signed * sign[:, :, :1], signed * sign[:, :, 1:]], axis=2)
        wide = np.zeros((*g.shape[:3], nf + 2 * ns))
        wide[..., :nf] = g[..., :nf]
        wide[:, :, 0, nf:nf + ns], wide[:, :, 1, nf + ns:] = g[:, :, 0, nf:], g[:, :, 1, nf:]
        fd = sum(s ** k * np.stack([matmul_rows(row[q], wide[q, k]) for q in range(p)]) for k in range(g.shape[1]))
        return fd.reshape(p * m, 2)

    def levels(self, obs: np.ndarray, gains: np.ndarray | None = None) -> np.ndarray:
        """(N, 2) current fractions I / I_max (gains as in :meth:`desired_force`)."""
        fd, rate = self.desired_force(obs, gains)
        return passive_share(fd, rate)

    def _physical(self, obs: np.ndarray) -> np.ndarray:
        return self.current_max * self.levels(obs)

    def action_of_current(self, current: np.ndarray) -> np.ndarray:
        """(N, 2) float32 actions in [-1, 1] of the env for currents [A]."""
        return np.clip((np.asarray(current) - self._offset) / self._scale, -1.0, 1.0).astype(np.float32)

    def to_json(self) -> dict[str, Any]:
        """The law as plain numbers (what ``law.json`` holds)."""
        n_rates = self.road_rates + self.memory_rates
        scales = [s for _, s in FEATURE_NAMES] + [ROAD_RATE_SCALE] * n_rates + [1.0]
        out = {"features": feature_names(self.road_rates, self.memory_rates, self.signed),
               "feature_scales": scales + ([scales[i] for i in self.signed_columns] if self.signed else []),
               "road_rates": self.road_rates, "memory_rates": self.memory_rates,
               "speed_center": self.speed_center, "speed_half_range": self.speed_half_range,
               "gains": self.gains.tolist()}
        if self.signed:
            out["signed"] = True
        return out


def layout_env(env_id: str, env_kwargs: dict[str, Any]):
    """One env (its speed range dropped) to read the observation layout from."""
    return gym.make(env_id, **at_fixed_speed(env_kwargs))


def law_from_json(env, law: dict[str, Any], name: str = "structured") -> StructuredLaw:
    """A :class:`StructuredLaw` reading ``env``'s observations, from ``law.json`` contents."""
    return StructuredLaw(env, law["gains"], law["road_rates"], law["speed_center"], law["speed_half_range"],
                         name=name, memory_rates=law.get("memory_rates", 0), signed=law.get("signed", False))


def load_law(folder: str | os.PathLike) -> StructuredLaw:
    """The law saved in ``folder`` (``config.json`` and ``law.json``)."""
    folder = Path(folder)
    cfg = json.loads((folder / "config.json").read_text())
    env = layout_env(cfg["env_id"], cfg.get("env_kwargs", {}))
    try:
        return law_from_json(env.unwrapped, json.loads((folder / "law.json").read_text()), name=folder.name)
    finally:
        env.close()


def _start_law(name: str, env_id: str, env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """``law.json`` of the shipped law ``name``, which must read the same preview samples."""
    folder = policy_folder(name)
    if folder is None or not (folder / "law.json").exists():
        raise ValueError(f"law 'start' must name a structured law (agents/policies/<name>/law.json), got {name!r}")
    theirs = json.loads((folder / "config.json").read_text())
    layout = []
    for eid, kw in ((theirs["env_id"], theirs.get("env_kwargs", {})), (env_id, env_kwargs)):
        env = layout_env(eid, kw)
        try:
            points = env_config(env).preview
            layout.append((float(points[-1]) if len(points) else 0.0, len(points)))
        finally:
            env.close()
    if layout[0] != layout[1]:
        raise ValueError(f"law 'start' {name!r} reads preview (distance [m], points) {layout[0]}, "
                         f"the search {layout[1]}: the same feature names would mean other road samples")
    return json.loads((folder / "law.json").read_text())


def warm_gains(start: dict[str, Any], law: StructuredLaw) -> np.ndarray:
    """The gains of the law ``start`` (``law.json`` contents) in the feature layout of ``law``:
    features ``law`` lacks must have zero gains, features ``start`` lacks get zero gains."""
    if (start["speed_center"], start["speed_half_range"]) != (law.speed_center, law.speed_half_range):
        raise ValueError(f"law 'start' has speeds {start['speed_center']} +- {start['speed_half_range']} m/s, "
                         f"the search {law.speed_center} +- {law.speed_half_range} m/s")
    g_old = np.asarray(start["gains"], dtype=np.float64)
    names = feature_names(law.road_rates, law.memory_rates, law.signed)
    g = np.zeros_like(law.gains)
    if g_old.shape[0] > g.shape[0]:
        raise ValueError(f"law 'start' has order {g_old.shape[0]}, more than the search's {g.shape[0]}")
    for j, name in enumerate(start["features"]):
        if name in names:
            g[: g_old.shape[0], :, names.index(name)] = g_old[:, :, j]
        elif np.any(g_old[:, :, j]):
            raise ValueError(f"law 'start' reads {name!r}, which the search's law does not")
    return g


def start_steps(start: dict[str, Any] | None, law: StructuredLaw, sigma_start: float, sigma0: float) -> np.ndarray:
    """Per-gain multipliers of CMA-ES's first step ``sigma0`` (shape of ``law.gains``): the gains of
    features the start law reads (``law.json`` contents) move by ``sigma_start``, the others by sigma0;
    ``sigma_start`` 0 keeps the start law's gains fixed (the search then learns only the gains of
    the features it adds, an addition to the start law's force demand)."""
    if not isinstance(start, dict):
        raise ValueError(f"search 'sigma_start' needs a law 'start' naming a shipped law, got {start!r}")
    if not (sigma_start >= 0 and sigma0 > 0):
        raise ValueError(f"search 'sigma_start' must be >= 0 and 'sigma0' > 0, got {sigma_start} and {sigma0}")
    steps = np.ones_like(law.gains)
    names = feature_names(law.road_rates, law.memory_rates, law.signed)
    steps[: np.asarray(start["gains"]).shape[0], :, [names.index(n) for n in start["features"]]] = sigma_start / sigma0
    return steps


def _law_arena(cfg, popsize: int) -> RoadArena:
    """The common roads of ``cfg.search`` for ``popsize`` candidate laws."""
    s = cfg.search
    return RoadArena(cfg.env_id, cfg.env_kwargs, speeds=s["speeds"], realizations=int(s["realizations"]),
                     duration=float(s["duration"]), transient=float(s["transient"]), seed=int(s["seed"]),
                     popsize=popsize)


def _law_J(arena: RoadArena, law: StructuredLaw, gains: np.ndarray) -> np.ndarray:
    """(S, P, R) J of the laws with ``gains`` (P, ...) on the arena's roads."""
    return arena.J(lambda obs, _i: law.action_of_current(law.current_max * law.levels(obs.astype(np.float64), gains)))


def train_search(cfg, out: str | os.PathLike, *, timesteps: int | None = None, resume: bool = False,
                 progress: bool = True, seed: int | None = None) -> TrainResult:
    """The trainer of ``"algo": "cma-es"`` (:data:`agents.trainers.TRAINERS`): :func:`search` with
    ``timesteps`` counting generations."""
    return search(cfg, out, generations=timesteps, resume=resume, progress=progress, seed=seed)


def search(cfg, out: str | os.PathLike, *, generations: int | None = None,
           resume: bool = False, progress: bool = True, seed: int | None = None) -> TrainResult:
    """CMA-ES over the gains per ``cfg.law`` and ``cfg.search`` (a
    :class:`agents.config.TrainingConfig`); writes into ``out``.

    Writes ``law.json`` (the best gains so far, after every generation), ``config.json``,
    ``learning_curve.csv`` (env steps, wall time, held-out J as for the SB3 agents) and
    ``checkpoints/search.pkl`` (the CMA-ES state, to ``resume``).  Returns a TrainResult.
    """
    import cma
    from tqdm.auto import tqdm

    out = Path(out)
    law_cfg, s = cfg.law, cfg.search
    order, road_rates = int(law_cfg.get("order", 3)), int(law_cfg.get("road_rates", 0))
    memory_rates = int(law_cfg.get("memory_rates", 0))
    signed = law_cfg.get("signed", False)
    if isinstance(law_cfg.get("start"), str):        # a named law: its gains go into config.json
        saved = json.loads((out / "config.json").read_text()) if resume and (out / "config.json").exists() else {}
        start = saved.get("law", {}).get("start")
        if not isinstance(start, dict):
            start = _start_law(law_cfg["start"], cfg.env_id, cfg.env_kwargs)
        cfg = dataclasses.replace(cfg, law=dict(law_cfg, start=start))
    popsize, total = int(s["popsize"]), int(s["generations"] if generations is None else generations)
    if order < 1 or popsize < 2 or total < 1:
        raise ValueError(f"law 'order' >= 1, search 'popsize' >= 2 and 'generations' >= 1 are needed, "
                         f"got {order}, {popsize}, {total}")
    lo, hi = cfg.env_kwargs.get("speed_range", (min(s["speeds"]), max(s["speeds"])))
    cfg = dataclasses.replace(cfg, seed=int(cfg.seed if seed is None else seed))
    seed = cfg.seed
    (out / "checkpoints").mkdir(parents=True, exist_ok=True)
    write_atomic(out / "config.json", json.dumps(cfg.to_dict(), indent=2))
    env = layout_env(cfg.env_id, cfg.env_kwargs)
    try:
        law = StructuredLaw(env.unwrapped, start_gains(order, road_rates, memory_rates, signed), road_rates,
                            (lo + hi) / 2, (hi - lo) / 2, name=cfg.name or "structured",
                            memory_rates=memory_rates, signed=signed)
        if isinstance(cfg.law.get("start"), dict):
            law.gains = warm_gains(cfg.law["start"], law)
    finally:
        env.close()
    shape = law.gains.shape
    arena = _law_arena(cfg, popsize)
    ckpt = out / "checkpoints" / "search.pkl"
    if resume and ckpt.exists():
        state = pickle.loads(ckpt.read_bytes())
        es, ref, curve, wall0 = state["es"], state["ref"], state["curve"], state["wall_time"]
        best_f, law.gains = state["best"]
        np.random.set_state(state["rng"])            # cma samples from numpy's global generator
    else:
        ref = _law_J(arena, law, np.broadcast_to(law.gains, (popsize, *shape)))[:, 0, :]       # (S, R)
        opts = {"popsize": popsize, "seed": seed + 1, "verbose": -9}
        if "sigma_start" in s:                       # a smaller first step on the start law's own gains
            steps = start_steps(cfg.law.get("start"), law, float(s["sigma_start"]), float(s.get("sigma0", 0.3))).ravel()
            if np.any(steps == 0):
                opts["fixed_variables"] = {int(i): float(law.gains.ravel()[i]) for i in np.flatnonzero(steps == 0)}
            else:
                opts["CMA_stds"] = steps
        es = cma.CMAEvolutionStrategy(law.gains.ravel(), float(s.get("sigma0", 0.3)), opts)
        curve, wall0 = [], 0.0
        best_f = 1.0                                 # the starting law, by definition of the objective
        write_atomic(out / "law.json", json.dumps(law.to_json(), indent=1))
    every = cfg.eval.every
    t0 = time.perf_counter()

    def record(gen: int) -> None:
        curve.append({"generation": gen, "timesteps": float(gen * arena.steps_per_call),
                      "wall_time": wall0 + time.perf_counter() - t0, "J": held_out_J_of(law, cfg),
                      "objective": best_f})
        lines = ["generation,timesteps,wall_time,J,objective"] + [
            f"{c['generation']},{int(c['timesteps'])},{c['wall_time']:.1f},{c['J']:.6g},{c['objective']:.6g}"
            for c in curve]
        write_atomic(out / "learning_curve.csv", "\n".join(lines) + "\n")

    if every and not curve:
        record(0)
    bar = tqdm(total=total, initial=es.countiter, disable=not progress, desc="CMA-ES generations")
    try:
        while es.countiter < total:
            xs = es.ask()
            j = _law_J(arena, law, np.array(xs).reshape(popsize, *shape))
            es.tell(xs, np.mean(j / ref[:, None, :], axis=(0, 2)).tolist())
            if es.result.fbest < best_f:             # law.json: the best law evaluated so far
                best_f, law.gains = float(es.result.fbest), np.asarray(es.result.xbest).reshape(shape)
                write_atomic(out / "law.json", json.dumps(law.to_json(), indent=1))
            gen = es.countiter
            if every and (gen % every == 0 or gen == total):
                record(gen)
            write_atomic(ckpt, pickle.dumps({"es": es, "ref": ref, "curve": curve, "rng": np.random.get_state(),
                                              "best": (best_f, law.gains),
                                              "wall_time": wall0 + time.perf_counter() - t0}))
            bar.update(1)
            bar.set_postfix(objective=f"{best_f:.4f}")
    finally:
        bar.close()
        arena.close()
    wall = wall0 + time.perf_counter() - t0
    return TrainResult(out=out, timesteps=int(es.countiter * arena.steps_per_call), wall_time=wall,
                       curve=curve)
