"""Native vector environments against Gymnasium's SyncVectorEnv of single environments."""

import gymnasium as gym
import numpy as np
import pytest

import halfcar_gym  # noqa: F401
from halfcar_gym.envs.vector import HalfCarActiveVectorEnv, HalfCarMRVectorEnv

MR = "halfcar_gym/HalfCarMR-v0"
ACTIVE = "halfcar_gym/HalfCarActive-v0"
IDS = (MR, ACTIVE)
# short episodes, drawn speeds and a stroke limit, so that cars end at different steps
KW = {"max_episode_steps": 40, "speed_range": (4.0, 22.0), "stroke_limit": 0.012, "road_class": "E"}


def native(env_id, n, **kw):
    return gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kw)


def sync(env_id, n, **kw):
    return gym.make_vec(env_id, num_envs=n, vectorization_mode="sync", **kw)


def assert_info_equal(a: dict, b: dict):
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


@pytest.mark.parametrize("env_id", IDS)
def test_make_vec_builds_the_native_env(env_id):
    venv = native(env_id, 5)
    single = gym.make(env_id)
    assert isinstance(venv.unwrapped, (HalfCarMRVectorEnv, HalfCarActiveVectorEnv))
    assert venv.num_envs == 5
    assert venv.single_observation_space == single.observation_space
    assert venv.single_action_space == single.action_space
    assert venv.observation_space.shape == (5, *single.observation_space.shape)
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    assert venv.unwrapped.max_episode_steps == 2000


@pytest.mark.parametrize("env_id", IDS)
def test_trajectories_equal_sync_vector_env_of_single_envs(env_id):
    """Bitwise: observations, rewards, terminations, truncations and infos (with masks),
    across autoresets (truncation and stroke-limit terminations at different steps)."""
    n = 6
    ours, ref = native(env_id, n, **KW), sync(env_id, n, **KW)
    o1, i1 = ours.reset(seed=123)
    o2, i2 = ref.reset(seed=123)
    np.testing.assert_array_equal(o1, o2)
    assert_info_equal(i1, i2)
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(150):
        a = rng.uniform(-1.3, 1.3, size=(n, 2)).astype(np.float32)
        r1, r2 = ours.step(a), ref.step(a)
        for x, y in zip(r1[:4], r2[:4]):
            np.testing.assert_array_equal(x, y)
        assert r1[1].dtype == r2[1].dtype
        assert_info_equal(r1[4], r2[4])
        ends += int(np.sum(r1[2] | r1[3]))
    assert ends > 2 * n                                  # autoreset was exercised


def test_reset_seed_semantics_match_single_envs():
    n = 3
    venv = native(MR, n, speed_range=(5.0, 20.0))
    singles = [gym.make(MR, speed_range=(5.0, 20.0)) for _ in range(n)]
    obs, _ = venv.reset(seed=7)                          # env i <- seed 7 + i
    np.testing.assert_array_equal(obs, np.stack([e.reset(seed=7 + i)[0] for i, e in enumerate(singles)]))
    obs, _ = venv.reset()                                # continue each generator
    np.testing.assert_array_equal(obs, np.stack([e.reset()[0] for e in singles]))
    seeds = [40, None, 2]
    obs, _ = venv.reset(seed=seeds)
    expect = [singles[0].reset(seed=40)[0], singles[1].reset()[0], singles[2].reset(seed=2)[0]]
    np.testing.assert_array_equal(obs, np.stack(expect))


def test_partial_reset_with_reset_mask():
    n = 4
    venv = native(MR, n)
    venv.reset(seed=0)
    for _ in range(10):
        before, *_ = venv.step(np.zeros((n, 2), dtype=np.float32))
    mask = np.array([False, True, False, True])
    obs, info = venv.reset(options={"reset_mask": mask})
    np.testing.assert_array_equal(obs[~mask], before[~mask])
    np.testing.assert_array_equal(info["_currents"], mask)
    assert np.all(obs[mask, :12] == 0.0) or np.all(np.abs(obs[mask, :10]) < 1e-12)
    with pytest.raises(ValueError, match="reset_mask"):
        venv.reset(options={"reset_mask": np.zeros(n, dtype=bool)})


