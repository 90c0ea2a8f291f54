"""The world options of the environments (halfcar_gym.envs.world): sensor noise, preview errors,
actuator rate limit and computation delay, per-episode model mismatch.  Each is checked against
an independent reference: the same env without the option, a plain env built with the drawn
parameters, or the bound the option promises."""

import dataclasses
import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import halfcar_gym  # noqa: F401
from halfcar_gym import registry
from halfcar_gym.envs.config import EnvArgumentError, build_config
from halfcar_gym.envs.vector import HalfCarMRVectorEnv
from halfcar_gym.physics.params import MRDamperParams, VehicleParams

MR = "halfcar_gym/HalfCarMR-v0"
ACTIVE = "halfcar_gym/HalfCarActive-v0"
ALL_ON = dict(sensor_noise="default", preview_error="default", action_rate_limit=20.0,
              computation_delay=True, randomize="default")
PERIOD = 0.005


def _actions(n, seed=0, shape=(2,)):
    return np.random.default_rng(seed).uniform(-1, 1, size=(n, *shape))


def _run(env, actions, seed):
    obs, info = env.reset(seed=seed)
    out, infos = [obs], [info]
    for a in actions:
        obs, _, term, trunc, info = env.step(a)
        out.append(obs)
        infos.append(info)
        assert not term
    return np.array(out), infos


def test_defaults_are_the_nominal_world():
    c = build_config("semi-active")
    off = build_config("semi-active", sensor_noise=None, preview_error=None, action_rate_limit=None,
                       computation_delay=False, randomize=None)
    assert c == off
    assert c.sensor_noise == () and c.preview_error is None and c.randomize is None


def test_sensor_noise_statistics():
    """Noisy minus clean observation (same seed, same actions): zero mean, the given std."""
    n, sd, h = 2000, 0.3, 0.002
    acts = _actions(n)
    clean, _ = _run(gym.make(MR, max_episode_steps=None), acts, 4)
    noisy_env = gym.make(MR, max_episode_steps=None, sensor_noise={"heave_acc": sd, "stroke_front": 1e-3},
                         preview_error={"height_noise": h})
    noisy, _ = _run(noisy_env, acts, 4)
    layout = noisy_env.unwrapped.layout
    diff = noisy.astype(np.float64) - clean
    for key, s in (("heave_acc", sd), ("stroke_front", 1e-3)):
        d = diff[:, layout.column(key)]
        m = d.size
        # std of a sample std ~ s / sqrt(2 m); of a mean s / sqrt(m); 5 sigma (float32 rounding << s)
        assert abs(d.std() - s) < 5 * s / math.sqrt(2 * m)
        assert abs(d.mean()) < 5 * s / math.sqrt(m)
    d = diff[:, layout.preview].ravel()
    assert abs(d.std() - h) < 5 * h / math.sqrt(2 * d.size)
    untouched = [layout.column(k) for k in ("heave_rate", "pitch_acc", "applied_front", "speed")]
    assert np.array_equal(noisy[:, untouched], clean[:, untouched])


def test_all_options_reproduce_bitwise_with_a_seed():
    acts = _actions(200, 1)
    a, ia = _run(gym.make(MR, **ALL_ON), acts, 11)
    b, ib = _run(gym.make(MR, **ALL_ON), acts, 11)
    assert a.tobytes() == b.tobytes()
    assert ia[0]["randomized"] == ib[0]["randomized"]
    c, _ = _run(gym.make(MR, **ALL_ON), acts, 12)
    assert not np.array_equal(a, c)


