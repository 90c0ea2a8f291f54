"""Accuracy, cost and robustness of the half car's integrators ("adaptive" and "fixed" RK4).

Four measurements, each printed as a table (``--json``: one JSON object):

* accuracy: J of Eq. (26) (paper weights) of the default 0.5 ms sub-step, adaptive and fixed,
  against a fixed-step reference with sub-steps ``--ref-refine`` times shorter (0.05 ms), on
  the same roads (the reference reads the same piecewise-linear profile, refined by linear
  interpolation) with the same currents, mean squares sampled at the same instants (the 0.5 ms
  grid);
* cost: CPU time of the adaptive kernel over the fixed one on the same roads and currents,
  measured in this process (best of ``--repeats``);
* divergence: blown-up cars in 20,000 control steps of 5 ms (10 cars x 2000 steps, a diverged
  car restarts on a new road) with currents drawn uniformly in [0, 1.5] A every control step,
  through :class:`halfcar_gym.physics.simulator.HalfCarBatch` with each integrator;
* classes: how physical each ISO 8608 class is for this model: rms dynamic tyre force over the
  static wheel load, the share of time a tyre would pull on the road (dynamic force beyond the
  static load: the wheel would leave the ground, which the linear tyre cannot), rms stroke.

Usage: ``python benchmarks/bench_integrator.py [--sections accuracy,cost,divergence,classes]
[--quick] [--time-scale F] [--ref-refine K] [--repeats R] [--json]``.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import dataclass

import numpy as np

from halfcar_gym.physics import kernels
from halfcar_gym.physics.metrics import weight_vector
from halfcar_gym.physics.params import ISO8608_CLASSES, MRDamperParams, RoadParams, VehicleParams
from halfcar_gym.physics.road import ou_profile
from halfcar_gym.physics.simulator import INTEGRATORS, HalfCarBatch, static_equilibrium

DT = 5e-4                    # default sub-step [s]
SUBSTEPS = 10                # sub-steps per 5 ms control step
GRAVITY = 9.80665            # standard gravity [m s^-2], for the static wheel loads
SECTIONS = ("accuracy", "cost", "divergence", "classes")
ALL_CLASSES = "ABCDEFGH"     # every ISO 8608 class, offered by the package or not


def road_params(name: str) -> RoadParams:
    """"paper" (alpha_r = 0.45 rad/m, sigma^2 = 3e-4 m^2) or an ISO 8608 class by letter.

    A class the package refuses (G, H) is measured here all the same: ISO 8608's G_d(n0), and
    with it sigma^2, grows by 4 from one class to the next.
    """
    if name == "paper":
        return RoadParams()
    if name in ISO8608_CLASSES:
        return RoadParams.iso8608(name)
    last = max(ISO8608_CLASSES)
    rough = RoadParams.iso8608(last)
    return rough.replace(variance=rough.variance * 4.0 ** (ALL_CLASSES.index(name) - ALL_CLASSES.index(last)))


def road_grids(road: RoadParams, speed: float, n_cars: int, n_points: int, seed: int) -> np.ndarray:
    """(n_cars, n_points) OU profiles spaced ``speed * DT`` apart, one seed child per car [m]."""
    rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(n_cars)]
    return np.array([ou_profile(r, n_points, speed * DT, road) for r in rngs])


def wheel_loads(veh: VehicleParams) -> np.ndarray:
    """Static tyre loads (front, rear) [N]: the body's weight shared by the axles plus the wheels'."""
    return GRAVITY * np.array([veh.sprung_mass * veh.b / veh.wheelbase + veh.unsprung_mass_front,
                               veh.sprung_mass * veh.a / veh.wheelbase + veh.unsprung_mass_rear])


@dataclass
class Record:
    """What :func:`simulate` measured, per car: metrics sampled every DT after the transient."""

    mean_sq: np.ndarray      # (N, 8) mean squares [SI^2]
    lift_off: np.ndarray     # (N, 2) share of samples in which the tyre would pull (wheel off the ground)
    beyond: np.ndarray       # (N, 2) share of samples with |dynamic tyre force| > static load
    max_stroke: np.ndarray   # (N,) largest |stroke| of either axle [m]
    diverged: np.ndarray     # (N,)
    cpu: float               # CPU time of the kernel calls [s]

    def J(self) -> float:
        """Eq. (26) with the paper's weights from the pooled mean squares of the finite cars."""
        ok = ~self.diverged
        return float(self.mean_sq[ok].mean(axis=0) @ weight_vector()) if ok.any() else math.nan


