"""The single environments HalfCarMR-v0 and HalfCarActive-v0 (gymnasium API, physics, docs)."""

import inspect
import math
import re
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from scipy import stats

import halfcar_gym
from halfcar_gym.analysis.montecarlo import simulate_rms
from halfcar_gym.envs.config import EnvArgumentError
from halfcar_gym.envs.halfcar_active import HalfCarActiveEnv
from halfcar_gym.envs.halfcar_mr import HalfCarMREnv
from halfcar_gym.envs.observation import observation_entries
from halfcar_gym.physics.metrics import METRIC_NAMES
from halfcar_gym.physics.params import RoadParams, VehicleParams

MR = "halfcar_gym/HalfCarMR-v0"
ACTIVE = "halfcar_gym/HalfCarActive-v0"
IDS = (MR, ACTIVE)
# rho_1 .. rho_8 of Eq. (26) as printed in the paper, section 5.3
PAPER_RHO = (1.0, 1.0, 31.623, 98.958, 5551.6, 1224.1, 1.64e-6, 2.11e-8)
VARIANTS = ({}, {"observation": "full", "speed_range": (5.0, 20.0), "preview_distance": 0.0},
            {"road_class": "F", "preview_points": 3, "stroke_limit": 0.2, "road_memory": 2.0})


def rollout(env, seed, n, action_seed=1, low=-1.0, high=1.0):
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(action_seed)
    out = [obs]
    rewards = []
    for _ in range(n):
        obs, r, term, trunc, _ = env.step(rng.uniform(low, high, 2).astype(np.float32))
        out.append(obs)
        rewards.append(r)
        if term or trunc:
            break
    return np.array(out), np.array(rewards)