@pytest.mark.parametrize("env_id,vec", [(MR, HalfCarMRVectorEnv)])
def test_vector_env_equals_single_env_car_by_car(env_id, vec):
    """N cars with every option on, across an autoreset, against single envs seeded s + i."""
    n, steps, seed = 3, 70, 7           # beyond one block of noise draws (NOISE_BLOCK = 64)
    kw = dict(ALL_ON, speed_range=(6.0, 14.0))
    venv = vec(num_envs=n, max_episode_steps=steps, **kw)
    acts = _actions(steps + 10, 2, shape=(n, 2))
    vobs, vinfo = venv.reset(seed=seed)
    vout = [vobs]
    v_reset_info = None
    for t in range(steps + 10):
        vobs, _, _, _, info = venv.step(acts[t])
        vout.append(vobs)
        if t == steps:
            v_reset_info = info
    vout = np.array(vout)
    for i in range(n):
        env = gym.make(env_id, max_episode_steps=steps, **kw)
        obs, info = env.reset(seed=seed + i)
        assert info["randomized"]["payload"] == vinfo["randomized"]["payload"][i]
        assert info["randomized"]["road_class"] == vinfo["randomized"]["road_class"][i]
        single = [obs]
        for t in range(steps):
            obs, _, _, trunc, _ = env.step(acts[t, i])
            single.append(obs)
        assert trunc
        obs, info = env.reset()                          # the vector env's autoreset step
        single.append(obs)
        assert v_reset_info["_randomized"][i]
        assert info["randomized"]["tire_scale"] == v_reset_info["randomized"]["tire_scale"][i]
        for t in range(steps + 1, steps + 10):
            obs, *_ = env.step(acts[t, i])
            single.append(obs)
        assert np.array(single).tobytes() == vout[:, i].tobytes()


def test_latency_reads_the_road_v_latency_behind():
    """With latency = k control periods the preview shows what the ideal sensor showed k steps
    earlier (the front wheel was V * latency behind)."""
    k = 4
    acts = _actions(60, 3)
    ideal_env = gym.make(MR, speed=12.0)
    ideal, _ = _run(ideal_env, acts, 5)
    late_env = gym.make(MR, speed=12.0, preview_error={"latency": k * PERIOD})
    late, _ = _run(late_env, acts, 5)
    cols = late_env.unwrapped.layout.preview
    np.testing.assert_allclose(late[k:, cols], ideal[:-k, cols], rtol=0, atol=1e-7)
    assert not np.allclose(late[:, cols], ideal[:, cols], rtol=0, atol=1e-5)


def test_latency_reads_the_stored_road_v_latency_behind_with_a_full_wheelbase_memory():
    """A road memory of the whole wheelbase with latency: the stored samples are those the ideal
    sensor stored k steps earlier (read up to V * latency behind the rear wheel), on the same road."""
    k, kw = 4, dict(speed=12.0, road_memory=VehicleParams().wheelbase)
    acts = _actions(60, 3)
    ideal, _ = _run(gym.make(MR, **kw), acts, 5)
    late_env = gym.make(MR, **kw, preview_error={"latency": k * PERIOD})
    late, _ = _run(late_env, acts, 5)
    layout = late_env.unwrapped.layout
    cols = np.r_[layout.preview, layout.memory]
    assert layout.memory_points[-1] == pytest.approx(-VehicleParams().wheelbase, abs=0.5)
    np.testing.assert_allclose(late[k:, cols], ideal[:-k, cols], rtol=0, atol=1e-7)
    np.testing.assert_array_equal(late[:, :layout.preview.start], ideal[:, :layout.preview.start])   # same road


def test_preview_range_and_resolution():
    res, rng_m = 0.004, 2.0
    acts = _actions(50, 4)
    env = gym.make(MR, road_class="D", preview_error={"range": rng_m, "resolution": res})
    got, _ = _run(env, acts, 6)
    ideal, _ = _run(gym.make(MR, road_class="D"), acts, 6)
    cols = env.unwrapped.layout.preview
    far = env.unwrapped.preview_distances > rng_m
    g, i = got[:, cols].astype(np.float64), ideal[:, cols].astype(np.float64)
    assert np.all(g[:, far] == 0.0)
    near = ~far
    q = g[:, near] / res
    np.testing.assert_allclose(q, np.round(q), atol=1e-4)          # multiples of the resolution
    assert np.all(np.abs(g[:, near] - i[:, near]) <= res / 2 + 1e-6)
    assert np.any(g[:, near] != i[:, near])


