"""Run the benchmark scripts the performance page shows and keep their outputs.

Each script of :data:`halfcar_gym.evaluation.performance.SCRIPTS` (and of ``OPTIONAL_SCRIPTS``
where the package it needs is installed; skipped with one line otherwise) runs in its own process with
``--json`` (pinned to one core if asked); its output is written, with the machine it ran on, to
``<out>/<script>.json`` as soon as it ends (atomically: an interrupted run keeps the finished
ones, and ``--only`` re-runs some).  Then ``halfcar-gym pages`` writes the page's table from
them.  Usage: ``python benchmarks/store.py [--out DIR] [--only NAME ...] [--pin-core K]``.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import subprocess
import sys
from pathlib import Path

from halfcar_gym.evaluation.pages import RESULTS_DIR
from halfcar_gym.evaluation.performance import FOLDER, OPTIONAL_SCRIPTS, SCRIPTS
from halfcar_gym.support.files import write_atomic

HERE = Path(__file__).resolve().parent


def cpu_name() -> str:
    """The CPU's model name (Linux), or the platform's processor string."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(HERE.parent / RESULTS_DIR / FOLDER),
                        help="folder of the stored outputs (default docs/results/performance)")
    parser.add_argument("--only", nargs="+", choices=(*SCRIPTS, *OPTIONAL_SCRIPTS), help="run these scripts only")
    parser.add_argument("--pin-core", type=int, default=None, help="run each script on this CPU only")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    from importlib.util import find_spec

    for name in args.only or (*SCRIPTS, *OPTIONAL_SCRIPTS):
        needs = OPTIONAL_SCRIPTS.get(name)
        if needs and find_spec(needs) is None:
            print(f"{name} skipped: needs {needs} (pip install {needs})")
            continue
        cmd = [sys.executable, str(HERE / f"{name}.py"), "--json"]
        if args.pin_core is not None:
            cmd = ["taskset", "-c", str(args.pin_core)] + cmd
        print(f"{name} ...", end=" ", flush=True)
        started = datetime.datetime.now(datetime.timezone.utc)
        run = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if run.returncode != 0:
            sys.exit(f"{name} failed:\n{run.stderr}")
        stored = {
            "script": f"benchmarks/{name}.py",
            "machine": {"cpu": cpu_name(), "cores": os.cpu_count(), "python": platform.python_version(),
                        "date": started.date().isoformat(),
                        "load_average_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None},
            "result": json.loads(run.stdout.strip().splitlines()[-1]),
        }
        write_atomic(out / f"{name}.json", json.dumps(stored, indent=1) + "\n")
        print(f"{(datetime.datetime.now(datetime.timezone.utc) - started).total_seconds():.0f} s")
    print(f"stored in {out}; now run: halfcar-gym pages")


if __name__ == "__main__":
    main()
