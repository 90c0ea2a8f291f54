"""The environments' structure: keyed observation layout, the core accessor, defaults defined once,
the one validator and the one seeding scheme of the roads."""

import importlib
import inspect
import math

import gymnasium as gym
import numpy as np
import pytest

import halfcar_gym
from halfcar_gym import baselines, registry
from halfcar_gym.analysis.montecarlo import simulate_rms
from halfcar_gym.envs.config import EnvArgumentError, build_config
from halfcar_gym.envs.core import HalfCarCore, core_of
from halfcar_gym.envs.halfcar_active import HalfCarActiveEnv
from halfcar_gym.envs.halfcar_mr import HalfCarMREnv
from halfcar_gym.envs.observation import ObservationLayout, observation_entries
from halfcar_gym.evaluation import evaluate as evaluation
from halfcar_gym.physics import params, road
from halfcar_gym.physics.metrics import METRIC_NAMES

MR = "halfcar_gym/HalfCarMR-v0"
ACTIVE = "halfcar_gym/HalfCarActive-v0"


# ------------------------------------------------------------------ keyed layout
@pytest.mark.parametrize("env_id", [MR, ACTIVE])
def test_measured_columns_found_by_key_hold_what_the_full_state_gives(env_id):
    """Two observation kinds on the same road and actions: the measured columns found by key
    equal the strokes, rates and applied actions computed from the full observation's states."""
    envs = [gym.make(env_id, observation=kind, speed=12.0) for kind in ("measured", "full")]
    lays = [ObservationLayout(e.unwrapped.config) for e in envs]
    obs = [e.reset(seed=4)[0] for e in envs]
    rng = np.random.default_rng(0)
    for _ in range(30):
        a = rng.uniform(-1, 1, 2).astype(np.float32)
        obs = [e.step(a)[0] for e in envs]
    meas, full = (o[None, :].astype(np.float64) for o in obs)
    x = full[0, :8]                                      # y_c, dy_c, theta, dtheta, y_f, dy_f, y_r, dy_r
    v = envs[0].unwrapped.config.vehicle
    expect = [x[0] + v.a * x[2] - x[4], x[0] - v.b * x[2] - x[6], x[1] + v.a * x[3] - x[5],
              x[1] - v.b * x[3] - x[7]]
    tol = dict(rel=1e-5, abs=1e-7)                       # float32 observations
    assert lays[0].strokes(meas)[0] == pytest.approx(expect, **tol)
    assert lays[1].strokes(full)[0] == pytest.approx(expect, **tol)
    for key in ("heave_rate", "pitch_rate", "applied_front", "applied_rear", "speed"):
        assert lays[0].get(meas, key)[0] == pytest.approx(lays[1].get(full, key)[0], **tol), key
    assert lays[1].get(full, "dy_c")[0] == full[0, 1] and lays[1].get(full, "dtheta")[0] == full[0, 3]
    assert np.array_equal(meas[0, lays[0].preview], full[0, lays[1].preview])


def test_every_entry_has_a_key_and_labels_stay_for_the_docs():
    cfg = build_config("semi-active", road_memory=1.0)
    entries = observation_entries(cfg)
    keys = [e.key for e in entries]
    assert keys[:13] == ["stroke_front", "stroke_rear", "stroke_rate_front", "stroke_rate_rear", "heave_rate",
                         "pitch_rate", "heave_acc", "pitch_acc", "wheel_acc_front", "wheel_acc_rear",
                         "applied_front", "applied_rear", "speed"]
    assert keys.count("preview") == len(cfg.preview) and keys.count("memory") == len(cfg.memory)
    lay = ObservationLayout(cfg)
    assert [entries[i].key for i in range(lay.preview.start, lay.preview.stop)] == ["preview"] * len(cfg.preview)
    assert [entries[i].key for i in range(lay.memory.start, lay.memory.stop)] == ["memory"] * len(cfg.memory)
    with pytest.raises(KeyError, match="y_c"):
        lay.get(np.zeros((1, lay.size)), "y_c")          # a state of the full layout only
    # the policies' view is the same object
    assert baselines.base.ObservationLayout is ObservationLayout


# ------------------------------------------------------------------ the core behind wrappers
def test_core_of_finds_the_core_behind_wrappers():
    env = gym.make(MR)
    assert isinstance(core_of(env), HalfCarCore) and core_of(env) is env.unwrapped.core
    venv = gym.make_vec(MR, num_envs=3, vectorization_mode="vector_entry_point")
    assert core_of(venv) is venv.core and venv.core.n == 3
    with pytest.raises(ValueError, match="halfcar_gym environment"):
        core_of(gym.make("Pendulum-v1"))


