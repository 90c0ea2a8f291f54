"""Learned agents: smoke training, reproducibility, loading with the saved normalisation."""

import importlib
import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from halfcar_gym.agents import LearnedPolicy, load  # noqa: E402
from halfcar_gym.agents.train import load_config  # noqa: E402
from halfcar_gym.agents.trainers import train  # noqa: E402
from stable_baselines3 import SAC  # noqa: E402

pytestmark = pytest.mark.rl

OFF_POLICY = {"learning_starts": 100, "batch_size": 32, "buffer_size": 2000, "train_freq": 1,
              "gradient_steps": 1}
SMALL = {
    "sac": OFF_POLICY,
    "td3": OFF_POLICY,
    "ppo": {"n_steps": 32, "batch_size": 32, "n_epochs": 1},
}


def small_config(algo):
    cfg = load_config(f"{algo}-preview")
    cfg.update(n_envs=2, hyperparams=SMALL[algo], policy_kwargs={"net_arch": [16, 16]}, checkpoint_every=200,
               eval={"speeds": [10.0], "realizations": 2, "duration": 0.5, "transient": 0.1, "seed": 7,
                     "every": 200})
    return cfg


@pytest.mark.parametrize("algo", ["sac", "td3", "ppo"])
def test_smoke_training_writes_a_loadable_policy(algo, tmp_path):
    res = train(small_config(algo), tmp_path, timesteps=400, progress=False)
    assert res.timesteps >= 400
    assert (tmp_path / "model.zip").exists() and (tmp_path / "learning_curve.csv").exists()
    assert all(np.isfinite(c["J"]) for c in res.curve) and res.curve[0]["timesteps"] == 0
    pol = load(str(tmp_path))
    obs = np.random.default_rng(0).normal(size=(3, pol.model.observation_space.shape[0])).astype(np.float32)
    a1, _ = pol.predict(obs)
    a2, _ = pol.predict(obs)
    np.testing.assert_array_equal(a1, a2)
    assert a1.shape == (3, 2) and np.all(np.abs(a1) <= 1.0)


def test_same_seed_same_training_and_first_evaluation(tmp_path):
    cfg = small_config("sac")
    a = train(cfg, tmp_path / "a", timesteps=300, progress=False)
    b = train(cfg, tmp_path / "b", timesteps=300, progress=False)
    assert [c["J"] for c in a.curve] == [c["J"] for c in b.curve]
    c = train(cfg, tmp_path / "c", timesteps=300, progress=False, seed=1)
    assert c.curve[0]["J"] != a.curve[0]["J"]          # another seed: another initial network


def test_normalisation_statistics_are_restored_on_load(tmp_path):
    from stable_baselines3.common.vec_env import VecNormalize

    from halfcar_gym.envs.sb3 import make_sb3_vec_env

    cfg = small_config("sac")
    train(cfg, tmp_path, timesteps=300, progress=False)
    pol = load(str(tmp_path))
    venv = VecNormalize.load(str(tmp_path / "checkpoints" / "vecnormalize.pkl"),
                             make_sb3_vec_env(cfg["env_id"], num_envs=2, **cfg["env_kwargs"]))
    obs = np.random.default_rng(1).normal(size=(4, venv.observation_space.shape[0]))
    np.testing.assert_allclose(pol.normalize(obs), venv.normalize_obs(obs).astype(np.float32), rtol=1e-6)
    saved = json.loads((tmp_path / "normalization.json").read_text())
    assert np.any(np.asarray(saved["var"]) != 1.0)          # statistics were learnt, not defaults


def test_resume_continues_from_the_checkpoint(tmp_path):
    cfg = small_config("sac")
    train(cfg, tmp_path, timesteps=200, progress=False)
    res = train(cfg, tmp_path, timesteps=400, progress=False, resume=True)
    assert res.timesteps == 400
    assert [int(c["timesteps"]) for c in res.curve] == [0, 200, 400]