def simulate(grids: np.ndarray, speed: float, currents, stiff_step: float, n_trans: int, n_rec: int,
             refine: int = 1, per_call: int = 1) -> Record:
    """Drive :func:`kernels.advance` over ``grids`` (profiles spaced speed * DT) from static rest.

    ``currents(k)`` gives the (N, 2) currents [A] of base step k (held for it);
    ``refine`` > 1 integrates with sub-steps DT / refine on the profile refined by linear
    interpolation (the same road).  The metrics are sampled at the end of every ``per_call``
    base steps (1: every DT).
    """
    veh, dmp = VehicleParams(), MRDamperParams()
    n, m = grids.shape
    p = np.tile(kernels.pack_params(veh, dmp, dmp), (n, 1))     # the kernel reads each car's parameters
    lag = veh.wheelbase / (speed * DT)
    i0 = int(math.ceil(lag)) + 2
    if n_trans + n_rec + i0 + 2 > m:
        raise ValueError("road grids too short for the record")
    if refine > 1:
        fine = np.linspace(0.0, m - 1.0, (m - 1) * refine + 1)
        grids = np.array([np.interp(fine, np.arange(m), g) for g in grids])
    x = np.zeros((n, kernels.N_STATES))
    for c in range(n):
        row = grids[c]
        k = i0 * refine - int(math.floor(lag * refine)) - 1
        fr = lag * refine - math.floor(lag * refine)
        hr = row[k] + (1.0 - fr) * (row[k + 1] - row[k])
        q = static_equilibrium(veh, dmp.k2, dmp.k2, row[i0 * refine], hr)
        x[c, [0, 2, 4, 6]] = q
        x[c, 8], x[c, 10] = q[2], q[3]
    cur = np.zeros((n, 2))
    act = np.zeros((n, 2))
    clipped = np.zeros(n, dtype=bool)
    ms = np.zeros((n, kernels.N_METRICS))
    last = np.zeros((n, kernels.N_METRICS))
    div = np.zeros(n, dtype=bool)
    low, high = np.zeros(2), np.full(2, dmp.current_max)
    lags = np.full(n, lag * refine)
    ones = np.ones(2)
    loads = wheel_loads(veh)
    tyres = np.array([veh.tire_front, veh.tire_rear])
    acc = np.zeros((n, kernels.N_METRICS))
    lifted = np.zeros((n, 2))
    beyond = np.zeros((n, 2))
    peak = np.zeros(n)
    samples = 0
    cpu = 0.0
    h = DT / refine
    for k in range(0, n_trans + n_rec, per_call):
        a = np.ascontiguousarray(currents(k), dtype=float)
        t = time.process_time()
        kernels.advance(x, cur, a, low, high, act, clipped, p, kernels.SEMI_ACTIVE, grids,
                        (i0 + k) * refine, lags, per_call * refine, h, ones, ms, last, div, 100.0, stiff_step,
                        kernels.NO_LIFT_OFF)
        cpu += time.process_time() - t
        if k + per_call > n_trans:
            with np.errstate(invalid="ignore"):
                acc += last * last
                force = tyres * last[:, 4:6]                  # dynamic tyre force, positive pulling [N]
                lifted += force > loads
                beyond += np.abs(force) > loads
                peak = np.fmax(peak, np.abs(last[:, 2:4]).max(axis=1))
            samples += 1
    return Record(acc / samples, lifted / samples, beyond / samples, peak, div.copy(), cpu)


