"""Learned agents: smoke training, reproducibility, loading with the saved normalisation."""

import importlib
import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from halfcar_gym.agents import LearnedPolicy, load  # noqa: E402
from halfcar_gym.agents.train import load_config, train  # noqa: E402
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
    import gymnasium as gym

    import halfcar_gym  # noqa: F401
    from halfcar_gym.evaluation.benchmark import policy_env

    pol = load(name)
    env_id, kwargs = policy_env(name)
    kwargs.pop("speed_range", None)
    env = gym.make(env_id, speed=12.0, **kwargs)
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
    ("sac-features-preview-memory", "skyhook-continuous", 5.0),
    ("sac-features-preview-memory", "skyhook-continuous", 15.0),
    ("sac-features-preview-memory", "sac-force-nopreview", 5.0),
    ("sac-force-preview", "sac-force-nopreview", 20.0),
    ("sac-features-silu", "sac-features-preview-memory", 5.0),
    ("sac-scheduled", "sac-features-silu", 5.0),
    ("sac-scheduled", "sac-features-silu", 20.0),
    ("sac-scheduled-average", "sac-features-silu", 5.0),
])
def test_shipped_force_residual_agents_beat_their_reference_on_fresh_roads(policy, reference, speed):
    """On fresh roads (seed 99: neither training's nor the benchmark's), the 95 % interval of the
    J ratio policy / reference on the same roads lies below 1 (README and docs/learned_agents.md,
    100 roads: 2.8, 6.0, 0.9, 4.4, 1.8, 2.6, 1.2 and 3.0 % lower)."""
    from halfcar_gym import agents, baselines
    from halfcar_gym.analysis.montecarlo import ratio_with_ci
    from halfcar_gym.evaluation.benchmark import resolve_policy
    from halfcar_gym.evaluation.evaluate import evaluate

    if not {policy, reference} - set(baselines.available()) <= set(agents.available()):
        pytest.skip("the force-residual agents are not shipped")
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

    learns = actor_schedule({"actor_phases": {"actor": 3, "critic": 2}}, delay=4)
    assert [learns(n) for n in range(14)] == [False] * 4 + [True] * 3 + [False] * 2 + [True] * 3 + [False] * 2
    assert actor_schedule({}, delay=0) is None
    for bad in ({"actor": 0, "critic": 5}, {"actor": 5}, [5, 5], {"actor": 1.5, "critic": 2}):
        with pytest.raises(ValueError, match="actor_phases"):
            actor_schedule({"actor_phases": bad}, delay=0)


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