def test_linear_learning_rate_schedule_falls_to_zero_at_the_budget(tmp_path):
    cfg = small_config("sac")
    cfg.update(lr_schedule="linear", hyperparams=dict(OFF_POLICY, learning_rate=1e-3))
    train(cfg, tmp_path, timesteps=400, progress=False)
    model = load(str(tmp_path)).model
    assert model.lr_schedule(0.25) == pytest.approx(2.5e-4)
    for opt in (model.actor.optimizer, model.critic.optimizer):
        assert opt.param_groups[0]["lr"] == 0.0              # the last update ran at the budget
    with pytest.raises(ValueError, match="lr_schedule"):
        train(dict(cfg, lr_schedule="cosine"), tmp_path / "bad", timesteps=10, progress=False)


def test_activation_named_in_the_config_builds_actor_and_critic_with_it(tmp_path):
    import torch
    cfg = small_config("sac")
    cfg["policy_kwargs"] = {"net_arch": [16, 16], "activation_fn": "SiLU"}
    train(cfg, tmp_path, timesteps=150, progress=False)
    model = load(str(tmp_path)).model
    for net in (model.actor, model.critic):
        kinds = {type(m) for m in net.modules()}
        assert torch.nn.SiLU in kinds and torch.nn.ReLU not in kinds
    cfg["policy_kwargs"] = {"activation_fn": "relu"}
    with pytest.raises(ValueError, match="activation_fn"):
        train(cfg, tmp_path / "bad", timesteps=10, progress=False)


def test_unknown_config_is_a_clear_error():
    with pytest.raises(ValueError, match="shipped configs"):
        load_config("nope")
    with pytest.raises(ValueError, match="no trained policy"):
        load("nope")
    assert isinstance(LearnedPolicy, type)


@pytest.mark.parametrize("name", importlib.import_module("halfcar_gym.agents").available())
def test_shipped_policy_loads_and_drives_its_environment_deterministically(name):
    from halfcar_gym.evaluation.benchmark import policy_env

    pol = load(name)
    assert (pol.env_id, pol.env_kwargs) == policy_env(name)       # the registry's env is the policy's
    env = pol.make_env(speed=12.0, speed_range=None)
    pol.check_env(env)
    obs, _ = env.reset(seed=0)
    pol.reset()
    if hasattr(pol, "model"):   # an SB3 agent (a structured law has no network)
        # the actor reads the observation or its features (a privileged critic may read more)
        seen = env.observation_space.shape[0] if pol.features is None else pol.features.size
        assert pol.model.actor.features_dim == seen
    actions = []
    for _ in range(200):
        a = pol.act(obs)
        assert env.action_space.contains(a)
        actions.append(a)
        obs, _, term, trunc, _ = env.step(a)
        assert not term
    obs, _ = env.reset(seed=0)
    pol.reset()                                  # a new episode (residual policies hold corrections)
    again = []
    for _ in range(200):
        a = pol.act(obs)
        again.append(a)
        obs, *_ = env.step(a)
    np.testing.assert_array_equal(actions, again)


@pytest.mark.parametrize("policy, reference, speed", [
    ("sac-scheduled-average", "skyhook-continuous", 5.0),
    ("sac-scheduled-average", "sac-force-nopreview", 20.0),
    ("es-preview-memory", "sac-scheduled-average", 15.0),
    ("es-nopreview", "skyhook-continuous", 10.0),
])
def test_shipped_learned_policies_beat_their_reference_on_fresh_roads(policy, reference, speed):
    """On fresh roads (seed 99: neither training's nor the benchmark's), the 95 % interval of the
    J ratio policy / reference on the same roads lies below 1 (README and docs/learned_agents.md,
    100 roads: 7.4, 8.0, 2.3 and 3.1 % lower)."""
    from halfcar_gym import agents, baselines
    from halfcar_gym.analysis.montecarlo import ratio_with_ci
    from halfcar_gym.evaluation.benchmark import resolve_policy
    from halfcar_gym.evaluation.evaluate import evaluate

    if not {policy, reference} - set(tuple(baselines.support_matrix())) <= set(agents.available()):
        pytest.skip("these learned policies are not shipped")
    J = {}
    for name in (policy, reference):
        pol, env_id, kw = resolve_policy(name)
        kw.pop("speed_range", None)
        J[name] = evaluate(pol, speed, env_id=env_id, env_kwargs=kw, realizations=12, duration=6.0,
                           seed=99).J_per_road
    ratio, half = ratio_with_ci(J[policy], J[reference])
    assert ratio + half < 1.0, (ratio, half)