# ------------------------------------------------------------------ API checkers
def test_registered_ids():
    assert set(IDS) <= set(gym.registry)
    for env_id in IDS:
        spec = gym.spec(env_id)
        assert spec.max_episode_steps == 2000
        assert isinstance(spec.entry_point, str) and isinstance(spec.vector_entry_point, str)
    assert halfcar_gym.__version__ == "0.1.0"


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("kwargs", VARIANTS, ids=["default", "full-range-nopreview", "roughF-limit"])
def test_gymnasium_check_env_without_warnings(env_id, kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make(env_id, **kwargs)
        check_env(env.unwrapped)
        env.close()


def test_import_is_light():
    """Importing the package registers the ids without compiling or importing the models."""
    import subprocess
    import sys
    code = ("import sys, halfcar_gym; heavy = [m for m in ('numba', 'torch', 'matplotlib', "
            "'stable_baselines3', 'halfcar_gym.physics.kernels', 'halfcar_gym.envs.config', "
            "'halfcar_gym.envs.core') if m in sys.modules]; "
            "print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


# ------------------------------------------------------------------ documentation
def _table(doc: str, first: int):
    """Rows (num, observation, min, max, unit) of the Markdown table starting after line ``first``."""
    rows = []
    for line in doc.splitlines()[first:]:
        line = line.strip()
        if not line.startswith("|"):
            if rows:
                break
            continue
        cells = [c.strip() for c in line.strip("|").split("|")]
        if cells[0] in ("Num",) or set(cells[0]) <= {"-"}:
            continue
        rows.append(cells)
    return rows


def _tables(cls):
    doc = inspect.getdoc(cls)
    starts = [i for i, line in enumerate(doc.splitlines()) if line.strip().startswith("| Num |")]
    assert len(starts) == 2, "expected a measured and a full observation table"
    return [_table(doc, s) for s in starts]


@pytest.mark.parametrize("cls, env_id", [(HalfCarMREnv, MR), (HalfCarActiveEnv, ACTIVE)])
def test_observation_tables_match_the_spaces(cls, env_id):
    for rows, kwargs in zip(_tables(cls), ({}, {"observation": "full"})):
        env = gym.make(env_id, **kwargs)
        space = env.observation_space
        entries = observation_entries(env.unwrapped.config)
        assert space.shape == (len(entries),)
        listed = [r for r in rows if r[0] != "..."]
        nums = [int(r[0]) for r in listed]
        assert nums[-1] == space.shape[0] - 1, "last table row must be the last observation entry"
        gaps = [(a, b) for a, b in zip(nums, nums[1:]) if b != a + 1]
        assert len(gaps) == sum(r[0] == "..." for r in rows)   # an ellipsis row covers each gap
        if not gaps:
            assert len(rows) == space.shape[0]
        for num, name, lo, hi, unit in listed:
            i = int(num)
            assert name == entries[i].name
            assert unit == entries[i].unit
            assert float(lo) == pytest.approx(space.low[i], rel=1e-6)
            assert float(hi) == pytest.approx(space.high[i], rel=1e-6)


@pytest.mark.parametrize("cls", [HalfCarMREnv, HalfCarActiveEnv])
def test_docstring_sections_and_every_argument_documented(cls):
    doc = inspect.getdoc(cls)
    heads = re.findall(r"^## (.+)$", doc, flags=re.M)
    assert heads == ["Description", "Action Space", "Observation Space", "Rewards", "Starting State",
                     "Episode End", "Arguments", "Version History"]
    args_section = doc.split("## Arguments")[1].split("## Version History")[0]
    for name in inspect.signature(cls.__init__).parameters:
        if name != "self":
            assert f"``{name}``" in args_section, f"argument {name} is not documented"


# ------------------------------------------------------------------ actions
@pytest.mark.parametrize("a", [-1.0, -0.5, 0.0, 0.25, 1.0])
def test_mr_action_maps_linearly_onto_currents(a):
    env = gym.make(MR)
    env.reset(seed=0)
    obs, _, _, _, info = env.step(np.array([a, -a], dtype=np.float32))
    expect = [(a + 1) / 2 * 1.5, (-a + 1) / 2 * 1.5]
    np.testing.assert_allclose(info["currents"], expect, rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(obs[10:12], expect, rtol=1e-6, atol=1e-7)
    assert info["action_clipped"] is False


def test_active_action_maps_onto_forces():
    env = gym.make(ACTIVE, force_max=3000.0)
    env.reset(seed=0)
    obs, _, _, _, info = env.step(np.array([0.5, -0.25], dtype=np.float32))
    np.testing.assert_allclose(info["forces"], [1500.0, -750.0])
    np.testing.assert_allclose(obs[10:12], [1500.0, -750.0])
    assert env.observation_space.high[10] == 3000.0


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("bad", [[np.nan, 0.0], [0.0, np.inf], [-np.inf, 0.5]])
def test_non_finite_action_raises(env_id, bad):
    env = gym.make(env_id).unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array(bad, dtype=np.float32))


def test_action_containers_step_alike():
    """A list, a tuple, a (1, 2) array, an int array: the same action as the float array of its values."""
    def first_step(action):
        env = gym.make(MR).unwrapped
        env.reset(seed=3)
        return env.step(action)[0]
    ref = first_step(np.array([1.0, 0.0]))
    for action in ([1.0, 0.0], (1, 0), np.array([[1.0, 0.0]]), np.array([1, 0]), np.array([1.0, 0.0], np.float32)):
        np.testing.assert_array_equal(first_step(action), ref)


@pytest.mark.parametrize("bad", ["ab", np.array(["a", "b"]), [None, "x"]])
def test_non_numeric_action_raises(bad):
    env = gym.make(MR).unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must be 2 real numbers"):
        env.step(bad)


def test_wrong_action_shape_raises():
    env = gym.make(MR).unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3, dtype=np.float32))


@pytest.mark.parametrize("env_id", IDS)
def test_out_of_space_action_is_clipped_and_flagged(env_id):
    a, b = gym.make(env_id).unwrapped, gym.make(env_id).unwrapped
    a.reset(seed=4)
    b.reset(seed=4)
    for _ in range(5):
        oa, ra, *_, ia = a.step(np.array([2.5, -7.0], dtype=np.float32))
        ob, rb, *_, ib = b.step(np.array([1.0, -1.0], dtype=np.float32))
        assert ia["action_clipped"] is True and ib["action_clipped"] is False
        np.testing.assert_array_equal(oa, ob)
        assert ra == rb


def test_step_before_reset_raises():
    env = HalfCarMREnv()
    with pytest.raises(gym.error.ResetNeeded):
        env.step(np.zeros(2, dtype=np.float32))


