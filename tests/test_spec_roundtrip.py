"""Every environment keyword survives ``EnvSpec.to_json`` / ``from_json``.

``to_json`` turns the parameter dataclasses inside the kwargs into mappings
(``dataclasses.asdict``) and tuples into lists; ``gym.make`` of the round-tripped spec must build
the same environment: the same validated configuration and, on the same seed, the same first
observation bit for bit (the same computation on the same inputs).
"""

import dataclasses
import inspect

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.registration import EnvSpec

import halfcar_gym  # noqa: F401
from halfcar_gym.envs.config import EnvArgumentError, env_config
from halfcar_gym.envs.halfcar_active import HalfCarActiveEnv
from halfcar_gym.envs.halfcar_mr import HalfCarMREnv
from halfcar_gym.physics.metrics import METRIC_NAMES
from halfcar_gym.physics.params import EndStopParams, MRDamperParams, RoadParams, VehicleParams

MR = "halfcar_gym/HalfCarMR-v0"
ACTIVE = "halfcar_gym/HalfCarActive-v0"
CLASSES = {MR: HalfCarMREnv, ACTIVE: HalfCarActiveEnv}

#: keyword -> non-default values (each a dict of kwargs: some keywords need a companion)
COMMON = {
    "render_mode": [{"render_mode": "rgb_array"}],
    "speed": [{"speed": 17.5}],
    "speed_range": [{"speed_range": (5.0, 15.0)}],
    "speed_choices": [{"speed_choices": (8.0, 12.0, 20.0)}],
    "road": [{"road": RoadParams(alpha_r=0.3, variance=2e-4)}],
    "road_class": [{"road_class": "C"}],
    "control_period": [{"control_period": 0.01}],
    "sub_step": [{"sub_step": 0.00025}],
    "preview_distance": [{"preview_distance": 3.0}],
    "preview_points": [{"preview_points": 5}],
    "road_memory": [{"road_memory": 1.0}],
    "observation": [{"observation": "full"}],
    "reward_weights": [{"reward_weights": "comfort"},
                       {"reward_weights": {k: float(i + 1) for i, k in enumerate(METRIC_NAMES)}}],
    "stroke_limit": [{"stroke_limit": 0.05}],
    "divergence_penalty": [{"divergence_penalty": 10.0}],
    "vehicle": [{"vehicle": VehicleParams(sprung_mass=1100.0, a=1.1, tire_rear=280e3)}],
    "integrator": [{"integrator": "fixed"}],
    "events": [{"events": [{"kind": "hump", "at": 2.0, "height": 0.05},
                           {"kind": "profile", "elevation": [0.0, 0.01, 0.0], "spacing": 0.5, "at": 1.0}]}],
    "random_road": [{"random_road": False, "events": [{"kind": "step", "at": 1.0}]}],
    "end_stops": [{"end_stops": True}, {"end_stops": EndStopParams(bump_clearance=0.05)}],
    "unilateral_tyres": [{"unilateral_tyres": True}],
    "sensor_noise": [{"sensor_noise": "default"}, {"sensor_noise": {"heave_acc": 0.1, "stroke_front": 1e-3}}],
    "preview_error": [{"preview_error": "default"}, {"preview_error": {"height_noise": 0.001, "latency": 0.01}}],
    "action_rate_limit": [{"action_rate_limit": 50.0}],
    "computation_delay": [{"computation_delay": True}],
    "randomize": [{"randomize": {"payload": (0.0, 100.0), "tire_scale": (0.95, 1.05), "road_class": ("B", "C")}}],
}
KEYWORDS = {
    MR: {**COMMON,
         "damper_front": [{"damper_front": MRDamperParams(k1=1100.0, current_max=2.0)}],
         "damper_rear": [{"damper_rear": MRDamperParams(c1_a=350.0, current_time_constant=0.01)}],
         "randomize": COMMON["randomize"] + [{"randomize": "default"}]},
    ACTIVE: {**COMMON, "force_max": [{"force_max": 2500.0}]},
}
CASES = [pytest.param(env_id, kw, id=f"{env_id.split('/')[1]}-{name}-{i}")
         for env_id, table in KEYWORDS.items() for name, values in table.items() for i, kw in enumerate(values)]