def test_actor_phases_alternate_after_the_delay(tmp_path):
    from halfcar_gym.agents.train import actor_schedule

    learns = actor_schedule({"actor": 3, "critic": 2}, delay=4)
    assert [learns(n) for n in range(14)] == [False] * 4 + [True] * 3 + [False] * 2 + [True] * 3 + [False] * 2
    assert actor_schedule(None, delay=0) is None
    for bad in ({"actor": 0, "critic": 5}, {"actor": 5}, [5, 5], {"actor": 1.5, "critic": 2}):
        with pytest.raises(ValueError, match="actor_phases"):
            train(dict(small_config("sac"), actor_phases=bad), tmp_path, timesteps=1, progress=False)


def test_actor_stays_fixed_in_its_critic_phase_while_the_critic_learns(tmp_path):
    """Trained into the critic phase, then resumed within it: the actor moved in its phase
    (against the untrained one) and not after it; the critic moved throughout."""
    def weights(part):
        return {k: v.clone() for k, v in load(str(tmp_path)).model.policy.state_dict().items() if k.startswith(part)}

    cfg = dict(small_config("sac"), actor_phases={"actor": 200, "critic": 10_000})
    train(cfg, tmp_path, timesteps=50, progress=False)
    untrained = weights("actor.")
    train(cfg, tmp_path, timesteps=300, progress=False)
    actor, critic = weights("actor."), weights("critic.")
    train(cfg, tmp_path, timesteps=500, progress=False, resume=True)
    assert not all(np.array_equal(untrained[k], actor[k]) for k in actor)
    assert all(np.array_equal(actor[k], v) for k, v in weights("actor.").items())
    assert not all(np.array_equal(critic[k], v) for k, v in weights("critic.").items())


def test_keep_best_writes_the_policy_with_the_lowest_held_out_J(tmp_path):
    """The written policy, evaluated afresh on the held-out roads, has the curve's lowest J
    (a learning rate of 1e-2 makes the curve rise again before the end)."""
    from halfcar_gym.agents.train import held_out_J_of

    cfg = dict(small_config("sac"), keep_best=True, eval=dict(small_config("sac")["eval"], every=100),
               hyperparams=dict(OFF_POLICY, learning_rate=1e-2))
    res = train(cfg, tmp_path, timesteps=600, progress=False)
    best = json.loads((tmp_path / "best" / "best.json").read_text())
    js = [c["J"] for c in res.curve]
    assert best["J"] == min(js) and best["timesteps"] == res.curve[int(np.argmin(js))]["timesteps"]
    assert best["timesteps"] < res.timesteps and js[-1] > best["J"]     # not simply the last policy
    assert held_out_J_of(load(str(tmp_path)), cfg) == pytest.approx(best["J"], rel=1e-9)


def test_actor_average_is_the_polyak_average_and_is_put_back():
    import torch
    from halfcar_gym.agents.train import ActorAverage

    net = torch.nn.Linear(2, 1)
    with torch.no_grad():
        net.weight.fill_(0.0)
        net.bias.fill_(0.0)
    avg = ActorAverage(net, 0.5)
    for value in (1.0, 3.0):                 # avg: 0 -> 0.5 -> 1.75 (closed form of the recursion)
        with torch.no_grad():
            net.weight.fill_(value)
        avg.update()
    with avg.applied():
        assert torch.all(net.weight == 1.75) and torch.all(net.bias == 0.0)
    assert torch.all(net.weight == 3.0)
    with pytest.raises(ValueError, match="actor_average"):
        ActorAverage(net, 0.0)