def test_bad_actions():
    venv = native(MR, 3)
    venv.reset(seed=0)
    a = np.zeros((3, 2), dtype=np.float32)
    a[1, 0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        venv.step(a)
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((2, 2), dtype=np.float32))
    with pytest.raises(ValueError, match="actions must be real numbers"):
        venv.step([["a", 0.0]] * 3)
    obs, _, _, _, info = venv.step(np.array([[0, 0], [3, 0], [0, -2]], dtype=np.float32))
    np.testing.assert_array_equal(info["action_clipped"], [False, True, True])
    np.testing.assert_array_equal(info["currents"][1:], [[1.5, 0.75], [0.75, 0.0]])


def test_invalid_vector_arguments():
    with pytest.raises(ValueError, match="num_envs"):
        HalfCarMRVectorEnv(num_envs=0)
    with pytest.raises(ValueError, match="max_episode_steps"):
        HalfCarMRVectorEnv(num_envs=2, max_episode_steps=0)
    with pytest.raises(ValueError, match="speed"):
        HalfCarActiveVectorEnv(num_envs=2, speed=-3.0)
    with pytest.raises(ValueError, match="force_max"):
        HalfCarMRVectorEnv(num_envs=2, force_max=10.0)


def test_divergence_in_one_car_leaves_the_others():
    n = 3
    kw = {"sub_step": 0.01, "control_period": 0.01, "integrator": "fixed", "max_episode_steps": None}
    venv, single = native(MR, n, **kw), gym.make(MR, **kw)
    venv.reset(seed=0)
    single.reset(seed=0)
    for _ in range(200):
        obs, r, term, _, info = venv.step(np.ones((n, 2), dtype=np.float32))
        o, rs, ts, _, infos = single.step(np.ones(2, dtype=np.float32))
        np.testing.assert_array_equal(obs[0], o)
        if ts:
            break
    assert term[0] and info["diverged"][0] and r[0] == -1000.0
    assert np.all(np.isfinite(obs))


def test_vector_render_gives_one_frame_per_car():
    venv = native(MR, 2, render_mode="rgb_array")
    venv.reset(seed=0)
    frames = venv.render()
    assert len(frames) == 2 and all(f.shape == (320, 800, 3) for f in frames)
    assert not np.array_equal(frames[0], frames[1])
    venv.close()


@pytest.mark.parametrize("env_id", IDS)
def test_a_car_that_ended_is_reset_by_the_next_step_as_documented(env_id):
    """NEXT_STEP autoreset: the step after a car's end ignores its action and returns the first
    observation of its next episode (the single env's reset() without seed), reward 0, no flags."""
    n, kw = 3, {"speed_range": (4.0, 22.0), "stroke_limit": 0.004, "road_class": "E"}
    venvs = [native(env_id, n, max_episode_steps=25, **kw) for _ in range(2)]
    singles = [gym.make(env_id, max_episode_steps=25, **kw) for _ in range(n)]
    for v in venvs:
        v.reset(seed=11)
    for i, e in enumerate(singles):
        e.reset(seed=11 + i)
    rng = np.random.default_rng(3)
    ended = np.zeros(n, dtype=bool)
    checked = 0
    for _ in range(80):
        a = rng.uniform(-1.0, 1.0, size=(n, 2)).astype(np.float32)
        b = a.copy()
        b[ended] = -a[ended]                         # another action for the cars being reset
        (obs, r, term, trunc, info), other = venvs[0].step(a), venvs[1].step(b)
        for x, y in zip(other[:4], (obs, r, term, trunc)):
            np.testing.assert_array_equal(x, y)
        for i in range(n):
            if ended[i]:
                first, _ = singles[i].reset()
                np.testing.assert_array_equal(obs[i], first)
                assert r[i] == 0.0 and not term[i] and not trunc[i]
                assert not info["_diverged"][i] and not info["_heave_acc"][i]
                checked += 1
            else:
                o, ri, ti, tri, _ = singles[i].step(a[i])
                np.testing.assert_array_equal(obs[i], o)
                assert (r[i], term[i], trunc[i]) == (ri, ti, tri)
        ended = term | trunc
    assert checked >= 2 * n
