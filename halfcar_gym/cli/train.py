"""``halfcar-gym train``: train a stable-baselines3 agent (needs the ``[rl]`` extra)."""

from __future__ import annotations

from . import _args


def register(sub) -> None:
    p = sub.add_parser("train", help="train an RL agent (SAC, TD3, PPO) or search a law (CMA-ES) on HalfCarMR-v0",
                       description="Train a stable-baselines3 agent from a shipped configuration "
                                   "(agents/configs/<algo>-preview.json or <algo>-nopreview.json) "
                                   "or a JSON file, with held-out evaluation, TensorBoard logs and "
                                   "checkpoints; --resume continues an interrupted run.  --algo cma-es "
                                   "searches the gains of a structured semi-active law (es-preview.json; "
                                   "--timesteps then counts generations); a configuration with "
                                   "\"algo\": \"schedule\" trains one agent per speed band and "
                                   "composes them.")
    p.add_argument("--algo", choices=("sac", "td3", "ppo", "cma-es"), default="sac",
                   help="algorithm (default sac)")
    p.add_argument("--config", help="JSON configuration file (overrides --algo)")
    p.add_argument("--preview-distance", type=float, default=None,
                   help="road preview ahead of the front wheel [m]; 0 disables (default: config's)")
    p.add_argument("--timesteps", type=_args.whole, default=None,
                   help="environment steps, >= 1 (default: config's)")
    p.add_argument("--seed", type=_args.whole, default=None, help="seed (default: config's)")
    p.add_argument("--out", default=None, help="output folder (default runs/<name>)")
    p.add_argument("--resume", action="store_true", help="continue from the newest checkpoint in --out")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=run)


def _check_env(env_id: str, kwargs: dict) -> None:
    """ValueError naming --preview-distance if the environment refuses its options."""
    import gymnasium as gym

    try:
        gym.make(env_id, **kwargs).close()
    except ValueError as exc:
        raise ValueError(f"--preview-distance: {exc}") from None


def run(args) -> int:
    try:
        from halfcar_gym.agents.train import first_update_step, load_config
        from halfcar_gym.agents.trainers import train
    except ImportError as exc:      # pragma: no cover - depends on the installation
        raise ValueError(f"training needs the [rl] extra: pip install 'halfcar-gym[rl]' ({exc})") from exc
    _args.check(args, preview_distance=_args.real(0.0, unit="m"), timesteps=_args.integer(1), seed=_args.seed)
    cfg = load_config(args.config or ("es" if args.algo == "cma-es" else args.algo) + "-preview")
    if args.preview_distance is not None:
        if cfg["algo"] == "schedule":
            raise ValueError("--preview-distance does not apply to a schedule: set it in its members' configs")
        kw = dict(cfg.get("env_kwargs", {}), preview_distance=args.preview_distance)
        if args.preview_distance == 0:             # no sensor: no preview and no stored road
            kw["preview_points"] = 0
            kw.pop("road_memory", None)
            if "law" in cfg:
                cfg = dict(cfg, law=dict(cfg["law"], road_rates=0, memory_rates=0))
        _check_env(cfg["env_id"], kw)
        stem = cfg.get("name", cfg["algo"]).removesuffix("-nopreview").removesuffix("-preview")
        cfg = dict(cfg, env_kwargs=kw, name=f"{stem}-" + ("nopreview" if args.preview_distance == 0
                                                          else f"preview{args.preview_distance:g}m"))
    total, starts = args.timesteps or cfg.get("timesteps"), first_update_step(cfg)
    if starts is not None and total is not None and total <= starts:
        raise ValueError(f"--timesteps {total} is not above learning_starts = {starts} of {cfg['algo']}: no gradient "
                         "step would run; give more steps or a smaller hyperparams.learning_starts in the config")
    out = _args.output_folder("--out", args.out or f"runs/{cfg.get('name', cfg['algo'])}")
    res = train(cfg, out, timesteps=args.timesteps, resume=args.resume, seed=args.seed,
                progress=not args.json)
    summary = {"out": str(res.out), "timesteps": res.timesteps, "wall_time_s": res.wall_time,
               "learning_curve": res.curve}
    if args.json:
        print(_args.dumps(summary))
    else:
        print(f"trained {res.timesteps} steps in {res.wall_time:.0f} s -> {res.out}")
        for c in res.curve:
            print(f"  {int(c['timesteps']):>9d} steps  {c['wall_time']:7.0f} s  held-out J = {c['J']:.4g}")
    return 0