# ------------------------------------------------------------------ constructor validation
@pytest.mark.parametrize("env_id, kwargs, name", [
    (MR, {"speed": 0.0}, "speed"),
    (MR, {"speed": 80.0}, "speed"),
    (MR, {"speed_range": (12.0, 5.0)}, "speed_range"),
    (MR, {"speed_range": (0.5, 5.0)}, "speed_range"),
    (MR, {"speed": 10.0, "speed_range": (5.0, 20.0)}, "speed_range"),
    (MR, {"speed_choices": ()}, "speed_choices"),
    (MR, {"speed_choices": (5.0, 60.0)}, "speed_choices"),
    (MR, {"speed_choices": 5.0}, "speed_choices"),
    (MR, {"speed_range": (5.0, 20.0), "speed_choices": (5.0, 20.0)}, "speed_choices"),
    (MR, {"road_class": "Z"}, "road_class"),
    (MR, {"road_class": 4}, "road_class"),
    (MR, {"road_class": "DD"}, "road_class"),
    (MR, {"road": RoadParams(variance=2.0)}, "road.variance"),
    (MR, {"speed": True}, "speed"),
    (MR, {"speed": "10"}, "speed"),
    (MR, {"sub_step": 1e-6}, "sub_step"),
    (MR, {"sub_step": 0.0}, "sub_step"),
    (MR, {"control_period": 0.0}, "control_period"),
    (MR, {"control_period": 2.0}, "control_period"),
    (MR, {"vehicle": VehicleParams(a=10.0, b=15.0)}, "wheelbase"),
    (MR, {"stroke_limit": True}, "stroke_limit"),
    (MR, {"road": RoadParams(), "road_class": "C"}, "road_class"),
    (MR, {"sub_step": 0.02}, "sub_step"),
    (MR, {"control_period": 0.0012}, "control_period"),
    (MR, {"control_period": 0.0001}, "control_period"),
    (MR, {"preview_distance": -1.0}, "preview_distance"),
    (MR, {"preview_points": 2.5}, "preview_points"),
    (MR, {"preview_points": -1}, "preview_points"),
    (MR, {"road_memory": -0.5}, "road_memory"),
    (MR, {"road_memory": 3.0}, "road_memory"),                  # beyond the wheelbase a + b
    (MR, {"road_memory": 1.0, "preview_distance": 0.0}, "road_memory"),
    (MR, {"road_memory": 2.0, "preview_distance": 1e-3}, "road_memory"),      # 20001 stored points
    (MR, {"observation": "pixels"}, "observation"),
    (MR, {"reward_weights": "uniform"}, "reward_weights"),
    (MR, {"reward_weights": "normalized", "sub_step": 0.01, "control_period": 0.01, "integrator": "fixed"},
     "reward_weights"),                                                                       # diverges
    (MR, {"reward_weights": {"heave_acc": 1.0}}, "reward_weights"),
    (MR, {"reward_weights": dict.fromkeys(METRIC_NAMES, -1.0)}, "reward_weights"),
    (MR, {"stroke_limit": 0.0}, "stroke_limit"),
    (MR, {"divergence_penalty": math.nan}, "divergence_penalty"),
    (MR, {"vehicle": "heavy"}, "vehicle"),
    (ACTIVE, {"force_max": -5.0}, "force_max"),
    (ACTIVE, {"force_max": math.inf}, "force_max"),
])
def test_invalid_arguments_raise_value_error_naming_them(env_id, kwargs, name):
    with pytest.raises(ValueError, match=re.escape(name)) as err:
        gym.make(env_id, **kwargs)
    msg = str(err.value)
    if any(isinstance(v, float) for v in kwargs.values()):   # numeric ranges are stated
        assert "[" in msg or "(" in msg or "multiple" in msg or "not both" in msg


def test_sub_step_longer_than_the_control_period_names_both():
    with pytest.raises(ValueError, match="sub_step") as err:
        gym.make(MR, sub_step=0.01)                     # control_period = 0.005 s by default
    assert "control_period = 0.005 s" in str(err.value) and "sub_step = 0.01 s" in str(err.value)
    assert gym.make(MR, sub_step=0.01, control_period=0.02).unwrapped.config.substeps == 2


def test_road_class_is_case_insensitive():
    for c in "abcdef":
        lower = gym.make(MR, road_class=c).unwrapped.config.road
        assert lower == gym.make(MR, road_class=c.upper()).unwrapped.config.road == RoadParams.iso8608(c.upper())
    for c in "gH":                                   # refused in either case, with the reason
        with pytest.raises(EnvArgumentError, match=f"road_class '{c.upper()}' is refused"):
            gym.make(MR, road_class=c)


def test_unknown_render_mode_raises():
    with pytest.raises(ValueError, match="render_mode"):
        HalfCarMREnv(render_mode="ansi")


