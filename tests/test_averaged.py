"""Averaged agents: the mean of the seeds' corrections, held and applied once."""

import json

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from halfcar_gym.agents import load  # noqa: E402
from halfcar_gym.agents.averaged import AveragedPolicy  # noqa: E402
from halfcar_gym.agents.trainers import train  # noqa: E402

pytestmark = pytest.mark.rl

ENV = "halfcar_gym/HalfCarMR-v0"


def _write(tmp_path, name, cfg):
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(cfg))
    return str(path)


def _fixed_speed(out):
    """The trained policy's env options without its speed range (the env is made at one speed)."""
    kw = json.loads((out / "config.json").read_text())["env_kwargs"]
    kw.pop("speed_range", None)
    return kw


def _residual_member(tmp_path):
    from test_residual_shaping import residual_config

    cfg = residual_config()
    cfg["residual"].update(base="skyhook-continuous", space="force")
    return _write(tmp_path, "member", cfg)


def test_average_holds_the_mean_of_its_members_corrections_and_adds_it_once(tmp_path):
    cfg = {"name": "avg", "algo": "average", "member": _residual_member(tmp_path), "seeds": [0, 1]}
    out = tmp_path / "avg"
    train(cfg, out, timesteps=300, progress=False)
    pol = load(str(out))
    assert isinstance(pol, AveragedPolicy) and len(pol.members) == 2
    seeds = [load(str(out / f"seed-{s}")) for s in (0, 1)]            # loaded on their own
    assert [json.loads((out / f"seed-{s}" / "config.json").read_text())["seed"] for s in (0, 1)] == [0, 1]
    env = gym.make_vec(ENV, num_envs=3, vectorization_mode="vector_entry_point", speed=12.0,
                       **_fixed_speed(out))
    obs, _ = env.reset(seed=2)
    pol.reset()
    for step in range(6):
        nets = [s.network_action(obs) for s in seeds]
        assert not np.allclose(nets[0], nets[1])                       # two different agents
        if step % 2 == 0:                                              # repeat 2: a new correction
            held = (nets[0].astype(np.float64) + nets[1]) / 2
        a, _ = pol.predict(obs)
        np.testing.assert_allclose(a, seeds[0].residual.act(obs, held.astype(np.float32), None), atol=1e-6)
        obs, *_ = env.step(a)


def test_one_seed_average_is_its_member_exactly_and_trained_seeds_are_kept(tmp_path):
    cfg = {"name": "one", "algo": "average", "member": _residual_member(tmp_path), "seeds": [3]}
    out = tmp_path / "one"
    train(cfg, out, timesteps=300, progress=False)
    pol, alone = load(str(out)), load(str(out / "seed-3"))
    env = gym.make(ENV, speed=8.0, **_fixed_speed(out))
    obs, _ = env.reset(seed=4)
    pol.reset()
    alone.reset()
    for _ in range(40):
        a = pol.act(obs)
        np.testing.assert_array_equal(a, alone.act(obs))
        obs, *_ = env.step(a)
    assert train(cfg, out, timesteps=300, progress=False).timesteps == 0      # nothing retrained


@pytest.mark.parametrize("change, field", [
    ({"seeds": []}, "'seeds'"),
    ({"seeds": [1, 1]}, "'seeds'"),
    ({"seeds": [-1]}, "'seeds'"),
    ({"seeds": "0,1"}, "'seeds'"),
    ({"member": "sac-scheduled"}, "'member'"),
    ({"member": "no-such-config"}, "not found"),
])
def test_bad_average_config_is_a_clear_error(tmp_path, change, field):
    cfg = {"name": "bad", "algo": "average", "member": "sac-preview", "seeds": [0, 1]} | change
    with pytest.raises(ValueError, match=field):
        train(cfg, tmp_path, timesteps=10, progress=False)
    with pytest.raises(ValueError, match="seed"):
        train({"name": "bad", "algo": "average", "member": "sac-preview", "seeds": [0]}, tmp_path,
              timesteps=10, progress=False, seed=1)


def test_members_that_differ_in_their_residual_are_refused(tmp_path):
    out = tmp_path / "avg"
    train({"name": "avg", "algo": "average", "member": _residual_member(tmp_path), "seeds": [0, 1]},
          out, timesteps=150, progress=False)
    path = out / "seed-1" / "config.json"
    cfg = json.loads(path.read_text())
    cfg["residual"]["authority"] = 1.0
    path.write_text(json.dumps(cfg))
    with pytest.raises(ValueError, match="residual"):
        load(str(out))


def test_an_average_is_a_schedule_member_and_its_seeds_belong_to_the_policy(tmp_path):
    from halfcar_gym.agents.scheduled import ScheduledPolicy
    from test_scheduled import _member

    from halfcar_gym.evaluation.benchmark import policy_digest

    slow = _write(tmp_path, "slow-average", {"name": "slow-average", "algo": "average",
                                             "member": _member(tmp_path, "slow", (5.0, 12.5)), "seeds": [0, 1]})
    cfg = {"name": "s", "algo": "schedule", "members": [slow, _member(tmp_path, "fast", (12.5, 24.0))]}
    out = tmp_path / "out"
    train(cfg, out, timesteps=300, progress=False)
    pol = load(str(out))
    assert isinstance(pol, ScheduledPolicy) and isinstance(pol.members[0], AveragedPolicy)
    alone = load(str(out / "slow-average"))
    env = gym.make(ENV, speed=8.0, **_fixed_speed(out))
    obs, _ = env.reset(seed=5)
    for _ in range(30):
        a = pol.act(obs)
        np.testing.assert_array_equal(a, alone.act(obs))
        obs, *_ = env.step(a)
    digest = policy_digest(str(out))
    seed1 = out / "slow-average" / "seed-1" / "normalization.json"
    seed1.write_text((out / "slow-average" / "seed-0" / "normalization.json").read_text())
    assert policy_digest(str(out)) != digest
