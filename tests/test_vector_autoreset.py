"""The native vector env's ``autoreset_mode`` against Gymnasium's SyncVectorEnv in the same mode.

Sub-environment i of the native env is a single env seeded s + i, as in SyncVectorEnv, so each
mode must give the same trajectories, infos (nested ``final_info``, ``final_obs``) and episode
statistics bit for bit: the same per-car computation on the same inputs.
"""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from gymnasium.wrappers.vector import RecordEpisodeStatistics

import halfcar_gym  # noqa: F401
from halfcar_gym.envs.config import EnvArgumentError
from halfcar_gym.envs.vector import HalfCarMRVectorEnv

MR = "halfcar_gym/HalfCarMR-v0"
ACTIVE = "halfcar_gym/HalfCarActive-v0"
# short episodes, drawn speeds and a stroke limit, so that cars end at different steps
KW = {"max_episode_steps": 40, "speed_range": (4.0, 22.0), "stroke_limit": 0.012, "road_class": "E"}
CASES = [pytest.param(MR, KW, id="MR"), pytest.param(ACTIVE, KW, id="Active"),
         pytest.param(MR, {**KW, "stroke_limit": 0.05, "randomize": "default"}, id="MR-randomize")]


def native(env_id, n, mode, **kw):
    return gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", autoreset_mode=mode, **kw)


def sync(env_id, n, mode, **kw):
    return gym.make_vec(env_id, num_envs=n, vectorization_mode="sync", vector_kwargs={"autoreset_mode": mode}, **kw)


def assert_same(a, b, where="info"):
    """Equal values: dicts key by key, object arrays (final_obs) entry by entry, arrays exactly;
    except the wall-clock time of an episode, info["episode"]["t"]."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), where
        for k in a:
            if not (where.endswith("['episode']") and k == "t"):
                assert_same(a[k], b[k], f"{where}[{k!r}]")
    elif isinstance(a, np.ndarray) and a.dtype == object:
        assert b.dtype == object and a.shape == b.shape, where
        for x, y in zip(a, b):
            assert (x is None) == (y is None), where
            if isinstance(x, np.ndarray):
                assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), where
            else:
                assert x == y, where
    else:
        np.testing.assert_array_equal(a, b, err_msg=where)


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP, "NextStep", "SameStep"])
def test_make_vec_declares_the_mode(mode):
    venv = native(MR, 2, mode)
    assert venv.metadata["autoreset_mode"] is AutoresetMode(mode)
    assert venv.unwrapped.autoreset_mode is AutoresetMode(mode)


def test_default_mode_is_next_step():
    assert gym.make_vec(MR, num_envs=2, vectorization_mode="vector_entry_point").metadata["autoreset_mode"] \
        is AutoresetMode.NEXT_STEP


@pytest.mark.parametrize("bad", ["same_step", "NEXT_STEP", 1, None])
def test_unknown_mode_is_refused(bad):
    with pytest.raises(EnvArgumentError, match=r"autoreset_mode must be one of \['NextStep', 'SameStep', 'Disabled'\]"):
        HalfCarMRVectorEnv(num_envs=2, autoreset_mode=bad)


@pytest.mark.parametrize("env_id, kw", CASES)
@pytest.mark.parametrize("mode", [AutoresetMode.SAME_STEP, AutoresetMode.NEXT_STEP])
def test_autoreset_equals_sync_vector_env(env_id, kw, mode):
    """Bitwise over 120 steps with several episode ends (truncation and stroke-limit terminations)."""
    n = 5
    ours = RecordEpisodeStatistics(native(env_id, n, mode, **kw))
    ref = RecordEpisodeStatistics(sync(env_id, n, mode, **kw))
    o1, i1 = ours.reset(seed=11)
    o2, i2 = ref.reset(seed=11)
    np.testing.assert_array_equal(o1, o2)
    assert_same(i1, i2)
    rng = np.random.default_rng(1)
    ends = episodes = finals = 0
    for _ in range(120):
        a = rng.uniform(-1.3, 1.3, size=(n, 2)).astype(np.float32)
        r1, r2 = ours.step(a), ref.step(a)
        for x, y in zip(r1[:4], r2[:4]):
            assert x.dtype == y.dtype and x.tobytes() == y.tobytes()
        assert_same(r1[4], r2[4])
        ends += int(np.sum(r1[2] | r1[3]))
        episodes += int(np.sum(r1[4].get("_episode", 0)))
        finals += int(np.sum(r1[4].get("_final_obs", 0)))
    assert ends > 2 * n and episodes == ends              # autoreset exercised, statistics recorded
    assert finals == (ends if mode == AutoresetMode.SAME_STEP else 0)


def test_same_step_returns_the_new_episode_and_the_last_observation():
    """The step that truncates returns the step's reward and flags with the new episode's first
    observation, and the last one in final_obs: the first observation after reset(seed=s + i)."""
    n = 3
    venv = native(MR, n, "SameStep", max_episode_steps=5)
    singles = [gym.make(MR, max_episode_steps=5) for _ in range(n)]
    venv.reset(seed=3)
    for i, e in enumerate(singles):
        e.reset(seed=3 + i)
    a = np.zeros((n, 2), dtype=np.float32)
    for _ in range(5):
        obs, reward, term, trunc, info = venv.step(a)
        last = [e.step(a[i]) for i, e in enumerate(singles)]
    assert trunc.all() and not term.any()
    np.testing.assert_array_equal(reward, [s[1] for s in last])
    np.testing.assert_array_equal(np.stack(info["final_obs"]), np.stack([s[0] for s in last]))
    np.testing.assert_array_equal(obs, np.stack([e.reset()[0] for e in singles]))
    assert info["_final_info"].all() and not info["_action_clipped"].any()


def test_disabled_mode_needs_a_reset_of_ended_cars():
    """Autoreset off: an ended car stays ended (no reset by step) until reset(options={"reset_mask"})."""
    n = 3
    mode = AutoresetMode.DISABLED
    ours, ref = native(MR, n, mode, max_episode_steps=4), sync(MR, n, mode, max_episode_steps=4)
    assert ours.metadata["autoreset_mode"] is mode
    np.testing.assert_array_equal(ours.reset(seed=5)[0], ref.reset(seed=5)[0])
    a = np.zeros((n, 2), dtype=np.float32)
    for _ in range(4):
        r1, r2 = ours.step(a), ref.step(a)
        for x, y in zip(r1[:4], r2[:4]):
            np.testing.assert_array_equal(x, y)
    assert r1[3].all()
    with pytest.raises(gym.error.ResetNeeded, match=r"cars \[0, 1, 2\].*reset_mask"):
        ours.step(a)
    mask = np.array([True, False, True])
    o1, i1 = ours.reset(options={"reset_mask": mask})
    o2, i2 = ref.reset(options={"reset_mask": mask})
    np.testing.assert_array_equal(o1[mask], o2[mask])
    with pytest.raises(gym.error.ResetNeeded, match=r"cars \[1\]"):
        ours.step(a)