def test_model_specific_arguments_are_rejected_by_the_other_model():
    with pytest.raises(TypeError):
        gym.make(MR, force_max=1000.0)
    with pytest.raises(TypeError):
        gym.make(ACTIVE, damper_front=None)


# ------------------------------------------------------------------ seeding
@pytest.mark.parametrize("env_id", IDS)
def test_reset_with_seed_reproduces_an_episode_exactly(env_id):
    env = gym.make(env_id, speed_range=(4.0, 25.0))
    first = rollout(env, 11, 300)
    rollout(env, 99, 137)                       # another episode in between moves the buffers
    again = rollout(env, 11, 300)
    np.testing.assert_array_equal(first[0], again[0])
    np.testing.assert_array_equal(first[1], again[1])
    other = rollout(env, 12, 300)
    assert not np.array_equal(first[0][:, 13:], other[0][:, 13:])   # another road


def test_reset_without_seed_continues_the_generator():
    a, b = gym.make(MR, speed_range=(5.0, 20.0)), gym.make(MR, speed_range=(5.0, 20.0))
    oa0, _ = a.reset(seed=3)
    ob0, _ = b.reset(seed=3)
    oa1, _ = a.reset()
    ob1, _ = b.reset()
    np.testing.assert_array_equal(oa1, ob1)
    assert not np.array_equal(oa0, oa1)


def test_speed_range_draws_speeds_in_range_and_observes_them():
    env = gym.make(MR, speed_range=(6.0, 18.0))
    env.reset(seed=0)
    speeds = []
    for _ in range(20):
        obs, _ = env.reset()
        speeds.append(env.unwrapped.speed)
        assert obs[12] == np.float32(env.unwrapped.speed)
    assert min(speeds) >= 6.0 and max(speeds) <= 18.0
    assert len(set(speeds)) == 20


def test_speed_choices_draw_each_listed_speed_alike():
    """400 episodes over 4 speeds: only those speeds, each within 4 binomial standard deviations
    of 100 (sd = sqrt(400 * 1/4 * 3/4) = 8.7); the observation carries the drawn speed."""
    choices = (5.0, 10.0, 15.0, 24.0)
    env = gym.make(MR, speed_choices=choices)
    env.reset(seed=3)
    speeds = []
    for _ in range(400):
        obs, _ = env.reset()
        speeds.append(env.unwrapped.speed)
        assert obs[12] == np.float32(env.unwrapped.speed)
    counts = {v: speeds.count(v) for v in choices}
    assert sum(counts.values()) == 400
    sd = np.sqrt(400 * 0.25 * 0.75)
    assert all(abs(c - 100) < 4 * sd for c in counts.values()), counts
    cfg = env.unwrapped.config
    assert (cfg.speed_low, cfg.speed_high) == (5.0, 24.0)


def test_evaluation_runs_a_speed_drawing_env_at_the_speed_asked():
    from halfcar_gym.envs.config import at_fixed_speed
    from halfcar_gym.evaluation.evaluate import evaluate

    kw = {"speed_choices": (5.0, 20.0), "speed_range": (5.0, 20.0), "preview_points": 4}
    assert at_fixed_speed(kw) == {"preview_points": 4}
    soft = type("Soft", (), {"predict": lambda self, obs, **k: (np.full((len(obs), 2), -1.0, np.float32), None)})()
    a = evaluate(soft, 12.0, env_kwargs={"speed_choices": (5.0, 20.0)}, realizations=2, duration=0.5, transient=0.1)
    b = evaluate(soft, 12.0, env_kwargs={}, realizations=2, duration=0.5, transient=0.1)
    assert a.speed == 12.0 and a.J == b.J


# ------------------------------------------------------------------ observations
def test_full_observation_is_the_mechanical_state():
    env = gym.make(MR, observation="full")
    env.reset(seed=2)
    for _ in range(30):
        obs, *_ = env.step(np.array([0.1, 0.7], dtype=np.float32))
    state = env.unwrapped.batch.state[0]
    np.testing.assert_array_equal(obs[:8], state[:8].astype(np.float32))
    assert obs.shape == (21,)


def test_measured_strokes_and_rates_from_the_state():
    env = gym.make(MR)
    env.reset(seed=5)
    a, b = VehicleParams().a, VehicleParams().b
    for _ in range(40):
        obs, *_ = env.step(np.array([-0.3, 0.4], dtype=np.float32))
    x = env.unwrapped.batch.state[0]
    expect = [x[0] + a * x[2] - x[4], x[0] - b * x[2] - x[6], x[1] + a * x[3] - x[5],
              x[1] - b * x[3] - x[7], x[1], x[3]]
    np.testing.assert_allclose(obs[:6], expect, rtol=1e-6, atol=1e-12)