def test_training_writes_the_averaged_actor(tmp_path):
    """tau = 1 is the live actor (the same model as without the average); a small tau is not."""
    def actor(folder):
        return load(str(folder)).model.actor.state_dict()

    cfg = small_config("sac")
    train(cfg, tmp_path / "plain", timesteps=300, progress=False)
    train(dict(cfg, actor_average=1.0), tmp_path / "one", timesteps=300, progress=False)
    train(dict(cfg, actor_average=0.01), tmp_path / "avg", timesteps=300, progress=False)
    plain, one, avg = actor(tmp_path / "plain"), actor(tmp_path / "one"), actor(tmp_path / "avg")
    assert all(np.array_equal(plain[k], one[k]) for k in plain)
    assert not all(np.array_equal(plain[k], avg[k]) for k in plain)
    live = SAC.load(tmp_path / "avg" / "checkpoints" / "model.zip", device="cpu").actor.state_dict()
    assert all(np.array_equal(plain[k], live[k]) for k in plain)   # the average does not steer learning


def test_keep_best_remembers_the_best_across_resume(tmp_path):
    """A resumed run compares with the best recorded before it (here a J no policy reaches)."""
    cfg = dict(small_config("sac"), keep_best=True)
    train(cfg, tmp_path, timesteps=200, progress=False)
    path = tmp_path / "best" / "best.json"
    path.write_text(json.dumps({"timesteps": 0, "J": -1.0}))
    kept = (tmp_path / "best" / "model.zip").read_bytes()
    train(cfg, tmp_path, timesteps=400, progress=False, resume=True)
    assert json.loads(path.read_text())["J"] == -1.0
    assert (tmp_path / "model.zip").read_bytes() == kept == (tmp_path / "best" / "model.zip").read_bytes()


