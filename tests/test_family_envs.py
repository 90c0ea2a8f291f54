"""QuarterCarMR-v0, FullCarMR-v0 and their Active variants: peers' checkers, the spec's JSON round
trip, the vector env against single envs, and the full car on identical tracks against HalfCarMR-v0."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.registration import EnvSpec
from gymnasium.utils.env_checker import check_env

import halfcar_gym
from halfcar_gym import FAMILY_ENV_IDS, FULL_ACTIVE_ENV, FULL_MR_ENV, MR_ENV, QUARTER_MR_ENV

RTOL = 1e-9


@pytest.mark.parametrize("env_id", FAMILY_ENV_IDS)
def test_gymnasium_check_env_without_warnings(env_id):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make(env_id).unwrapped)


@pytest.mark.rl
@pytest.mark.parametrize("env_id", FAMILY_ENV_IDS)
def test_sb3_check_env_without_warnings(env_id):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(gym.make(env_id), warn=True)


@pytest.mark.parametrize("env_id, kwargs", [
    (QUARTER_MR_ENV, {"side": "rear", "road_class": "C", "speed_range": [5.0, 15.0]}),
    (FULL_MR_ENV, {"tracks": "independent", "anti_roll_front": 2e4, "damper": {"current_max": 2.0}}),
    (FULL_ACTIVE_ENV, {"force_max": 1500.0, "preview_points": 4, "track_width": 1.6}),
])
def test_the_spec_round_trips_through_json(env_id, kwargs):
    env = gym.make(env_id, **kwargs)
    again = gym.make(EnvSpec.from_json(env.spec.to_json()))
    o1, _ = env.reset(seed=3)
    o2, _ = again.reset(seed=3)
    np.testing.assert_array_equal(o1, o2)
    a = env.action_space.sample()
    np.testing.assert_array_equal(env.step(a)[0], again.step(a)[0])


@pytest.mark.parametrize("env_id", FAMILY_ENV_IDS)
def test_each_car_of_the_vector_env_is_the_single_env_seeded_alike(env_id):
    n, steps = 3, 40
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", max_episode_steps=25,
                        speed_range=(5.0, 20.0))
    singles = [gym.make(env_id, max_episode_steps=25, speed_range=(5.0, 20.0)) for _ in range(n)]
    obs, _ = venv.reset(seed=7)
    for i, e in enumerate(singles):
        np.testing.assert_array_equal(obs[i], e.reset(seed=7 + i)[0])
    rng = np.random.default_rng(0)
    pending = np.zeros(n, dtype=bool)
    for _ in range(steps):
        act = rng.uniform(-1.1, 1.1, size=venv.action_space.shape).astype(np.float32)
        obs, rew, term, trunc, _ = venv.step(act)
        for i, e in enumerate(singles):
            if pending[i]:                     # NEXT_STEP autoreset: the env resets without a seed
                o, _ = e.reset()
                assert rew[i] == 0.0
            else:
                o, r, te, tr, _ = e.step(act[i])
                assert (r, te, tr) == (rew[i], term[i], trunc[i])
            np.testing.assert_array_equal(obs[i], o)
        pending = term | trunc


def test_the_full_car_on_identical_tracks_scores_as_the_half_car():
    """Same seed, same road, the same current at both wheels of an axle: every reward, stroke and
    ISO 2631-1 channel of FullCarMR-v0 with tracks="identical" is HalfCarMR-v0's (to rounding), the
    roll rate and its weighted channel stay 0."""
    half = gym.make(MR_ENV, speed=15.0)
    full = gym.make(FULL_MR_ENV, speed=15.0, tracks="identical")
    oh, _ = half.reset(seed=11)
    of, _ = full.reset(seed=11)
    keys = halfcar_gym.envs.family.observation_keys(full.unwrapped.config)
    col = {k: i for i, k in enumerate(keys)}
    lay = half.unwrapped.layout
    hcol = {side: lay.column(f"stroke_{side}") for side in ("front", "rear")}
    rng = np.random.default_rng(1)
    rewards = []
    for _ in range(300):
        a = rng.uniform(-1, 1, 2)
        oh, rh, _, _, ih = half.step(a.astype(np.float32))
        of, rf, _, _, i_f = full.step(np.repeat(a, 2).astype(np.float32))
        rewards.append((rh, rf))
        for k in ("heave_acc_wk", "pitch_acc_we"):         # the ISO 2631-1 channels too
            assert i_f[k] == pytest.approx(ih[k], rel=1e-8, abs=1e-14)
        assert i_f["roll_acc_we"] < 1e-12
        for side in ("front", "rear"):
            assert of[col[f"stroke_{side}_left"]] == pytest.approx(float(oh[hcol[side]]), rel=1e-5,
                                                                   abs=1e-9)
        assert abs(of[col["roll_rate"]]) < 1e-9
    r = np.array(rewards)
    assert np.all(np.abs(r[:, 1] - r[:, 0]) <= RTOL * np.abs(r[:, 0]))


@pytest.mark.parametrize("env_id, kwargs, match", [
    (QUARTER_MR_ENV, {"tracks": "isotropic"}, "full car only"),
    (FULL_MR_ENV, {"side": "rear"}, "quarter car only"),
    (FULL_MR_ENV, {"tracks": "mirrored"}, "tracks"),
    (FULL_MR_ENV, {"anti_roll_rear": -5.0}, "anti_roll_rear"),
    (FULL_ACTIVE_ENV, {"damper": {}}, "damper"),
    (QUARTER_MR_ENV, {"speed": 80.0}, "speed"),
])
def test_bad_arguments_are_refused_by_name(env_id, kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make(env_id, **kwargs)


def test_a_nan_action_is_refused():
    env = gym.make(FULL_MR_ENV)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([0.0, np.nan, 0.0, 0.0], dtype=np.float32))


@pytest.mark.parametrize("actuator", [{}, {"action_rate_limit": 30.0, "computation_delay": True},
                                      {"events": [{"kind": "hump", "at": 15.0}, {"kind": "pothole", "at": 30.0}]},
                                      {"events": [{"kind": "hump", "at": 15.0}], "random_road": False}],
                         ids=["ideal-actuator", "rate-limited-delayed", "events", "events-on-a-flat-road"])
def test_the_full_car_on_identical_tracks_with_the_physical_limits_scores_as_the_half_car(actuator):
    """End stops and unilateral tyres on a rough road, with the actuator's rate limit and delay or
    road events across the road: rewards and lift-off times as HalfCarMR-v0's."""
    kw = dict(speed=12.0, road_class="E", end_stops=True, unilateral_tyres=True, **actuator)
    half = gym.make(MR_ENV, **kw)
    full = gym.make(FULL_MR_ENV, tracks="identical", **kw)
    half.reset(seed=4)
    full.reset(seed=4)
    rng = np.random.default_rng(2)
    lifted = 0.0
    for _ in range(400):
        a = rng.uniform(-1, 1, 2)
        _, rh, _, _, ih = half.step(a.astype(np.float32))
        _, rf, _, _, i_f = full.step(np.repeat(a, 2).astype(np.float32))
        assert abs(rf - rh) <= RTOL * abs(rh)
        assert i_f["lift_off_front_left"] == ih["lift_off_front"] and i_f["lift_off_rear_right"] == ih["lift_off_rear"]
        lifted += ih["lift_off_front"] + ih["lift_off_rear"]
    assert lifted > 0 or actuator.get("random_road") is False    # the limits act on the rough road