def test_body_accelerations_are_the_derivatives_of_the_observed_rates():
    """Central differences of heave and pitch rates at a 0.5 ms control period."""
    dt = 0.0005
    env = gym.make(MR, control_period=dt, max_episode_steps=2001)
    env.reset(seed=3)
    obs = np.array([env.step(np.array([0.3, -0.2], dtype=np.float32))[0] for _ in range(2000)], float)
    for acc, rate in ((6, 4), (7, 5)):
        fd = (obs[2:, rate] - obs[:-2, rate]) / (2 * dt)
        scale = np.sqrt(np.mean(obs[1:-1, acc] ** 2))
        assert np.max(np.abs(fd - obs[1:-1, acc])) < 0.01 * scale


def test_wheel_accelerations_obey_newton_at_the_wheels():
    """m_w ydd_w = -K_t (y_w - h_w) - s_w, with the suspension forces s_f, s_r solved from the
    observed body accelerations (M ydd_c = s_f + s_r, I thdd = a s_f - b s_r)."""
    v = VehicleParams()
    env = gym.make(MR)
    env.reset(seed=8)
    for _ in range(200):
        obs, *_ = env.step(np.array([0.6, -0.6], dtype=np.float32))
        car = env.unwrapped.batch
        x = car.state[0]
        hf, hr = car.wheel_road(0)
        acc_c, acc_th = float(obs[6]), float(obs[7])
        s_f = (v.b * v.sprung_mass * acc_c + v.pitch_inertia * acc_th) / v.wheelbase
        s_r = (v.a * v.sprung_mass * acc_c - v.pitch_inertia * acc_th) / v.wheelbase
        wf = (-v.tire_front * (x[4] - hf) - s_f) / v.unsprung_mass_front
        wr = (-v.tire_rear * (x[6] - hr) - s_r) / v.unsprung_mass_rear
        np.testing.assert_allclose(obs[8:10], [wf, wr], rtol=2e-5, atol=1e-3)


@pytest.mark.parametrize("speed, distance, points", [(10.0, 2.0, 4), (7.0, 2.1, 6), (20.0, 5.0, 10)])
def test_preview_is_the_road_the_front_wheel_meets_d_over_v_later(speed, distance, points):
    period = 0.005
    env = gym.make(MR, speed=speed, preview_distance=distance, preview_points=points)
    obs, _ = env.reset(seed=21)
    car = env.unwrapped.batch
    d = distance * np.arange(1, points + 1) / points
    lag_steps = np.rint(d / speed / period).astype(int)         # d / V is a whole number of steps
    np.testing.assert_allclose(lag_steps * period * speed, d, rtol=1e-12)
    previews, front = [obs[13:]], [car.wheel_road(0)[0]]
    for _ in range(lag_steps[-1] + 60):
        obs, *_ = env.step(np.array([0.0, 0.0], dtype=np.float32))
        previews.append(obs[13:])
        front.append(car.wheel_road(0)[0])
    previews, front = np.array(previews), np.array(front)
    for k, m in enumerate(lag_steps):
        met_later = front[m:]
        seen = previews[: len(previews) - m, k]
        np.testing.assert_allclose(seen, met_later.astype(np.float32), rtol=1e-6, atol=1e-9)
    assert np.std(front) > 1e-3                                   # a real road, not zeros


def test_stored_road_is_the_previewed_road_the_front_wheel_has_passed():
    speed, period = 10.0, 0.005                    # the 0.5 m spacing is 10 control steps
    env = gym.make(MR, speed=speed, road_memory=2.814)
    cfg = env.unwrapped.config
    assert cfg.memory == (0.0, -0.5, -1.0, -1.5, -2.0, -2.5)
    assert env.observation_space.shape == (13 + 10 + 6,)
    car = env.unwrapped.batch
    obs, _ = env.reset(seed=5)
    seen, front = [obs], [car.wheel_road(0)[0]]
    for _ in range(80):
        obs, *_ = env.step(np.array([0.0, 0.0], dtype=np.float32))
        seen.append(obs)
        front.append(car.wheel_road(0)[0])
    seen, front = np.array(seen), np.array(front, dtype=np.float32)
    np.testing.assert_allclose(seen[:, 23], front, rtol=1e-6, atol=1e-9)    # under the wheel
    steps = int(round(0.5 / speed / period))
    for j in range(1, 6):                          # j * 0.5 m behind = previewed (j + 1) * 0.5 m back
        lag = (j + 1) * steps
        np.testing.assert_allclose(seen[lag:, 23 + j], seen[: len(seen) - lag, 13], rtol=1e-6, atol=1e-9)
    assert np.std(front) > 1e-3


