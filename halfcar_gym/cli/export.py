"""``halfcar-gym export``: a learned policy as one ONNX graph (observation in, action out), or as
an rl_zoo3 log folder."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("export", help="write a learned policy as one ONNX graph",
                       description="Write a learned policy (a shipped name or a training folder) as one ONNX "
                                   "graph: input 'observation' (N, d) float32, the environment's observation; "
                                   "output 'action' (N, 2) float32 in [-1, 1]. The observation normalisation, the "
                                   "network, the mean of averaged seeds and the speed schedule are in the graph; "
                                   "an imitated student (learned-fast) also takes and returns its state "
                                   "('state', 'next_state'; 'initial_state' in the metadata). The metadata hold "
                                   "the env id and options and the observation's entries. Loading an ONNX file "
                                   "runs no Python code, unlike a stable-baselines3 model.zip, which is "
                                   "unpickled: share and load ONNX files from others. Residual agents and the "
                                   "searched laws are refused with the reason. Needs the [rl] and [export] "
                                   "extras. With --zoo DIR instead: a SAC, TD3 or PPO agent as an rl_zoo3 log "
                                   "folder (model, config.yml, args.yml, vecnormalize.pkl with its observation "
                                   "statistics), which `python -m rl_zoo3.enjoy -f DIR` and SB3's "
                                   "VecNormalize.load read.")
    p.add_argument("policy", metavar="POLICY", help="a shipped learned policy or a training folder")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--onnx", metavar="FILE", help="the ONNX file to write")
    where.add_argument("--zoo", metavar="DIR", help="the rl_zoo3 log folder to write the agent into")
    p.add_argument("--json", action="store_true", help="print the file and its metadata as one JSON object")
    p.set_defaults(func=run)


def run(args) -> int:
    from pathlib import Path

    from halfcar_gym import agents

    from . import _args

    if agents.policy_folder(args.policy) is None:
        raise ValueError(f"POLICY: no trained policy {args.policy!r}; shipped: {agents.available()}")
    if args.zoo is not None:
        from halfcar_gym.agents.zoo import zoo_folder

        out = Path(args.zoo)
        if out.exists() and not out.is_dir():
            raise ValueError(f"--zoo {args.zoo!r} is a file; it must be a folder (created if missing)")
        run_dir = zoo_folder(args.policy, out)          # checks the policy before it writes anything
        policy = agents.load(args.policy)
        enjoy = (f"python -m rl_zoo3.enjoy --algo {run_dir.parent.name} --env {policy.env_id} --gym-packages "
                 f"halfcar_gym -f {out} --exp-id 1")
        if args.json:
            print(_args.dumps({"folder": str(run_dir), "enjoy": enjoy}))
        else:
            print(f"wrote {run_dir}; run it with: {enjoy}")
        return 0
    out = Path(args.onnx)
    if out.is_dir():
        raise ValueError(f"--onnx {args.onnx!r} is a folder; it must name a file")
    try:
        import onnx  # noqa: F401
    except ImportError:
        raise ValueError('export needs onnx: pip install "halfcar-gym[export]"') from None
    from halfcar_gym.agents.export import export_onnx, metadata_of

    policy = agents.load(args.policy)
    path = export_onnx(policy, out)
    if args.json:
        print(_args.dumps({"file": str(path), **metadata_of(policy)}))
    else:
        print(f"wrote {path} ({path.stat().st_size / 1e3:.0f} kB): {policy.name} on {policy.env_id}")
    return 0
