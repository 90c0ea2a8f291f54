"""Env-steps per second of PPO trained by rl_zoo3 and by the package's trainer, in one run.

The same configuration (``agents/configs/ppo-preview.json``: 8 cars, the same hyper-parameters,
observations normalised by VecNormalize; held-out evaluations and checkpoints off) is trained
from the command line, each way twice, for ``--short`` and ``--timesteps`` environment steps:

* by the RL Baselines3 Zoo from its hyper-parameter file ``agents/zoo/ppo.yml``
  (``agents.zoo``), which builds the 8 cars as single environments in a DummyVecEnv (its
  default) or a SubprocVecEnv (``--vec-env subproc``);
* by ``halfcar-gym train --config``, stable-baselines3 on the native vector environment (every
  car in one compiled call).

The rate is the steps between the two runs over the time between them, so that start-up
(imports, environment and model creation, saving) cancels.  Both include PPO's updates, the same
in both.  Needs ``rl_zoo3`` (``pip install rl_zoo3``; not a dependency of the package).  Usage:
``python benchmarks/bench_zoo.py [--timesteps N] [--short M] [--json]``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIG = "ppo-preview"


def _config(folder: Path) -> tuple[dict, Path]:
    from halfcar_gym.agents.config import CONFIG_DIR

    cfg = json.loads((CONFIG_DIR / f"{CONFIG}.json").read_text())
    cfg["eval"]["every"] = 0
    cfg["checkpoint_every"] = 0
    path = folder / f"{CONFIG}.json"
    path.write_text(json.dumps(cfg))
    return cfg, path


def _timed(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=True)
    return time.perf_counter() - t0


def commands(folder: Path, steps: int) -> dict[str, list[str]]:
    """The three ways to train :data:`CONFIG` for ``steps`` environment steps."""
    from halfcar_gym.agents.config import training_config
    from halfcar_gym.agents.zoo import zoo_command

    cfg, path = _config(folder)
    zoo = [sys.executable, *zoo_command(training_config(cfg), steps)[1:], "--eval-freq", "-1"]
    return {"package": [sys.executable, "-m", "halfcar_gym", "train", "--config", str(path), "--timesteps",
                        str(steps), "--out", str(folder / f"package-{steps}")],
            "zoo_dummy": [*zoo, "--vec-env", "dummy", "-f", str(folder / f"dummy-{steps}")],
            "zoo_subproc": [*zoo, "--vec-env", "subproc", "-f", str(folder / f"subproc-{steps}")]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--timesteps", type=int, default=40960, help="environment steps of the long run (default 40960)")
    ap.add_argument("--short", type=int, default=4096, help="environment steps of the short run (default 4096)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args()
    if not 0 < args.short < args.timesteps:
        ap.error("--short must lie in (0, --timesteps)")
    res = {"config": CONFIG, "timesteps": args.timesteps, "short": args.short}
    with tempfile.TemporaryDirectory() as tmp:
        short, long = commands(Path(tmp), args.short), commands(Path(tmp), args.timesteps)
        for way in short:
            dt = _timed(long[way]) - _timed(short[way])
            res[f"{way}_env_steps_per_s"] = (args.timesteps - args.short) / dt
    res["package_over_zoo_dummy"] = res["package_env_steps_per_s"] / res["zoo_dummy_env_steps_per_s"]
    res["package_over_zoo_subproc"] = res["package_env_steps_per_s"] / res["zoo_subproc_env_steps_per_s"]
    if args.json:
        print(json.dumps(res))
        return
    for k, v in res.items():
        print(f"{k}: {v:.4g}" if isinstance(v, float) else f"{k}: {v}")


if __name__ == "__main__":
    main()