def test_sensor_noise_adds_its_standard_deviation_to_its_column_only():
    """Same seed with and without noise: the drives are the same, the observations differ in the
    noisy column by samples of the given standard deviation (4 standard errors over 1000 steps)."""
    std = 0.05
    clean = gym.make(QUARTER_MR_ENV)
    noisy = gym.make(QUARTER_MR_ENV, sensor_noise={"heave_rate": std})
    col = halfcar_gym.envs.family.observation_keys(noisy.unwrapped.config).index("heave_rate")
    o1, _ = clean.reset(seed=9)
    o2, _ = noisy.reset(seed=9)
    diffs = [o2[col] - o1[col]]
    for _ in range(999):
        a = np.float32([0.2])
        o1 = clean.step(a)[0]
        o2 = noisy.step(a)[0]
        diffs.append(o2[col] - o1[col])
        assert np.array_equal(np.delete(o1, col), np.delete(o2, col))
    d = np.array(diffs, dtype=float)
    assert abs(d.std() - std) < 4 * std / np.sqrt(2 * (d.size - 1)) + 1e-7
    with pytest.raises(ValueError, match="sensor_noise"):
        gym.make(QUARTER_MR_ENV, sensor_noise={"pitch_rate": 0.1})


def test_the_vector_env_with_noise_and_limits_is_the_single_env_seeded_alike():
    kw = dict(sensor_noise="default", end_stops=True, unilateral_tyres=True, road_class="D")
    venv = gym.make_vec(FULL_MR_ENV, num_envs=2, vectorization_mode="vector_entry_point", **kw)
    singles = [gym.make(FULL_MR_ENV, **kw) for _ in range(2)]
    obs, _ = venv.reset(seed=3)
    for i, e in enumerate(singles):
        np.testing.assert_array_equal(obs[i], e.reset(seed=3 + i)[0])
    act = np.full((2, 4), 0.3, dtype=np.float32)
    for _ in range(20):
        obs, *_ = venv.step(act)
        for i, e in enumerate(singles):
            np.testing.assert_array_equal(obs[i], e.step(act[i])[0])


