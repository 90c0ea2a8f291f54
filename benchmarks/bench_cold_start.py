"""The wait before the first environment step: a fresh process, with numba's cache empty (as after an
installation) and then filled.

Each run is a new interpreter that imports halfcar_gym, makes ``HalfCarMR-v0``, resets and steps
it once, timing each part by the wall clock, and reports whether the compile notice
(:mod:`halfcar_gym.support.compiling`) reached stderr.  The cold run uses an empty
``NUMBA_CACHE_DIR`` (every kernel compiles), the warm run the same folder afterwards (every
kernel loads).  Target: a cold first step within 5 s on an idle machine, hence the 1-minute load
average in the output.  ``--warm-only`` skips the cold run and uses numba's usual cache.  Usage:
``python benchmarks/bench_cold_start.py [--json] [--warm-only]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile

CHILD = """
import json, time
t0 = time.perf_counter()
import gymnasium as gym, numpy as np
import halfcar_gym
t1 = time.perf_counter()
env = gym.make("halfcar_gym/HalfCarMR-v0")
env.reset(seed=0)
t2 = time.perf_counter()
env.step(np.zeros(2, dtype=np.float32))
t3 = time.perf_counter()
print(json.dumps({"import_s": t1 - t0, "make_reset_s": t2 - t1, "first_step_s": t3 - t2, "total_s": t3 - t0}))
"""


def run(cache_dir: str | None) -> dict:
    env = dict(os.environ)
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = cache_dir
    out = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True, env=env, check=True)
    from halfcar_gym.support.compiling import NOTICE

    return {**json.loads(out.stdout.splitlines()[-1]), "notice": NOTICE in out.stderr}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--warm-only", action="store_true", help="only the run with numba's usual (filled) cache")
    args = parser.parse_args()
    res: dict = {"load_average_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None}
    if args.warm_only:
        res["warm"] = run(None)
    else:
        with tempfile.TemporaryDirectory() as cache:
            res["cold"] = run(cache)
            res["warm"] = run(cache)
    if args.json:
        print(json.dumps(res))
        return
    print(f"load average {res['load_average_1min']}")
    for name in ("cold", "warm"):
        if name in res:
            r = res[name]
            print(f"{name:5s} import {r['import_s']:.2f} s, make + reset {r['make_reset_s']:.2f} s, first step "
                  f"{r['first_step_s']:.2f} s, in all {r['total_s']:.2f} s; compile notice: {r['notice']}")


if __name__ == "__main__":
    main()
