"""The performance page's numbers: tables written from the stored outputs of ``benchmarks/``.

``python benchmarks/store.py`` runs the benchmark scripts with ``--json`` on the machine at hand
and keeps each output as ``docs/results/performance/<script>.json`` (with the machine it ran on).
:func:`performance_table` and :func:`performance_summary` turn those files into the table of
``docs/performance.md`` and the README's performance sentence (generated blocks
``performance/table`` and ``performance/summary``, :mod:`halfcar_gym.evaluation.pages`).

Every speed is shown against gymnasium's ``Pendulum-v1`` step timed in the same process, the
figure that carries over between machines; CPU time of the benchmarking process throughout.
The targets were set as absolute times on a machine whose Pendulum-v1 step took
:data:`TARGET_PENDULUM_US`; they are shown as the ratios they meant there.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["FOLDER", "SCRIPTS", "OPTIONAL_SCRIPTS", "TARGET_PENDULUM_US", "performance_table",
           "performance_summary"]

#: the folder under ``docs/results`` that holds the stored benchmark outputs
FOLDER = "performance"
#: the scripts of ``benchmarks/`` whose ``--json`` outputs the page shows, in the order they run
SCRIPTS = ("bench_kernels", "bench_env", "bench_world", "bench_analysis", "bench_bound", "bench_cold_start",
           "bench_inference", "bench_family", "bench_limits")
#: scripts whose outputs the page shows when stored: they need a package the project does not
#: depend on (``bench_zoo``: rl_zoo3)
OPTIONAL_SCRIPTS = {"bench_zoo": "rl_zoo3"}
#: Pendulum-v1's step [us] on the machine where the absolute targets were set
TARGET_PENDULUM_US = 10.0


def _load(folder: Path) -> dict[str, dict[str, Any]]:
    found = {}
    for name in SCRIPTS:
        path = folder / f"{name}.json"
        if not path.is_file():
            raise ValueError(f"{path} is missing: run python benchmarks/store.py")
        found[name] = json.loads(path.read_text())
    for name in OPTIONAL_SCRIPTS:
        path = folder / f"{name}.json"
        if path.is_file():
            found[name] = json.loads(path.read_text())
    return found


def _per_pendulum(rate: float, pendulum_us: float) -> float:
    """Work items per Pendulum-v1 step at ``rate`` items per second."""
    return rate * pendulum_us * 1e-6


def _rows(r: dict[str, dict[str, Any]]) -> list[tuple[str, str, str, str]]:
    k, e, w, a, b, c, d, f, lim = (r[n]["result"] for n in SCRIPTS)
    z = r.get("bench_zoo", {}).get("result")
    by = {row["policy"]: row for row in d["policies"]}
    fast, mpc = by["learned-fast"], by["mpc-preview"]
    pk = k["pendulum_step_us"]
    tp = TARGET_PENDULUM_US
    n = e["num_envs"]
    return [
        ("one control step (10 RK4 sub-steps) of one car, kernel", f"{k['kernel_control_step_us']:.1f} us",
         f"{k['kernel_control_step_over_pendulum']:.2f} x", f"<= {5.0 / tp:.1f} x (5 us)"),
        ("one control step through `HalfCarBatch.step`", f"{k['batch1_control_step_us']:.1f} us",
         f"{k['batch1_control_step_over_pendulum']:.2f} x", ""),
        ("batch kernel, N = 256: vehicle-sub-steps", f"{k['kernel_vehicle_substeps_per_s']:.3g} /s",
         f"{_per_pendulum(k['kernel_vehicle_substeps_per_s'], pk):.0f} per step",
         f">= {_per_pendulum(1e7, tp):.0f} per step (1e7 /s)"),
        ("the same with road generation", f"{k['batch_with_road_vehicle_substeps_per_s']:.3g} /s",
         f"{_per_pendulum(k['batch_with_road_vehicle_substeps_per_s'], pk):.0f} per step", ""),
        ("`gym.make(\"halfcar_gym/HalfCarMR-v0\")` step, default settings", f"{e['mr_make_step_us_cpu']:.1f} us",
         f"{e['mr_step_over_pendulum_cpu']:.2f} x", "<= 1.5 x"),
        ("`gym.make(\"halfcar_gym/HalfCarActive-v0\")` step", f"{e['active_make_step_us_cpu']:.1f} us",
         f"{e['active_step_over_pendulum_cpu']:.2f} x", ""),
        (f"native vector env HalfCarMR-v0, N = {n}: env-steps",
         f"{e['mr_vector_env_steps_per_s_cpu']:.3g} /s",
         f"{e['mr_vector_env_steps_per_pendulum_step_cpu']:.1f} per step",
         f">= {_per_pendulum(5e5, tp):.0f} per step (5e5 /s)"),
        (f"native vector env HalfCarActive-v0, N = {n}", f"{e['active_vector_env_steps_per_s_cpu']:.3g} /s",
         f"{e['active_vector_env_steps_per_pendulum_step_cpu']:.1f} per step", ""),
        (f"HalfCarMR-v0 through the SB3 `VecEnv` adapter, N = {n}", f"{e['mr_sb3_adapter_env_steps_per_s_cpu']:.3g} /s",
         f"{e['mr_sb3_adapter_env_steps_per_pendulum_step_cpu']:.1f} per step "
         f"({e['mr_sb3_adapter_lean_info_env_steps_per_pendulum_step_cpu']:.1f} without per-car info)", ""),
        *([(f"native vector env HalfCarMR-v0, N = {n}, on {e['threads']} threads over one (wall clock)",
             f"{e['mr_vector_threads_speedup_wall']:.2f} x", "", f">= {0.9 * e['threads']:.2g} x")]
          if "mr_vector_threads_speedup_wall" in e else []),
        ("`QuarterCarMR-v0` step over `HalfCarMR-v0`'s (`bench_family.py`, in turns)",
         f"{f['quarter_over_half_cpu']:.2f} x", f"{f['quarter_over_pendulum_cpu']:.2f} x", "<= 1 x"),
        ("`FullCarMR-v0` step over `HalfCarMR-v0`'s: isotropic (default) / independent / identical tracks",
         f"{f['full isotropic_over_half_cpu']:.2f} / {f['full independent_over_half_cpu']:.2f} / "
         f"{f['full identical_over_half_cpu']:.2f} x", f"{f['full isotropic_over_pendulum_cpu']:.2f} x (isotropic)",
         "<= 1.5 x"),
        (f"physical limits on (end stops, unilateral tyres) over off: single env MR / Active, vector env MR "
         f"(N = {lim['num_envs']})", f"{lim['single MR']['ratio']:.2f} / {lim['single active']['ratio']:.2f} / "
         f"{lim['vector MR']['ratio']:.2f} x", "", "<= 1.2 x"),
        ("single env step with every world option on, over nominal (MR / Active)",
         f"{w['HalfCarMR-v0 all on over nominal_cpu']:.2f} / {w['HalfCarActive-v0 all on over nominal_cpu']:.2f} x",
         "", "<= 1.2 x"),
        (f"vector env (N = {w['num_envs']}) with every world option on, over nominal",
         f"{w['HalfCarMR-v0 vector all on over nominal_cpu']:.2f} / "
         f"{w['HalfCarActive-v0 vector all on over nominal_cpu']:.2f} x", "", "<= 1.2 x"),
        ("one equivalent linearization (10 m/s, 0.5 / 0.5 A)", f"{1e3 * a['one_solve_s']:.1f} ms",
         f"{a['one_solve_over_pendulum']:.3g} x", f"< {5e3 / tp:.0f} x (5 ms)"),
        ("48 speeds x 2 current pairs, warm-started", f"{a['sweep_48_speeds_2_current_pairs_s']:.2f} s",
         f"{a['sweep_over_pendulum']:.3g} x", f"< {5e5 / tp:.3g} x (0.5 s)"),
        ("clairvoyant bound, one 12 s road at 10 m/s (2 starts, 50 iterations each)", f"{b['road_s']:.2f} s",
         f"{b['road_over_pendulum_step']:.3g} x", f"<= {2e6 / tp:.3g} x (2 s)"),
        ("the same as before (4 starts, up to 1500 iterations), in the same run", f"{b['road_s_before']:.2f} s",
         f"{b['road_speedup_over_before']:.1f} x the new time; the new J {100 * (b['J_bound_over_before'] - 1):+.3f} %",
         ""),
        ("`learned-fast`: one decision, one car per call", f"{fast['one_median_us_cpu']:.1f} us",
         f"{fast['one_over_pendulum_cpu']:.2f} x; 1/{mpc['one_median_us_cpu'] / fast['one_median_us_cpu']:.0f} of "
         f"`mpc-preview`'s {mpc['one_median_us_cpu']:.0f} us", "<= 1/10 of `mpc-preview`'s"),
        (f"`learned-fast`: one decision per car, {fast['batch']} cars per call",
         f"{fast['batch_median_us_cpu']:.1f} us",
         f"{fast['batch_over_pendulum_cpu']:.2f} x", f"<= {10.0 / tp:.1f} x (10 us)"),
        *([("PPO training (`ppo-preview`, 8 cars), env-steps: the package's trainer / rl_zoo3 with DummyVecEnv "
             "/ with SubprocVecEnv (`bench_zoo.py`, updates included)",
             f"{z['package_env_steps_per_s']:.0f} / {z['zoo_dummy_env_steps_per_s']:.0f} / "
             f"{z['zoo_subproc_env_steps_per_s']:.0f} /s", "", "")] if z else []),
        ("first `gym.make` + reset + step in a fresh process, numba's cache empty (wall clock)",
         f"{c['cold']['total_s']:.1f} s", f"{c['cold']['total_s'] / c['warm']['total_s']:.0f} x a filled cache's "
         f"{c['warm']['total_s']:.1f} s", "<= 5 s"),
    ]


def performance_table(folder: str | Path) -> str:
    """The Markdown table of the stored benchmark outputs in ``folder``, with the machine they ran on."""
    r = _load(Path(folder))
    lines = ["| what | measured | against Pendulum-v1 | target |", "|---|---|---|---|"]
    lines += [f"| {what} | {got} | {ratio} | {target} |" for what, got, ratio, target in _rows(r)]
    machines = sorted({_machine(v) for v in r.values()})
    lines += ["", f"Pendulum-v1's step took {r['bench_env']['result']['pendulum_make_step_us_cpu']:.1f} us in "
              f"`bench_env.py`; measured on {'; '.join(machines)}."]
    return "\n".join(lines) + "\n"


def performance_summary(folder: str | Path) -> str:
    """The README's sentence on performance, from the stored benchmark outputs in ``folder``."""
    r = _load(Path(folder))
    k, e = r["bench_kernels"]["result"], r["bench_env"]["result"]
    per = e["mr_vector_env_steps_per_pendulum_step_cpu"]
    return (f"One control step of one car costs {k['kernel_control_step_over_pendulum']:.2f} Pendulum-v1 steps "
            f"in the kernel and {e['mr_step_over_pendulum_cpu']:.2f} through `gym.make`; the native vector "
            f"environment makes {per:.1f} env-steps in the time of one Pendulum-v1 step with "
            f"{e['num_envs']} cars on one core.\n")


def _machine(stored: dict[str, Any]) -> str:
    m = stored.get("machine", {})
    return f"{m.get('cpu', 'an unnamed CPU')} ({m.get('date', 'undated')})"


#: the generated blocks ``performance/<what>`` of the pages
BLOCKS: dict[str, Callable[[str | Path], str]] = {"table": performance_table, "summary": performance_summary}