def test_no_preview_when_distance_is_zero():
    env = gym.make(MR, preview_distance=0.0)
    assert env.observation_space.shape == (13,)
    env = gym.make(MR, preview_distance=0.0, preview_points=0)
    assert env.observation_space.shape == (13,)


def test_preview_points_zero_with_a_preview_distance_is_refused_naming_both():
    with pytest.raises(ValueError, match=r"preview_points = 0 with preview_distance = 5 m") as err:
        gym.make(MR, preview_points=0)
    assert "[1, 500]" in str(err.value)


def test_rough_road_scales_the_bounds():
    base = gym.make(MR).observation_space
    rough = gym.make(MR, road_class="F").observation_space
    r = math.sqrt(RoadParams.iso8608("F").variance / RoadParams.iso8608("D").variance)
    np.testing.assert_allclose(rough.high[:10], base.high[:10] * r, rtol=1e-6)
    np.testing.assert_array_equal(rough.high[10:13], base.high[10:13])   # currents, speed


# ------------------------------------------------------------------ rewards
@pytest.mark.parametrize("env_id", IDS)
def test_reward_is_minus_weighted_sum_of_the_terms_in_info(env_id):
    env = gym.make(env_id)
    env.reset(seed=1)
    assert tuple(env.unwrapped.reward_weights.values()) == PAPER_RHO
    for _ in range(20):
        _, r, _, _, info = env.step(env.action_space.sample())
        assert r == pytest.approx(-sum(info[k] for k in METRIC_NAMES), rel=1e-12)
        assert all(info[k] >= 0 for k in METRIC_NAMES)


def test_reward_terms_are_weighted_squares_of_the_observed_signals():
    """With one sub-step per step the mean square over the step is the square at its start,
    i.e. of the previous observation (constant action, so the damper law is unchanged)."""
    env = gym.make(MR, control_period=0.0005)
    env.reset(seed=6)
    action = np.array([0.2, 0.2], dtype=np.float32)
    obs, *_ = env.step(action)
    for _ in range(50):
        prev = obs.astype(float)
        obs, _, _, _, info = env.step(action)
        for name, row, rho in (("heave_acc", 6, PAPER_RHO[0]), ("pitch_acc", 7, PAPER_RHO[1]),
                               ("stroke_front", 0, PAPER_RHO[2]), ("stroke_rear", 1, PAPER_RHO[3])):
            assert info[name] == pytest.approx(rho * prev[row] ** 2, rel=1e-5, abs=1e-14)


def test_custom_reward_weights():
    weights = dict.fromkeys(METRIC_NAMES, 0.0)
    weights["heave_acc"] = 2.0
    env = gym.make(MR, reward_weights=weights)
    env.reset(seed=0)
    _, r, _, _, info = env.step(np.zeros(2, dtype=np.float32))
    assert r == -info["heave_acc"] and info["pitch_acc"] == 0.0


@pytest.mark.parametrize("env_id", IDS)
def test_normalized_weights_make_the_passive_terms_of_order_one(env_id):
    """Passive car (0 A or 0 N), 16 roads x 10 s after a 10 s transient: every term is ~1."""
    n = 16
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point",
                        reward_weights="normalized", max_episode_steps=None)
    venv.reset(seed=100)
    passive = np.full((n, 2), -1.0 if env_id == MR else 0.0, dtype=np.float32)
    total = np.zeros((n, 8))
    for t in range(4000):
        _, _, _, _, info = venv.step(passive)
        if t >= 2000:
            total += np.stack([info[k] for k in METRIC_NAMES], axis=1)
    mean = total.mean(axis=0) / 2000
    forces = slice(6, 8)
    if env_id == MR:
        np.testing.assert_allclose(mean, 1.0, rtol=0.3)
    else:
        np.testing.assert_allclose(mean[:6], 1.0, rtol=0.3)
        np.testing.assert_array_equal(mean[forces], 0.0)


