"""Env-steps per second of PPO trained by rl_zoo3 and by the package's trainer, in one run.

The same configuration (``agents/configs/ppo-preview.json``: 8 cars, the same hyper-parameters,
observations normalised by VecNormalize) is trained for ``--timesteps`` environment steps:

* by the RL Baselines3 Zoo from its hyper-parameter file ``agents/zoo/ppo.yml``
  (``agents.zoo``), which builds the 8 cars as single environments in a DummyVecEnv (its
  default) and in a SubprocVecEnv (``--vec-env subproc``); the rate is stable-baselines3's own
  ``time/fps`` (environment steps over the time since learning started);
* by ``agents.train.train`` on the native vector environment (every car in one compiled call),
  the rate being its environment steps over its wall time (held-out evaluations off).

Both include the learning updates, which are the same.  Needs ``rl_zoo3`` (``pip install
rl_zoo3``; not a dependency of the package).  Usage: ``python benchmarks/bench_zoo.py
[--timesteps N] [--json]``.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIG = "ppo-preview"


def zoo_fps(timesteps: int, vec_env: str, folder: Path) -> float:
    """SB3's last ``time/fps`` of an rl_zoo3 run of :data:`CONFIG`."""
    from halfcar_gym.agents.config import CONFIG_DIR, training_config
    from halfcar_gym.agents.zoo import zoo_command

    cfg = training_config(json.loads((CONFIG_DIR / f"{CONFIG}.json").read_text()))
    cmd = [sys.executable, *zoo_command(cfg, timesteps)[1:], "--vec-env", vec_env, "-f", str(folder),
           "--eval-freq", "-1"]
    out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=True).stdout
    rates = re.findall(r"\|\s*fps\s*\|\s*(\d+)", out)
    if not rates:
        raise RuntimeError(f"no fps in rl_zoo3's output:\n{out[-2000:]}")
    return float(rates[-1])


def package_fps(timesteps: int, folder: Path) -> float:
    """Environment steps per second of ``agents.train.train`` on :data:`CONFIG`."""
    from halfcar_gym.agents.config import CONFIG_DIR
    from halfcar_gym.agents.train import train

    cfg = json.loads((CONFIG_DIR / f"{CONFIG}.json").read_text())
    cfg["eval"]["every"] = 0
    cfg["checkpoint_every"] = 0
    t0 = time.perf_counter()
    res = train(cfg, folder, timesteps=timesteps, progress=False)
    return res.timesteps / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--timesteps", type=int, default=40960, help="environment steps per run (default 40960)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        res = {"config": CONFIG, "timesteps": args.timesteps,
               "package_env_steps_per_s": package_fps(args.timesteps, Path(tmp) / "package"),
               "zoo_dummy_env_steps_per_s": zoo_fps(args.timesteps, "dummy", Path(tmp) / "zoo-dummy"),
               "zoo_subproc_env_steps_per_s": zoo_fps(args.timesteps, "subproc", Path(tmp) / "zoo-subproc")}
    res["package_over_zoo_dummy"] = res["package_env_steps_per_s"] / res["zoo_dummy_env_steps_per_s"]
    res["package_over_zoo_subproc"] = res["package_env_steps_per_s"] / res["zoo_subproc_env_steps_per_s"]
    if args.json:
        print(json.dumps(res))
        return
    for k, v in res.items():
        print(f"{k}: {v:.4g}" if isinstance(v, float) else f"{k}: {v}")


if __name__ == "__main__":
    main()
