"""What holding a residual agent's correction costs: a searched law acted out every k periods.

A force-residual agent (:mod:`agents.residual`) decides every ``repeat`` control periods and
holds its correction in between.  :class:`agents.residual.HeldLaw` acts out a searched
structured law the same way, so its J against the law's own (k = 1 is the law) bounds what such
an agent can reach with the law's features.  J ratios on common random roads with 95 %
half-widths (:func:`halfcar_gym.analysis.montecarlo.ratio_with_ci`).
Usage: ``python experiments/held_correction.py [--law NAME]
[--config NAME] [--repeats 1 2 4] [--realizations R] [--duration S] [--json]``.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
from halfcar_gym.agents.residual import HeldLaw, ResidualSpec
from halfcar_gym.agents.train import load_config

from halfcar_gym import agents
from halfcar_gym.analysis.montecarlo import ratio_with_ci
from halfcar_gym.evaluation.evaluate import evaluate

SPEEDS = (5.0, 10.0, 15.0, 20.0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--law", default="es-preview-memory", help="shipped structured law (default es-preview-memory)")
    ap.add_argument("--config", default="sac-features-preview-memory",
                    help="residual agent configuration: base and env (default sac-features-preview-memory)")
    ap.add_argument("--repeats", type=int, nargs="+", default=[1, 2, 4], help="decision periods k (default 1 2 4)")
    ap.add_argument("--realizations", type=int, default=16, help="roads per speed (default 16)")
    ap.add_argument("--duration", type=float, default=10.0, help="recorded seconds per road (default 10)")
    ap.add_argument("--seed", type=int, default=777, help="road seed (default 777)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)

    cfg = load_config(args.config)
    law = agents.load(args.law)
    if not hasattr(law, "desired_force"):
        raise ValueError(f"--law must be a structured law (agents/policies/<name>/law.json), got {args.law!r}")
    kw = cfg.get("env_kwargs", {})
    out = {"law": args.law, "config": args.config, "realizations": args.realizations, "speeds": {}}
    for i, v in enumerate(SPEEDS):
        def J(policy, v=v, i=i):
            return evaluate(policy, v, env_id=cfg["env_id"], env_kwargs=kw, realizations=args.realizations,
                            duration=args.duration, transient=2.0, seed=args.seed, speed_index=i).J_per_road
        ref = J(law)
        row = {"J_law": float(np.nanmean(ref))}
        for k in args.repeats:
            spec = ResidualSpec(dict(cfg["residual"], repeat=k, space="force"), cfg["env_id"], kw)
            held = J(HeldLaw(spec, law))
            both = np.isfinite(held) & np.isfinite(ref)         # roads where both ran to the end
            ratio, h = ratio_with_ci(held[both], ref[both])
            row[f"repeat_{k}_percent"] = [100 * (ratio - 1.0), 100 * h]
        out["speeds"][str(v)] = row
        if not args.json:
            print(f"{v:4.0f} m/s  J({args.law}) {row['J_law']:.4f}  " + "  ".join(
                f"k={k}: {row[f'repeat_{k}_percent'][0]:+.2f} ± {row[f'repeat_{k}_percent'][1]:.2f} %"
                for k in args.repeats), flush=True)
    if args.json:
        print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