def test_learning_curve_relative_to_the_reference_starts_at_one_for_a_residual_on_it(tmp_path):
    """An untrained residual agent is its reference law exactly, so its first held-out J, on
    the run's own roads and environment, equals the reference's J there."""
    from halfcar_gym.agents.train import plot_learning_curves, relative_curve

    cfg = dict(small_config("sac"), residual={"base": "skyhook-continuous", "authority": 2.0, "repeat": 2,
                                              "space": "force"})
    train(cfg, tmp_path / "run", timesteps=50, progress=False)
    minutes, ratio, steps = relative_curve(tmp_path / "run", "skyhook-continuous")
    assert ratio[0] == pytest.approx(1.0, abs=5e-6) and steps >= 50      # the csv keeps 6 digits
    assert minutes[0] >= 0.0
    png = plot_learning_curves([tmp_path / "run"], tmp_path / "curve.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValueError, match="labels"):
        plot_learning_curves([tmp_path / "run"], tmp_path / "curve.png", labels=["a", "b"])


# -- the typed configuration ---------------------------------------------------------------------

@pytest.mark.parametrize("change, message", [
    ({"n_env": 2}, "unknown key 'n_env'; allowed keys: .*'n_envs'"),
    ({"timesteps": 1.5}, "'timesteps' must be an integer"),
    ({"keep_best": "yes"}, "'keep_best' must be true or false"),
    ({"shaping": "potential"}, "'shaping' must be 'lq' or null"),
    ({"lr_schedule": "cosine"}, "'lr_schedule' must be 'constant' or 'linear'"),
    ({"eval": {"speeds": [10.0], "every": 5, "roads": 2}}, "unknown key 'roads'"),
    ({"eval": {"speeds": [10.0], "every": 5}}, "'realizations' >= 1"),
    ({"search": {"popsize": 4}}, "'search' applies to algo cma-es, not 'sac'"),
    ({"algo": "dqn"}, "'algo' must be one of"),
    ({"actor_average": 0.0}, r"'actor_average' must be in \(0, 1\]"),
    ({"initial_log_std": 3.0}, r"'initial_log_std' must be in \[-20, 2\]"),
])
def test_config_names_the_unknown_or_ill_typed_key_and_what_it_allows(change, message):
    from halfcar_gym.agents.config import training_config

    with pytest.raises(ValueError, match=message):
        training_config(dict(load_config("sac-preview"), **change))


def test_every_config_and_every_shipped_policy_config_is_valid():
    """The shipped configs, the experiments' configs and the configs saved in the policy
    folders all read as TrainingConfig, and writing one back gives the same configuration."""
    from pathlib import Path

    from halfcar_gym.agents.config import CONFIG_DIR, EXPERIMENT_CONFIG_DIR, TrainingConfig, training_config

    from halfcar_gym import agents

    paths = sorted(CONFIG_DIR.glob("*.json")) + sorted(EXPERIMENT_CONFIG_DIR.glob("*.json"))
    for folder in (agents.POLICY_DIR / n for n in agents.available()):
        paths += [p / "config.json" for p in (folder, *agents.member_folders(folder))
                  if not (p / "schedule.json").exists() and not (p / "average.json").exists()]
    assert len(paths) > 20
    for path in paths:
        cfg = training_config(Path(path))
        assert TrainingConfig.from_dict(cfg.to_dict()) == cfg, path


def test_schedule_bands_give_exactly_the_shipped_members_configurations():
    """sac-scheduled-average.json lists the bands of one member config; each band and seed is
    the configuration the shipped member was trained with (its saved config.json)."""
    from halfcar_gym.agents.config import training_config

    from halfcar_gym import agents

    cfg = training_config("sac-scheduled-average")
    folder = agents.POLICY_DIR / "sac-scheduled-average"
    bands = cfg.band_members()
    assert [b for b, _ in bands] == [m["folder"] for m in json.loads((folder / "schedule.json").read_text())["members"]]
    for band, average in bands:
        for seed_folder, member in average.seed_members():
            saved = json.loads((folder / band / seed_folder / "config.json").read_text())
            mine = member.to_dict()
            mine.pop("description")
            assert training_config(saved) == training_config(mine), (band, seed_folder)


def test_a_policy_refuses_an_env_of_another_layout_or_period_and_runs_on_its_own():
    """es-preview-memory reads 20 preview and 12 stored road samples (45 entries), the default env
    gives 23; sac-preview decides every 20 ms, the default env every 5 ms.  Each runs on its own
    make_env(), through evaluate() too."""
    import gymnasium as gym

    import halfcar_gym  # noqa: F401
    from halfcar_gym.evaluation.evaluate import evaluate

    for name, message in (("es-preview-memory", "45-entry observation, the env gives 23"),
                          ("sac-preview", "every 20 ms")):
        pol = load(name)
        default = gym.make("halfcar_gym/HalfCarMR-v0")
        with pytest.raises(ValueError, match=message):
            pol.check_env(default)
        with pytest.raises(ValueError, match=message):
            evaluate(pol, 10.0, realizations=1, duration=0.2, transient=0.0)
        own = pol.make_env(speed=10.0, speed_range=None)
        pol.check_env(own)
        obs, _ = own.reset(seed=1)
        pol.reset()
        for _ in range(5):
            obs, _, term, _, _ = own.step(pol.act(obs))
            assert not term
        res = evaluate(pol, 10.0, env_id=pol.env_id, env_kwargs=pol.env_kwargs, realizations=1, duration=0.2,
                       transient=0.0)
        assert np.isfinite(res.J)
    with pytest.raises(ValueError, match="every 20 ms"):
        load("sac-preview").check_env(load("es-preview-memory").make_env())


@pytest.mark.parametrize("name", importlib.import_module("halfcar_gym.agents").available())
def test_shipped_metadata_names_env_seed_training_time_and_held_out_J(name):
    """metadata.json agrees with config.json (env) and with the learning curve (wall time of its
    last row; held-out J of the written policy: the last row, or the lowest for keep_best);
    a composed policy's training time is its members' sum."""
    import csv

    from halfcar_gym import agents

    def check(folder):
        meta = json.loads((folder / "metadata.json").read_text())
        cfg = json.loads((folder / "config.json").read_text())
        assert (meta["env_id"], meta["env_kwargs"]) == (cfg["env_id"], cfg.get("env_kwargs", {}))
        assert {"seed", "training_time_s", "held_out_J", "config"} <= set(meta)
        curve = folder / "learning_curve.csv"
        if curve.exists():
            rows = list(csv.DictReader(curve.open()))
            js = [float(r["J"]) for r in rows]
            assert meta["training_time_s"] == float(rows[-1]["wall_time"])
            assert meta["held_out_J"] == (min(js) if cfg.get("keep_best") else js[-1])
            assert meta["seed"] == cfg.get("seed", 0)
        else:
            members = [check(folder / m) for m in meta["members"]]
            assert meta["training_time_s"] == pytest.approx(sum(m["training_time_s"] for m in members), abs=0.1)
        return meta

    check(agents.POLICY_DIR / name)


def test_training_writes_metadata_with_the_curve_and_the_seed(tmp_path):
    cfg = small_config("sac")
    res = train(cfg, tmp_path, timesteps=200, progress=False, seed=3)
    meta = json.loads((tmp_path / "metadata.json").read_text())
    assert meta["seed"] == 3 == json.loads((tmp_path / "config.json").read_text())["seed"]
    assert meta["held_out_J"] == pytest.approx(res.curve[-1]["J"], rel=1e-5)     # the csv keeps 6 digits
    assert meta["env_id"] == cfg["env_id"] and meta["env_kwargs"] == cfg["env_kwargs"]


def test_no_shipped_model_or_data_file_is_a_byte_copy_of_another():
    """The members of a schedule live once (a folder's small average.json listing seed folders may
    repeat another's)."""
    import hashlib

    from halfcar_gym import agents

    seen = {}
    for path in sorted(agents.POLICY_DIR.rglob("*")):
        if path.is_file() and path.name != "average.json":
            digest = hashlib.sha256(path.read_bytes()).hexdigest()
            assert digest not in seen, (path, seen.get(digest))
            seen[digest] = path


def test_training_logs_what_sb3_users_read(tmp_path):
    """TensorBoard gets the episode statistics of a monitor (rollout/ep_rew_mean, ep_len_mean)
    and the held-out J (eval/held_out_J), also in a run shorter than one evaluation period."""
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    cfg = small_config("sac")
    cfg["env_kwargs"] = dict(cfg["env_kwargs"], max_episode_steps=40)
    cfg["eval"] = dict(cfg["eval"], every=10_000)
    train(cfg, tmp_path, timesteps=400, progress=False)
    tags = set()
    for events in (tmp_path / "tb").rglob("events.out.tfevents.*"):
        acc = EventAccumulator(str(events))
        acc.Reload()
        tags |= set(acc.Tags()["scalars"])
    assert {"rollout/ep_rew_mean", "rollout/ep_len_mean", "eval/held_out_J"} <= tags, tags


def test_a_budget_below_learning_starts_is_refused_by_the_cli(tmp_path, capsys):
    from halfcar_gym.cli import main

    code = main(["train", "--config", "sac-preview", "--timesteps", "2000", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2 and "learning_starts = 4000" in err and "no gradient step" in err
    with pytest.warns(UserWarning, match="no gradient step"):
        train(small_config("sac"), tmp_path / "api", timesteps=50, progress=False)
