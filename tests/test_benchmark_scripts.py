"""No benchmark script rots: every script in ``benchmarks/`` runs, at its smallest size, to the end.

Each ``benchmarks/bench_*.py`` runs in its own process from the repository root, as a user
runs it, with ``--json`` and the flags that make it smallest (fewest repeats, decisions, cars,
shortest records; never ``--pin-core``); the test checks only that it exits with 0 and prints
one JSON object (the whole output, or its last line).  No timing value is checked: these runs
are far too short to mean anything, and the machine may be loaded.  ``store.py``, which runs
the scripts at full size and writes their outputs into ``docs/``, is only asked for ``--help``
(with ``--out`` in the test's temporary folder all the same); ``timing.py`` is the scripts'
helper module and runs with each of them.  No script writes files.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TIMEOUT = 300      # [s] per script; each takes a few seconds with the numba kernels cached

#: script -> the flags of its smallest run (besides --json)
SMALLEST = {
    "bench_analysis.py": ["--repeats", "1"],
    "bench_bound.py": ["--repeats", "1", "--duration", "0.5"],
    "bench_cold_start.py": ["--warm-only"],                               # the cold run compiles for a minute
    "bench_env.py": ["--repeats", "1", "--num-envs", "1"],
    "bench_family.py": ["--repeats", "1", "--inner", "10", "--num-envs", "2"],
    "bench_inference.py": ["--decisions", "100", "--batch", "1"],          # at least 100 decisions
    "bench_integrator.py": ["--quick", "--time-scale", "0.05", "--ref-refine", "2"],
    "bench_kernels.py": ["--repeats", "1", "--num-envs", "1"],
    "bench_limits.py": ["--repeats", "1", "--num-envs", "1"],
    "bench_mpc.py": ["--decisions", "100"],                               # at least 100 decisions
    "bench_render.py": ["--repeats", "1", "--frames", "1"],
    "bench_scheduled.py": ["--repeats", "1", "--num-envs", "1"],
    "bench_world.py": ["--repeats", "1", "--num-envs", "1", "--inner", "1"],
    "bench_zoo.py": ["--timesteps", "4096", "--short", "2048"],            # two PPO rollouts of 8 cars
}
#: scripts that need a package beyond the core: the [rl] extra (the SAC networks of
#: sac-scheduled-average), rl_zoo3 (not a dependency)
NEEDS = {"bench_scheduled.py": "stable_baselines3", "bench_zoo.py": "rl_zoo3"}


def _run(args: list[str]) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    return subprocess.run([sys.executable, *args], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=TIMEOUT)


def _json_object(stdout: str) -> dict:
    """The JSON object a script printed: its whole output (indented JSON) or its last line."""
    text = stdout.strip()
    assert text, "no output"
    try:
        out = json.loads(text)
    except json.JSONDecodeError:
        out = json.loads(text.splitlines()[-1])
    assert isinstance(out, dict), f"not a JSON object: {text[-300:]}"
    return out


def test_every_script_is_covered():
    scripts = {p.name for p in (ROOT / "benchmarks").glob("bench_*.py")}
    assert scripts == set(SMALLEST), "add each benchmark script to SMALLEST with its smallest flags"


@pytest.mark.parametrize("script", sorted(SMALLEST))
def test_script_runs(script):
    if script in NEEDS:
        pytest.importorskip(NEEDS[script])
    run = _run([f"benchmarks/{script}", "--json", *SMALLEST[script]])
    assert run.returncode == 0, f"{script} exited with {run.returncode}:\n{run.stderr[-3000:]}"
    _json_object(run.stdout)


def test_store_help(tmp_path):
    """store.py prints no JSON and writes into docs/ when it runs: only --help, out of the repository."""
    run = _run(["benchmarks/store.py", "--out", str(tmp_path), "--help"])
    assert run.returncode == 0, run.stderr[-3000:]
    assert "usage" in run.stdout
    assert not any(tmp_path.iterdir())