# ------------------------------------------------------------------ physics is the foundation's
@pytest.mark.parametrize("env_id, action", [(MR, -1.0), (MR, 0.0), (MR, 1.0), (ACTIVE, 0.5)])
def test_constant_action_gives_the_monte_carlo_rms(env_id, action):
    """R roads through the environment vs R other roads through montecarlo.simulate_rms.

    The two estimates are independent; each rms has a standard error from its spread over
    realisations (delta method, as in rms_with_ci), and every metric must agree within the
    two-sided Bonferroni-corrected 99 % quantile of the t distribution over 8 metrics x 4 cases.
    """
    n, speed, transient, duration = 24, 12.0, 8.0, 16.0
    period = 0.005
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", speed=speed,
                        max_episode_steps=None)
    venv.reset(seed=2024)
    n_tr, n_rec = round(transient / period), round(duration / period)
    act = np.full((n, 2), action, dtype=np.float32)
    weights = np.array(PAPER_RHO)
    total = np.zeros((n, 8))
    for t in range(n_tr + n_rec):
        _, _, term, trunc, info = venv.step(act)
        assert not (term.any() or trunc.any())
        if t >= n_tr:
            total += np.stack([info[k] for k in METRIC_NAMES], axis=1)
    ms_env = total / n_rec / weights
    physical = (action + 1) / 2 * 1.5 if env_id == MR else action * 2000.0
    mc = simulate_rms(speed, physical, physical, duration=duration, transient=transient,
                      realizations=n, seed=77, model="semi-active" if env_id == MR else "active")
    ms_mc = mc.per_realization ** 2

    def rms_se(ms):
        rms = np.sqrt(ms.mean(axis=0))
        return rms, ms.std(axis=0, ddof=1) / np.sqrt(len(ms)) / (2 * rms)

    rms_env, se_env = rms_se(ms_env)
    rms_mc, se_mc = rms_se(ms_mc)
    if env_id == ACTIVE:          # actuator forces are the constant action: no spread
        np.testing.assert_allclose(rms_env[6:], abs(physical), rtol=1e-12)
        np.testing.assert_allclose(rms_mc[6:], abs(physical), rtol=1e-12)
        rms_env, se_env, rms_mc, se_mc = rms_env[:6], se_env[:6], rms_mc[:6], se_mc[:6]
    z = stats.t.ppf(1 - 0.01 / 2 / (8 * 4), 2 * n - 2)
    np.testing.assert_array_less(np.abs(rms_env - rms_mc), z * np.hypot(se_env, se_mc))
    assert np.all(se_env < 0.05 * rms_env)          # the test has power: errors of a few %


# ------------------------------------------------------------------ episode end
def test_stroke_limit_terminates():
    limit = 0.01
    a, b = VehicleParams().a, VehicleParams().b
    env = gym.make(MR, stroke_limit=limit, road_class="E")
    env.reset(seed=0)
    for _ in range(2000):
        _, _, term, _, info = env.step(np.array([-1.0, -1.0], dtype=np.float32))
        x = env.unwrapped.batch.state[0]
        assert term == (max(abs(x[0] + a * x[2] - x[4]), abs(x[0] - b * x[2] - x[6])) > limit)
        if term:
            assert info["diverged"] is False
            break
    assert term, "a 1 cm stroke limit on a class E road must be hit within 10 s"


def test_divergence_terminates_with_finite_observation():
    """A 10 ms fixed RK4 step is unstable on the stiff Bouc-Wen element: a divergence on purpose."""
    env = gym.make(MR, sub_step=0.01, control_period=0.01, integrator="fixed", divergence_penalty=500.0)
    obs, _ = env.reset(seed=0)
    for _ in range(1000):
        obs, r, term, trunc, info = env.step(np.array([1.0, 1.0], dtype=np.float32))
        if term:
            break
    assert term and info["diverged"] is True
    assert r == -500.0
    assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs)
    assert all(math.isnan(info[k]) for k in METRIC_NAMES)


def test_truncation_after_max_episode_steps():
    env = gym.make(MR, max_episode_steps=7)
    env.reset(seed=0)
    flags = [env.step(np.zeros(2, dtype=np.float32))[3] for _ in range(7)]
    assert flags == [False] * 6 + [True]


def _terminate(env, action=(-1.0, -1.0)):
    """Step ``env`` until it terminates; return the number of steps."""
    for t in range(1, 2001):
        *_, term, trunc, _ = env.step(np.array(action, dtype=np.float32))
        assert not trunc
        if term:
            return t
    raise AssertionError("the episode did not terminate")


