"""``halfcar-gym export``: a learned policy as one ONNX graph (observation in, action out)."""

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
                                   "extras.")
    p.add_argument("policy", metavar="POLICY", help="a shipped learned policy or a training folder")
    p.add_argument("--onnx", required=True, metavar="FILE", help="the ONNX file to write")
    p.add_argument("--json", action="store_true", help="print the file and its metadata as one JSON object")
    p.set_defaults(func=run)


def run(args) -> int:
    from pathlib import Path

    from halfcar_gym import agents

    from . import _args

    if agents.policy_folder(args.policy) is None:
        raise ValueError(f"POLICY: no trained policy {args.policy!r}; shipped: {agents.available()}")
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