@pytest.mark.parametrize("env_id,key,rate", [(ACTIVE, "forces", 2e4), (MR, "currents", 30.0)])
def test_rate_limit_bounds_the_applied_change(env_id, key, rate):
    """|change of the applied action per control period| <= rate x period (active: reached)."""
    acts = _actions(300, 5)
    env = gym.make(env_id, action_rate_limit=rate)
    _, infos = _run(env, acts, 8)
    applied = np.array([inf[key] for inf in infos])
    change = np.abs(np.diff(applied, axis=0))
    assert change.max() <= rate * PERIOD * (1 + 1e-12) + 1e-12
    if key == "forces":                      # no lag: the limit is reached on large commands
        assert change.max() == pytest.approx(rate * PERIOD, rel=1e-9)
    free, finf = _run(gym.make(env_id), acts, 8)
    assert np.abs(np.diff([inf[key] for inf in finf], axis=0)).max() > 2 * rate * PERIOD


@pytest.mark.parametrize("env_id,zero", [(ACTIVE, 0.0), (MR, -1.0)])
def test_computation_delay_is_one_period_shift(env_id, zero):
    """Delayed actions a_t equal undelayed a_{t-1}, the first step applying the reset command 0."""
    acts = _actions(80, 6)
    late, _ = _run(gym.make(env_id, computation_delay=True), acts, 9)
    shifted = np.vstack([np.full((1, 2), zero), acts[:-1]])
    ideal, _ = _run(gym.make(env_id), shifted, 9)
    assert late.tobytes() == ideal.tobytes()


def test_rate_limit_and_delay_compose_in_that_order():
    acts = _actions(80, 7)
    both, _ = _run(gym.make(ACTIVE, computation_delay=True, action_rate_limit=1e4), acts, 3)
    shifted = np.vstack([np.zeros((1, 2)), acts[:-1]])
    ref, _ = _run(gym.make(ACTIVE, action_rate_limit=1e4), shifted, 3)
    assert both.tobytes() == ref.tobytes()


def test_randomize_draws_inside_ranges_and_in_info():
    rand = {"payload": (50.0, 120.0), "tire_scale": (0.8, 0.9), "damper_scale": (1.0, 1.2),
            "road_class": ["B", "C", "D"]}
    env = gym.make(MR, randomize=rand)
    seen = set()
    for s in range(30):
        _, info = env.reset(seed=s)
        d = info["randomized"]
        assert 50.0 <= d["payload"] <= 120.0 and 0.8 <= d["tire_scale"] <= 0.9
        assert 1.0 <= d["damper_scale"] <= 1.2
        seen.add(d["road_class"])
    assert seen == {"B", "C", "D"}
    cfg = env.unwrapped.config                      # the config stays nominal
    assert cfg.vehicle == VehicleParams() and cfg.damper_front == MRDamperParams()


def test_fixed_randomization_equals_a_car_built_with_those_parameters():
    """A degenerate draw (low == high) gives the car built directly with those parameters: heavier
    body with the pitch inertia scaled by (M + m) / M, stiffer tyres, scaled damper force
    coefficients, the other road class."""
    m, ts, ds = 150.0, 1.2, 0.7
    v0, d0 = VehicleParams(), MRDamperParams()
    vehicle = dataclasses.replace(v0, sprung_mass=v0.sprung_mass + m,
                                  pitch_inertia=v0.pitch_inertia * ((v0.sprung_mass + m) / v0.sprung_mass),
                                  tire_front=v0.tire_front * ts, tire_rear=v0.tire_rear * ts)
    damper = dataclasses.replace(d0, **{f: getattr(d0, f) * ds
                                        for f in ("alpha_a", "alpha_b", "c1_a", "c1_b", "c2_a", "c2_b")})
    acts = _actions(200, 8)
    got, infos = _run(gym.make(MR, randomize={"payload": (m, m), "tire_scale": [ts, ts], "damper_scale": (ds, ds),
                                              "road_class": ["C"]}), acts, 10)
    assert infos[0]["randomized"] == {"payload": m, "tire_scale": ts, "damper_scale": ds, "road_class": "C"}
    ref, _ = _run(gym.make(MR, vehicle=vehicle, damper_front=damper, damper_rear=damper, road_class="C"), acts, 10)
    np.testing.assert_allclose(got, ref, rtol=1e-6, atol=1e-9)
    nominal, _ = _run(gym.make(MR, road_class="C"), acts, 10)
    assert not np.allclose(got, nominal, rtol=1e-3, atol=1e-6)