@pytest.mark.parametrize("env_id", IDS)
def test_step_after_termination_raises_until_reset(env_id):
    env = gym.make(env_id, stroke_limit=0.005, road_class="E")     # the wrapper chain of gym.make
    env.reset(seed=0)
    n = _terminate(env)
    for e in (env, env.unwrapped):
        with pytest.raises(gym.error.ResetNeeded, match="stroke_limit"):
            e.step(np.zeros(2, dtype=np.float32))
    with pytest.raises(gym.error.ResetNeeded):                      # the action is not looked at
        env.unwrapped.step(np.array([np.nan, 0.0], dtype=np.float32))
    env.reset(seed=0)                                               # the same episode again
    assert _terminate(env) == n


def test_step_after_divergence_raises_until_reset():
    env = HalfCarMREnv(sub_step=0.01, control_period=0.01, integrator="fixed")
    env.reset(seed=0)
    for _ in range(1000):
        *_, term, _, info = env.step(np.ones(2, dtype=np.float32))
        if term:
            break
    assert info["diverged"]
    with pytest.raises(gym.error.ResetNeeded, match="diverged"):
        env.step(np.ones(2, dtype=np.float32))
    obs, _ = env.reset(seed=1)
    assert np.all(np.isfinite(obs)) and np.isfinite(env.step(np.zeros(2, dtype=np.float32))[1])


def test_after_a_time_limit_truncation_the_wrapper_keeps_flagging_truncated():
    """Truncation is gymnasium's TimeLimit's (the env does not see it, so it cannot refuse):
    every step past the limit comes back truncated, never silently as a running episode."""
    env = gym.make(MR, max_episode_steps=3)
    env.reset(seed=0)
    flags = [env.step(np.zeros(2, dtype=np.float32))[3] for _ in range(6)]
    assert flags == [False, False, True, True, True, True]
    env.reset(seed=0)
    assert env.step(np.zeros(2, dtype=np.float32))[3] is False


# ------------------------------------------------------------------ rendering
_BODY_RGB = (0xC8, 0x38, 0x3A)
_PREVIEW_RGB = (0x2B, 0x6C, 0xB0)


def _count(frame, rgb, tol=12):
    return int(np.sum(np.all(np.abs(frame.astype(int) - rgb) <= tol, axis=-1)))


@pytest.mark.parametrize("env_id", IDS)
def test_rgb_array_frame_shows_car_and_preview(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    env.reset(seed=1)
    for _ in range(20):
        env.step(np.array([0.5, -0.5], dtype=np.float32))
    frame = env.render()
    assert frame.shape == (320, 800, 3) and frame.dtype == np.uint8
    assert _count(frame, _BODY_RGB) > 5000          # the body
    assert _count(frame, (0x22, 0x22, 0x22)) > 1000  # the tyres
    assert _count(frame, _PREVIEW_RGB, tol=30) > 50  # the preview points and window edges
    env.step(np.array([0.5, -0.5], dtype=np.float32))
    assert not np.array_equal(env.render(), frame)  # the scene moves
    env.close()


def test_rendered_preview_points_are_the_observed_ones_with_stored_road():
    env = gym.make(MR, render_mode="rgb_array", road_memory=2.0)
    obs, _ = env.reset(seed=3)
    obs, *_ = env.step(np.array([0.0, 0.0], dtype=np.float32))
    scene = env.unwrapped.core.scene(0)
    np.testing.assert_array_equal(scene["preview_x"], np.arange(1, 11) * 0.5)
    np.testing.assert_array_equal(scene["preview_h"], obs[13:23])
    assert env.render().shape == (320, 800, 3)
    env.close()


def test_rendering_does_not_change_the_episode():
    """The renderer stores more road ahead; the road met and the trajectory are the same."""
    plain, drawn = gym.make(MR, speed=4.0), gym.make(MR, speed=4.0, render_mode="rgb_array")
    a, b = rollout(plain, 9, 900), rollout(drawn, 9, 900)      # spans several road refills
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])


def test_human_render_runs_headless():
    env = gym.make(MR, render_mode="human")
    env.reset(seed=0)
    assert env.render() is None
    env.step(np.zeros(2, dtype=np.float32))
    env.close()


def test_render_without_mode_warns():
    env = gym.make(MR).unwrapped
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None
