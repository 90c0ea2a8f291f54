"""Speed-scheduled policies: the member of each car's band acts; the bands must tile the range."""

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from halfcar_gym.agents import load  # noqa: E402
from halfcar_gym.agents.scheduled import ScheduledPolicy  # noqa: E402
from halfcar_gym.agents.trainers import train  # noqa: E402

pytestmark = pytest.mark.rl


class Constant:
    """A member that answers every car with one action and records the batches it saw."""

    def __init__(self, value):
        self.value, self.seen = value, []

    def reset(self):
        pass

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(obs)
        self.seen.append(len(obs) if obs.ndim == 2 else 1)
        return np.full(obs.shape[:-1] + (2,), self.value, dtype=np.float32), state


def test_each_car_gets_the_action_of_its_speed_band_and_every_member_sees_the_batch():
    members = [Constant(-0.5), Constant(0.0), Constant(0.5)]
    pol = ScheduledPolicy(members, upper_speeds=[8.0, 16.0, 24.0], speed_index=0)
    obs = np.array([[5.0], [8.0], [8.01], [16.0], [16.5], [24.0]], dtype=np.float32)
    act, _ = pol.predict(obs)
    np.testing.assert_array_equal(act[:, 0], [-0.5, -0.5, 0.0, 0.0, 0.5, 0.5])   # boundary: lower band
    assert all(m.seen == [6] for m in members)          # held corrections stay consistent
    np.testing.assert_array_equal(pol.act(np.array([20.0], dtype=np.float32)), [0.5, 0.5])


def _member(tmp_path, name, speed_range, **env):
    from test_agents import small_config

    cfg = small_config("sac")
    cfg["name"] = name
    cfg["env_kwargs"] = dict(cfg.get("env_kwargs", {}), speed_range=list(speed_range), **env)
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(cfg))
    return str(path)


@pytest.mark.parametrize("ranges, env, field", [
    ([(5.0, 10.0), (12.0, 24.0)], {}, "without gap or overlap"),
    ([(5.0, 12.0), (10.0, 24.0)], {}, "without gap or overlap"),
    ([(5.0, 12.0), (12.0, 24.0)], {"preview_distance": 3.0}, "'speed_range'"),
    ([(12.0, 12.0), (12.0, 24.0)], {}, "low < high"),
])
def test_members_must_tile_the_speed_range_with_one_environment(tmp_path, ranges, env, field):
    members = [_member(tmp_path, "a", ranges[0]), _member(tmp_path, "b", ranges[1], **env)]
    with pytest.raises(ValueError, match=field):
        train({"name": "s", "algo": "schedule", "members": members}, tmp_path / "out", progress=False)


def test_trained_schedule_acts_as_its_member_at_each_speed_and_skips_trained_members(tmp_path):
    import gymnasium as gym

    import halfcar_gym  # noqa: F401
    from halfcar_gym.evaluation.benchmark import policy_digest, policy_env

    cfg = {"name": "s", "algo": "schedule",
           "members": [_member(tmp_path, "slow-5-12.5", (5.0, 12.5)), _member(tmp_path, "fast", (12.5, 24.0))]}
    out = tmp_path / "out"
    train(cfg, out, timesteps=300, progress=False)
    pol = load(str(out))
    assert isinstance(pol, ScheduledPolicy)
    env_id, kwargs = policy_env(str(out))
    assert kwargs.pop("speed_range") == [5.0, 24.0]
    for speed, member in ((8.0, "slow-5-12.5"), (20.0, "fast")):       # names may hold dots
        alone = load(str(out / member))
        env = gym.make(env_id, speed=speed, **kwargs)
        obs, _ = env.reset(seed=3)
        pol.reset()
        alone.reset()
        for _ in range(50):
            a = pol.act(obs)
            np.testing.assert_array_equal(a, alone.act(obs))
            obs, *_ = env.step(a)
    digest = policy_digest(str(out))
    again = train(cfg, out, timesteps=300, progress=False)
    assert again.timesteps == 0 and policy_digest(str(out)) == digest      # nothing retrained
    (out / "fast" / "normalization.json").write_text((out / "slow-5-12.5" / "normalization.json").read_text())
    assert policy_digest(str(out)) != digest            # a member's files belong to the policy


def test_each_member_acts_only_for_its_cars_and_each_car_gets_what_its_member_gives_it_alone():
    """sac-scheduled-average on 8 cars at speeds across its three bands: every car is run by one
    member per step (not by all three), and its actions equal those of a separate copy of its
    band's member driving that car alone, held corrections included (float32 networks on batches
    of other shapes: equal to rounding)."""
    from halfcar_gym import agents

    if "sac-scheduled-average" not in agents.available():
        pytest.skip("sac-scheduled-average is not shipped")
    pol = load("sac-scheduled-average")
    assert all(m.separable for m in pol.members)
    speeds = np.array([4.5, 6.0, 6.5, 7.0, 12.0, 16.0, 18.0, 23.0])
    kw = dict(pol.env_kwargs, speed_range=None)
    cars = [pol.make_env(**dict(kw, speed=float(v))) for v in speeds]
    obs = np.stack([env.reset(seed=10 + i)[0] for i, env in enumerate(cars)])
    band = pol.member_index(speeds)
    assert list(band) == [0, 0, 0, 1, 1, 1, 2, 2]                      # a boundary speed: the lower band
    alone = [load(str(agents.POLICY_DIR / "sac-scheduled-average" / pol.members[k].name)) for k in band]
    seen = []
    for m in pol.members:
        inner = m.network_action
        m.network_action = lambda o, deterministic=True, _f=inner: (seen.append(len(o)), _f(o, deterministic))[1]
    start = np.ones(len(cars), dtype=bool)
    for _ in range(6):
        seen.clear()
        act, _ = pol.predict(obs, episode_start=start)
        assert sorted(seen) == sorted(np.bincount(band).tolist())     # each car once, by its member
        for i in range(len(cars)):
            mine, _ = alone[i].predict(obs[i][None], episode_start=start[i:i + 1])
            np.testing.assert_allclose(act[i], mine[0], atol=1e-5)
        obs = np.stack([env.step(act[i])[0] for i, env in enumerate(cars)])
        start[:] = False