def test_model_based_policy_keeps_the_nominal_model():
    """hinf-equivalent's currents on the same observations do not change with randomize."""
    nominal = gym.make(MR)
    mismatched = gym.make(MR, randomize={"payload": (300.0, 300.0), "tire_scale": (0.7, 0.7),
                                         "damper_scale": (0.5, 0.5)})
    p0 = registry.make("hinf-equivalent", nominal)
    p1 = registry.make("hinf-equivalent", mismatched)
    obs, _ = mismatched.reset(seed=3)
    for a in _actions(100, 9):
        np.testing.assert_array_equal(p1.act(obs), p0.act(obs))
        obs, *_ = mismatched.step(a)


@pytest.mark.parametrize("env_id", [MR, ACTIVE])
def test_gymnasium_checker_with_all_options(env_id):
    kw = dict(ALL_ON, action_rate_limit=20.0 if env_id == MR else 2e4)
    if env_id == ACTIVE:
        kw["randomize"] = {"payload": (0.0, 150.0), "tire_scale": (0.9, 1.1), "road_class": ["C", "D"]}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make(env_id, **kw).unwrapped, skip_render_check=True)


@pytest.mark.rl
def test_sb3_checker_with_all_options():
    sb3 = pytest.importorskip("stable_baselines3.common.env_checker")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3.check_env(gym.make(MR, **ALL_ON), warn=True)


@pytest.mark.parametrize("kwargs,names", [
    ({"sensor_noise": {"heave_acc": -0.1}}, "sensor_noise['heave_acc']"),
    ({"sensor_noise": {"heave_jerk": 0.1}}, "sensor_noise: unknown key 'heave_jerk'"),
    ({"sensor_noise": {"preview": 0.1}}, "sensor_noise: unknown key 'preview'"),
    ({"sensor_noise": "loud"}, "sensor_noise must be"),
    ({"preview_error": {"height_noise": -1e-3}}, "preview_error['height_noise']"),
    ({"preview_error": {"lag": 0.1}}, "preview_error: unknown key 'lag'"),
    ({"preview_error": {"latency": 1.5}, "speed": 20.0}, "preview_error['latency']"),
    ({"preview_error": "default", "preview_distance": 0.0}, "preview_error needs a preview"),
    ({"action_rate_limit": 0.0}, "action_rate_limit"),
    ({"computation_delay": 1}, "computation_delay"),
    ({"randomize": {"payload": (-1300.0, 0.0)}}, "randomize['payload']"),
    ({"randomize": {"payload": (0.0, 500.0)}, "stroke_limit": 0.05}, "randomize['payload']: high"),
    ({"randomize": {"tire_scale": (1.2, 0.9)}}, "randomize['tire_scale'] must have low <= high"),
    ({"randomize": {"damper_scale": (0.0, 1.0)}}, "randomize['damper_scale'] low"),
    ({"randomize": {"road_class": ["C", "Q"]}}, "randomize['road_class']"),
    ({"randomize": {"mass": (0, 1)}}, "randomize: unknown key 'mass'"),
])
def test_bad_options_get_one_line_errors(kwargs, names):
    with pytest.raises(EnvArgumentError) as exc:
        gym.make(MR, **kwargs)
    msg = str(exc.value)
    assert names in msg and "\n" not in msg