def test_core_of_through_the_sb3_adapter():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.vec_env import VecNormalize

    from halfcar_gym.envs.sb3 import make_sb3_vec_env
    venv = make_sb3_vec_env(MR, 2, seed=0)
    assert core_of(VecNormalize(venv)) is venv.venv.core


# ------------------------------------------------------------------ defaults defined once
def test_defaults_are_the_constants():
    cfg = build_config("active")
    assert cfg.control_period == params.CONTROL_PERIOD == 0.005
    assert cfg.sub_step == params.SUB_STEP
    assert cfg.preview[-1] == params.PREVIEW_DISTANCE and len(cfg.preview) == params.PREVIEW_POINTS
    assert cfg.force_max == params.FORCE_MAX
    for env_id in (MR, ACTIVE):
        assert gym.spec(env_id).max_episode_steps == halfcar_gym.MAX_EPISODE_STEPS
    assert halfcar_gym.MAX_EPISODE_STEPS * params.CONTROL_PERIOD == pytest.approx(10.0)   # 10 s episodes
    venv = gym.make_vec(MR, num_envs=1, vectorization_mode="vector_entry_point")
    assert venv.max_episode_steps == halfcar_gym.MAX_EPISODE_STEPS
    sig = inspect.signature(HalfCarActiveEnv.__init__).parameters
    assert sig["force_max"].default == params.FORCE_MAX and sig["control_period"].default == params.CONTROL_PERIOD
    assert "force_max" not in inspect.signature(HalfCarMREnv.__init__).parameters
    assert "damper_front" not in sig


def test_unknown_constructor_argument_is_a_type_error_naming_it():
    with pytest.raises(TypeError, match="preview_dist"):
        HalfCarMREnv(preview_dist=3.0)


# ------------------------------------------------------------------ one validator
def test_one_validator_names_the_field_range_and_unit():
    with pytest.raises(EnvArgumentError, match=r"speed must lie in \[1.0, 50.0\] m/s, got 60"):
        build_config("semi-active", speed=60.0)
    with pytest.raises(params.ParameterError, match=r"x must be a real number in \[0.0, 1.0\]"):
        params.check_real("x", True, 0.0, 1.0)
    with pytest.raises(EnvArgumentError, match="x must be finite"):
        params.check_real("x", math.nan, error=EnvArgumentError)
    assert params.check_real("x", np.float32(0.5), 0.0, 1.0) == 0.5


# ------------------------------------------------------------------ one seeding scheme
def test_road_seeds_follow_the_documented_seed_sequences():
    """The benchmark's roads: seed k at speed index s is SeedSequence([seed, s, k])'s first word."""
    expect = [int(np.random.SeedSequence([7, 2, k]).generate_state(1)[0]) for k in range(5)]
    assert road.road_seeds(7, 2, 5) == expect
    assert evaluation.road_seeds is road.road_seeds
    assert road.road_seeds(7, 2, 3) == expect[:3]              # road k does not depend on R


def test_monte_carlo_and_evaluation_drive_the_same_roads():
    """The passive car (0 A) on realisation k: the Monte-Carlo batch on the benchmark's roads and
    the evaluated policy meet the same road, so their mean squares agree to rounding; on the roads
    of another speed index they scatter by the road-to-road spread."""
    n, speed, trans, dur = 3, 15.0, 0.2, 1.0
    env = gym.make(MR, speed=speed)
    soft = registry.make("soft", env)
    ev = evaluation.evaluate(soft, speed, realizations=n, duration=dur, transient=trans, seed=11, speed_index=0)
    mc = simulate_rms(speed, 0.0, 0.0, duration=dur, transient=trans, realizations=n, seed=11, speed_index=0)
    ms_mc = mc.per_realization ** 2
    assert np.allclose(ev.mean_squares, ms_mc, rtol=1e-9, atol=0)
    other = simulate_rms(speed, 0.0, 0.0, duration=dur, transient=trans, realizations=n, seed=11, speed_index=1)
    assert not np.allclose(ev.mean_squares, other.per_realization ** 2, rtol=1e-3)


def test_eval_result_names_say_what_they_hold():
    env = gym.make(MR, speed=10.0)
    ev = evaluation.evaluate(registry.make("soft", env), 10.0, realizations=2, duration=0.2, transient=0.05)
    assert np.array_equal(ev.rms_per_realization, np.sqrt(ev.mean_squares))
    pooled = np.sqrt(ev.mean_squares.mean(axis=0))
    assert pooled == pytest.approx([ev.rms[k] for k in METRIC_NAMES], rel=1e-12)
    assert not hasattr(ev, "per_realization")          # the deprecated name is gone


# ------------------------------------------------------------------ the moved module
def test_the_deprecated_envs_base_module_is_gone():
    with pytest.raises(ModuleNotFoundError):
        importlib.import_module("halfcar_gym.envs.base")