def test_the_full_car_on_identical_tracks_randomized_alike_scores_as_the_half_car():
    """The mismatched car of the same draws (tyres, dampers, road class): rewards as HalfCarMR-v0's."""
    rand = {"tire_scale": (0.9, 1.1), "damper_scale": (0.8, 1.1), "road_class": ["C", "D"]}
    half = gym.make(MR_ENV, speed=12.0, randomize=rand)
    full = gym.make(FULL_MR_ENV, speed=12.0, tracks="identical", randomize=rand)
    _, ih = half.reset(seed=6)
    _, i_f = full.reset(seed=6)
    assert i_f["randomized"] == ih["randomized"]
    for _ in range(200):
        a = np.float32([0.3, -0.5])
        rh = half.step(a)[1]
        rf = full.step(np.repeat(a, 2))[1]
        assert abs(rf - rh) <= RTOL * abs(rh)


def test_a_payload_adds_to_the_body():
    env = gym.make(QUARTER_MR_ENV, randomize={"payload": (50.0, 100.0)})
    _, info = env.reset(seed=1)
    m = info["randomized"]["payload"]
    assert 50.0 <= m <= 100.0
    p = env.unwrapped.batch.car_params[0]
    assert 1.0 / p[2] == pytest.approx(env.unwrapped.config.vehicle.sprung_mass + m, rel=1e-12)
    with pytest.raises(ValueError, match="randomize"):
        gym.make(QUARTER_MR_ENV, randomize={"mass": (0, 1)})


def test_the_preview_sensor_as_it_is():
    """Latency: the samples are the road V * latency behind their points (the simulator's road
    read there); resolution: multiples of it; range: 0 beyond; noise: its standard deviation."""
    speed, lat, res = 10.0, 0.02, 0.001
    env = gym.make(FULL_MR_ENV, speed=speed, preview_error={"latency": lat, "resolution": res, "range": 3.0})
    obs, _ = env.reset(seed=2)
    for _ in range(50):
        obs = env.step(np.zeros(4, dtype=np.float32))[0]
    cfg = env.unwrapped.config
    keys = halfcar_gym.envs.family.observation_keys(cfg)
    d = np.asarray(cfg.preview)
    first = keys.index("preview_left_0.5m")
    seen = obs[first: first + 2 * d.size].astype(float).reshape(2, d.size)
    batch = env.unwrapped.batch
    road, i0 = batch.road_buffer()
    pos = (d - lat * speed) / (speed * batch.dt)
    k = np.floor(pos).astype(int)
    tracks = road[0]                                   # (2, M): left, right
    truth = tracks[:, i0 + k] + (pos - k) * (tracks[:, i0 + k + 1] - tracks[:, i0 + k])
    inside = d <= 3.0
    np.testing.assert_allclose(seen[:, inside], np.round(truth[:, inside] / res) * res, atol=1e-6)
    assert np.all(seen[:, ~inside] == 0.0)
    std = 0.003
    noisy = gym.make(QUARTER_MR_ENV, preview_error={"height_noise": std})
    clean = gym.make(QUARTER_MR_ENV)
    cols = [i for i, key in enumerate(halfcar_gym.envs.family.observation_keys(noisy.unwrapped.config))
            if key.startswith("preview")]
    diffs = [noisy.reset(seed=5)[0][cols] - clean.reset(seed=5)[0][cols]]
    for _ in range(199):
        a = np.float32([0.1])
        diffs.append(noisy.step(a)[0][cols] - clean.step(a)[0][cols])
    e = np.ravel(diffs).astype(float)
    assert abs(e.std() - std) < 4 * std / np.sqrt(2 * (e.size - 1)) + 1e-6


def test_reward_weights_weigh_the_info_terms():
    """Custom weights: the reward is minus the sum of the info terms, each the weight times the
    paper-weighted term over the paper's weight."""
    paper = gym.make(QUARTER_MR_ENV)
    names = paper.unwrapped.metric_names
    w = {k: 2.0 * (i + 1) for i, k in enumerate(names)}
    custom = gym.make(QUARTER_MR_ENV, reward_weights=w)
    paper.reset(seed=3)
    custom.reset(seed=3)
    pw = paper.unwrapped.reward_weights
    for _ in range(20):
        _, rp, _, _, ip = paper.step(np.float32([0.4]))
        _, rc, _, _, ic = custom.step(np.float32([0.4]))
        for k in names:
            assert ic[k] == pytest.approx(w[k] * ip[k] / pw[k], rel=1e-12)
        assert rc == pytest.approx(-sum(ic[k] for k in names), rel=1e-12)
    with pytest.raises(ValueError, match="reward_weights"):
        gym.make(QUARTER_MR_ENV, reward_weights={"heave_acc": 1.0})


def test_the_vector_env_reports_the_randomized_cars():
    venv = gym.make_vec(FULL_MR_ENV, num_envs=2, vectorization_mode="vector_entry_point",
                        randomize={"tire_scale": (0.9, 1.1)})
    _, info = venv.reset(seed=0)
    single = gym.make(FULL_MR_ENV, randomize={"tire_scale": (0.9, 1.1)})
    for i in range(2):
        assert info["randomized"][i] == single.reset(seed=i)[1]["randomized"]