def constant(n: int, value: float):
    """The same currents [A] front and rear for every step."""
    a = np.full((n, 2), value)
    return lambda k: a


def random_currents(n: int, seed: int, hold: int = SUBSTEPS):
    """Currents uniform in [0, 1.5] A, new every ``hold`` base steps, a fixed sequence per seed."""
    rng = np.random.default_rng(seed)
    table: list[np.ndarray] = []

    def draw(k: int) -> np.ndarray:
        while len(table) <= k // hold:
            table.append(rng.uniform(0.0, 1.5, size=(n, 2)))
        return table[k // hold]
    return draw


SETTINGS = {"0 A": lambda n: constant(n, 0.0), "1.5 A": lambda n: constant(n, 1.5),
            "random": lambda n: random_currents(n, 7)}


def accuracy(speeds, classes, n_cars, t_trans, t_rec, refine) -> list[dict]:
    """J of the 0.5 ms adaptive and fixed paths against the fine fixed-step reference."""
    rows = []
    n_trans, n_rec = int(round(t_trans / DT)), max(1, int(round(t_rec / DT)))
    for cls in classes:
        for v in speeds:
            grids = road_grids(road_params(cls), v, n_cars, n_trans + n_rec + int(8 / (v * DT)) + 8, seed=11)
            for setting, make in SETTINGS.items():
                ref = simulate(grids, v, make(n_cars), 0.0, n_trans, n_rec, refine=refine)
                row = {"road": cls, "speed": v, "currents": setting, "J_ref": ref.J(),
                       "ref_diverged": int(ref.diverged.sum())}
                for name, stiff in INTEGRATORS.items():
                    r = simulate(grids, v, make(n_cars), stiff, n_trans, n_rec)
                    row[f"J_{name}"] = r.J()
                    row[f"err_{name}"] = r.J() / ref.J() - 1.0
                    row[f"diverged_{name}"] = int(r.diverged.sum())
                rows.append(row)
    return rows


def cost(cases, n_cars, t_rec, repeats) -> list[dict]:
    """CPU time of whole records, adaptive over fixed, same roads and currents, this process."""
    rows = []
    n_rec = max(1, int(round(t_rec / DT)))
    for cls, v, setting in cases:
        grids = road_grids(road_params(cls), v, n_cars, n_rec + int(8 / (v * DT)) + 8, seed=3)
        times = {}
        for name, stiff in INTEGRATORS.items():
            best = math.inf
            for _ in range(repeats):
                r = simulate(grids, v, SETTINGS[setting](n_cars), stiff, 0, n_rec, per_call=SUBSTEPS)
                best = min(best, r.cpu)
            times[name] = best
        rows.append({"road": cls, "speed": v, "currents": setting,
                     "fixed_us_per_car_step": times["fixed"] / (n_cars * n_rec) * 1e6 * SUBSTEPS,
                     "adaptive_us_per_car_step": times["adaptive"] / (n_cars * n_rec) * 1e6 * SUBSTEPS,
                     "ratio": times["adaptive"] / times["fixed"]})
    return rows


def count_divergences(road: RoadParams, speed: float, integrator: str, n_cars: int = 10,
                      steps: int = 2000, seed: int = 0) -> int:
    """Blow-ups in n_cars x steps control steps of random currents; a blown-up car restarts."""
    b = HalfCarBatch(n_cars, road=road, dt=DT, substeps=SUBSTEPS, min_speed=speed, integrator=integrator, threads=1)
    ss = np.random.SeedSequence(seed)
    b.reset(speed, [np.random.default_rng(s) for s in ss.spawn(n_cars)])
    arng = np.random.default_rng(seed + 1)
    count = 0
    for _ in range(steps):
        res = b.step(arng.uniform(0.0, 1.5, size=(n_cars, 2)))
        if res.diverged.any():
            mask = res.diverged.copy()
            count += int(mask.sum())
            b.reset(speed, [np.random.default_rng(s) for s in ss.spawn(n_cars)], mask=mask)
    return count


def divergence(cases, steps) -> list[dict]:
    rows = []
    for cls, v in cases:
        row = {"road": cls, "speed": v, "control_steps": 10 * steps}
        for name in INTEGRATORS:
            row[name] = count_divergences(road_params(cls), v, name, steps=steps)
        rows.append(row)
    return rows


_CLASS_KEYS = ("tyre_force_rms_over_load_front", "tyre_force_rms_over_load_rear", "beyond_load_share_front",
               "beyond_load_share_rear", "lift_off_share_front", "lift_off_share_rear", "stroke_rms_front",
               "stroke_rms_rear", "stroke_max")


def classes(speeds, n_cars, t_trans, t_rec) -> list[dict]:
    """Tyre-force and stroke statistics of every ISO 8608 class (adaptive integrator)."""
    veh = VehicleParams()
    loads = wheel_loads(veh)
    tyres = np.array([veh.tire_front, veh.tire_rear])
    n_trans, n_rec = int(round(t_trans / DT)), max(1, int(round(t_rec / DT)))
    rows = []
    for cls in ALL_CLASSES:
        for v in speeds:
            grids = road_grids(road_params(cls), v, n_cars, n_trans + n_rec + int(8 / (v * DT)) + 8, seed=5)
            for setting in ("0 A", "1.5 A"):
                r = simulate(grids, v, SETTINGS[setting](n_cars), kernels.STIFF_STEP, n_trans, n_rec)
                ok = ~r.diverged
                row = {"road": cls, "speed": v, "currents": setting, "diverged": int(r.diverged.sum())}
                if not ok.any():          # every car left the state bound (100 SI units)
                    rows.append(dict.fromkeys(_CLASS_KEYS, math.nan) | row)
                    continue
                rms = np.sqrt(r.mean_sq[ok].mean(axis=0))
                tyre_ratio = tyres * rms[4:6] / loads
                rows.append(row | {
                             "tyre_force_rms_over_load_front": float(tyre_ratio[0]),
                             "tyre_force_rms_over_load_rear": float(tyre_ratio[1]),
                             "beyond_load_share_front": float(r.beyond[ok, 0].mean()),
                             "beyond_load_share_rear": float(r.beyond[ok, 1].mean()),
                             "lift_off_share_front": float(r.lift_off[ok, 0].mean()),
                             "lift_off_share_rear": float(r.lift_off[ok, 1].mean()),
                             "stroke_rms_front": float(rms[2]), "stroke_rms_rear": float(rms[3]),
                             "stroke_max": float(r.max_stroke[ok].max())})
    return rows


def _print_table(title: str, rows: list[dict], cols: list[tuple[str, str, str]]) -> None:
    print(f"\n{title}")
    print("  ".join(f"{h:>{len(h) if len(h) > 8 else 8}}" for _, h, _ in cols))
    for r in rows:
        cells = []
        for key, h, fmt in cols:
            w = len(h) if len(h) > 8 else 8
            val = r[key]
            cells.append(f"{val if isinstance(val, str) else format(val, fmt):>{w}}")
        print("  ".join(cells))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sections", default=",".join(SECTIONS),
                        help=f"comma-separated subset of {SECTIONS} (default: all)")
    parser.add_argument("--quick", action="store_true", help="fewer roads and shorter records (a smoke run)")
    parser.add_argument("--time-scale", type=float, default=1.0,
                        help="multiply every transient, record and divergence-run length (the --quick ones with "
                             "--quick) by this (default 1)")
    parser.add_argument("--ref-refine", type=int, default=10,
                        help="reference sub-step = 0.5 ms / this (default 10: 0.05 ms)")
    parser.add_argument("--repeats", type=int, default=3, help="timing repeats, best kept (default 3)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    sections = [s.strip() for s in args.sections.split(",") if s.strip()]
    unknown = set(sections) - set(SECTIONS)
    if unknown:
        parser.error(f"--sections must be a subset of {SECTIONS}, got {sorted(unknown)}")
    if args.ref_refine < 2:
        parser.error(f"--ref-refine must be an integer >= 2, got {args.ref_refine}")
    if not args.time_scale > 0:
        parser.error(f"--time-scale must be > 0, got {args.time_scale}")
    q, f = args.quick, args.time_scale
    out: dict[str, list[dict]] = {}
    if "accuracy" in sections:
        out["accuracy"] = accuracy((10.0, 30.0), ("C", "E"), 2 if q else 8, f * (1.0 if q else 5.0),
                                   f * (2.0 if q else 20.0), args.ref_refine)
    if "cost" in sections:
        out["cost"] = cost([("paper", 10.0, "random"), ("paper", 10.0, "0 A"), ("E", 30.0, "random")],
                           4 if q else 16, f * (2.0 if q else 10.0), 1 if q else args.repeats)
    if "divergence" in sections:
        out["divergence"] = divergence([("E", 30.0), ("paper", 50.0)], max(1, round(f * (200 if q else 2000))))
    if "classes" in sections:
        out["classes"] = classes((1.0, 10.0, 30.0, 50.0), 2 if q else 8, f * (2.0 if q else 5.0),
                                 f * (4.0 if q else 20.0))
    if args.json:
        print(json.dumps(out))
        return
    if "accuracy" in out:
        _print_table(f"J (Eq. 26, paper weights) against a {DT / args.ref_refine * 1e3:g} ms fixed-step reference, "
                     "same roads", out["accuracy"],
                     [("road", "road", ""), ("speed", "V [m/s]", ".0f"), ("currents", "currents", ""),
                      ("J_ref", "J_ref", ".5g"), ("err_adaptive", "adaptive err", "+.3%"),
                      ("err_fixed", "fixed err", "+.3%"), ("diverged_fixed", "fixed div", "d")])
    if "cost" in out:
        _print_table("CPU time per car and 5 ms control step, adaptive over fixed (same process)", out["cost"],
                     [("road", "road", ""), ("speed", "V [m/s]", ".0f"), ("currents", "currents", ""),
                      ("fixed_us_per_car_step", "fixed [us]", ".3f"),
                      ("adaptive_us_per_car_step", "adaptive [us]", ".3f"), ("ratio", "ratio", ".3f")])
    if "divergence" in out:
        _print_table("Blown-up cars, random currents in [0, 1.5] A new every 5 ms", out["divergence"],
                     [("road", "road", ""), ("speed", "V [m/s]", ".0f"), ("control_steps", "control steps", "d"),
                      ("fixed", "fixed", "d"), ("adaptive", "adaptive", "d")])
    if "classes" in out:
        _print_table("ISO 8608 classes: dynamic tyre force over static load, lift-off share, strokes",
                     out["classes"],
                     [("road", "road", ""), ("speed", "V [m/s]", ".0f"), ("currents", "currents", ""),
                      ("tyre_force_rms_over_load_front", "Ft/W front", ".3f"),
                      ("tyre_force_rms_over_load_rear", "Ft/W rear", ".3f"),
                      ("beyond_load_share_front", "|Ft|>W front", ".1%"),
                      ("beyond_load_share_rear", "|Ft|>W rear", ".1%"),
                      ("lift_off_share_front", "lift-off front", ".1%"),
                      ("lift_off_share_rear", "lift-off rear", ".1%"),
                      ("stroke_rms_front", "stroke rms f [m]", ".4f"),
                      ("stroke_rms_rear", "stroke rms r [m]", ".4f"),
                      ("stroke_max", "stroke max [m]", ".3f"), ("diverged", "diverged", "d")])


if __name__ == "__main__":
    main()