def canonical(env) -> str:
    """The env's validated configuration as exact text (floats by repr; events, which need not
    define ``==``, by kind and fields): equal texts, equal configurations."""
    cfg = env_config(env)
    fields = {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg)}
    fields["events"] = [(type(e).__name__, sorted((k, np.asarray(v).tolist()) for k, v in vars(e).items()))
                        for e in cfg.events]
    return repr(fields)


def round_trip(env) -> EnvSpec:
    return EnvSpec.from_json(env.spec.to_json())


@pytest.mark.parametrize("env_id", KEYWORDS)
def test_every_keyword_has_a_case(env_id):
    """The table above covers the constructor's whole signature (a new keyword needs a case)."""
    params = set(inspect.signature(CLASSES[env_id].__init__).parameters) - {"self"}
    assert set(KEYWORDS[env_id]) == params


@pytest.mark.parametrize("env_id, kwargs", CASES)
def test_spec_json_round_trip_rebuilds_the_env(env_id, kwargs):
    env = gym.make(env_id, **kwargs)
    spec = round_trip(env)
    again = gym.make(spec)
    assert canonical(again) == canonical(env)
    assert again.unwrapped.render_mode == env.unwrapped.render_mode
    if "render_mode" not in kwargs:     # the keyword took effect (render_mode is no config field)
        assert canonical(env) != canonical(gym.make(env_id))
    o1, _ = env.reset(seed=0)
    o2, _ = again.reset(seed=0)
    assert o1.dtype == o2.dtype and o1.tobytes() == o2.tobytes()


@pytest.mark.parametrize("env_id", KEYWORDS)
def test_make_vec_with_round_tripped_kwargs(env_id):
    """The native vector env built from the round-tripped spec: car 0 is the single env."""
    kwargs = {"road": RoadParams(variance=2e-4), "vehicle": VehicleParams(sprung_mass=1100.0),
              "speed_range": (5.0, 15.0), "end_stops": EndStopParams()}
    if env_id == MR:
        kwargs["damper_front"] = MRDamperParams(k1=1100.0)
    env = gym.make(env_id, **kwargs)
    spec = round_trip(env)
    venv = gym.make_vec(spec, num_envs=2, vectorization_mode="vector_entry_point")
    assert canonical(venv) == canonical(env)
    o1, _ = env.reset(seed=0)
    obs, _ = venv.reset(seed=0)
    assert o1.tobytes() == obs[0].tobytes()


@pytest.mark.parametrize("name, cls", [("road", RoadParams), ("vehicle", VehicleParams),
                                       ("damper_front", MRDamperParams), ("damper_rear", MRDamperParams)])
def test_parameter_mappings_are_validated(name, cls):
    with pytest.raises(EnvArgumentError, match=rf"{name}: unknown key 'mass'; allowed \["):
        gym.make(MR, **{name: {"mass": 1.0}})
    field = next(iter(cls.__dataclass_fields__))
    with pytest.raises(EnvArgumentError, match=rf"{name}: {cls.__name__}\.{field} must"):
        gym.make(MR, **{name: {field: -1.0}})
    with pytest.raises(EnvArgumentError, match=rf"{name} must be a {cls.__name__} or a mapping of its fields"):
        gym.make(MR, **{name: 3.0})


def test_event_objects_survive_json_by_their_kind():
    """An event object keeps its kind through ``asdict`` (a hump and a step have the same other
    fields): the round-tripped spec gives the same events and the same first observation."""
    from halfcar_gym.physics.obstacles import Pothole, SineSweep, SpeedHump, Step

    events = [SpeedHump(at=2.0), Step(at=1.0, height=0.01, length=2.0), Pothole(at=3.0), SineSweep(at=1.0, length=5.0)]
    env = gym.make(MR, events=events)
    again = gym.make(round_trip(env))
    assert env_config(again).events == tuple(events)
    assert np.array_equal(env.reset(seed=0)[0], again.reset(seed=0)[0])


def test_round_tripped_values_are_plain_json_data():
    """What the round trip hands to build_config: mappings and lists, not the objects."""
    env = gym.make(MR, road=RoadParams(variance=2e-4), speed_range=(5.0, 15.0))
    kw = round_trip(env).kwargs
    assert kw["road"] == {"alpha_r": 0.45, "variance": 2e-4}
    assert kw["speed_range"] == [5.0, 15.0]
    np.testing.assert_equal(env_config(gym.make(MR, **kw)).speed_low, 5.0)
