"""``halfcar-gym imitate``: a small network imitating a policy of the registry (needs the ``[rl]`` extra)."""

from __future__ import annotations

from . import _args


def register(sub) -> None:
    p = sub.add_parser("imitate", help="imitate a policy (mpc-preview above all) with a small network: "
                                       "behaviour cloning, then DAgger",
                       description="Drive the teacher on training roads and label the states it visits, then "
                                   "for --rounds rounds drive the student on new roads with the teacher's "
                                   "labels, training the network after every round (halfcar_gym.agents."
                                   "imitation).  The output folder is a policy (halfcar-gym benchmark "
                                   "--policies FOLDER); --resume continues after the last complete round.")
    p.add_argument("--teacher", default="mpc-preview", help="registry policy to imitate (default mpc-preview)")
    p.add_argument("--labels", choices=("force", "current"), default="force",
                   help="the teacher's force demand (MPC teachers; default) or its currents")
    p.add_argument("--rounds", type=_args.whole, default=3, help="DAgger rounds after the teacher's drives "
                                                                 "(default 3; 0: behaviour cloning)")
    _args.add_list(p, "--speeds", default=[5.0, 10.0, 15.0, 20.0, 24.0],
                   help="training speeds [m/s] (default 5,10,15,20,24)")
    p.add_argument("--roads", type=_args.whole, default=8, help="training roads per speed and round (default 8)")
    p.add_argument("--duration", type=float, default=12.0, help="length of each drive [s] (default 12)")
    p.add_argument("--epochs", type=_args.whole, default=20, help="passes over the data per round (default 20)")
    p.add_argument("--finetune", type=_args.whole, default=0, metavar="GENERATIONS",
                   help="then CMA-ES generations on the network's output layer for J itself (default 0: none)")
    p.add_argument("--history", type=_args.whole, default=1, help="previous observations the student reads "
                                                                  "(default 1)")
    p.add_argument("--eval-roads", type=_args.whole, default=4,
                   help="held-out roads per speed after every round (default 4; 0: none)")
    p.add_argument("--seed", type=_args.whole, default=1, help="seed of the training roads and the network")
    p.add_argument("--out", default=None, help="output folder (default runs/imitate-<teacher>)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out after its last round")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=run)


def run(args) -> int:
    _args.check(args, rounds=_args.integer(0), roads=_args.integer(1), epochs=_args.integer(1),
                finetune=_args.integer(0), history=_args.integer(1, 50),
                eval_roads=_args.integer(0), seed=_args.seed, speeds=_args.speed,
                duration=_args.real(0.0, unit="s", strict_low=True))
    speeds = _args.distinct_speeds("--speeds", args.speeds)
    from halfcar_gym.registry import names

    if args.teacher not in names():
        raise ValueError(f"--teacher must be a registry policy, one of {', '.join(names())}; got {args.teacher!r}")
    from halfcar_gym.agents.config import FORCE_TEACHERS

    if args.labels == "force" and args.teacher not in FORCE_TEACHERS:
        raise ValueError(f"--labels force needs a teacher with a force demand ({', '.join(FORCE_TEACHERS)}); "
                         f"give --labels current for {args.teacher!r}")
    try:
        from halfcar_gym.agents.imitation import imitate
    except ImportError as exc:      # pragma: no cover - depends on the installation
        raise ValueError(f"imitation needs the [rl] extra: pip install 'halfcar-gym[rl]' ({exc})") from exc
    out = _args.output_folder("--out", args.out or f"runs/imitate-{args.teacher}")
    res = imitate(args.teacher, out, labels=args.labels, rounds=args.rounds, speeds=speeds, roads=args.roads,
                  duration=args.duration, epochs=args.epochs, seed=args.seed, eval_roads=args.eval_roads,
                  history=args.history, finetune={"generations": args.finetune} if args.finetune else None,
                  resume=args.resume, progress=not args.json)
    summary = {"out": str(res.out), "env_steps": res.timesteps, "wall_time_s": res.wall_time,
               "learning_curve": res.curve}
    if args.json:
        print(_args.dumps(summary))
    else:
        print(f"imitated {args.teacher} in {res.timesteps} environment steps, {res.wall_time:.0f} s -> {res.out}")
        for c in res.curve:
            step = f"generation {int(c['generation'])}" if c["generation"] else f"round {int(c['round'])}"
            what = f"objective {c['objective']:.4g}" if c["generation"] else f"imitation loss {c['loss']:.4g}"
            print(f"  {step}: {int(c['timesteps']):>8d} steps  {c['wall_time']:7.0f} s  {what}  "
                  f"held-out J = {c['J']:.4g}")
    return 0
