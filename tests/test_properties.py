"""Property-based tests of the inputs: every value is accepted or refused with the documented error.

The oracle is the documented contract, not the code: a parameter dataclass accepts a field iff
it is a finite real number (not a bool or a string) above the field's documented bound, else
raises ParameterError naming ``Class.field``; an environment either builds, resets and steps
with finite observations inside its space and finite rewards, or raises EnvArgumentError naming
one of the arguments given; an action is used iff it holds two finite numbers (clipped to
[-1, 1] and flagged), else ValueError naming it.  Examples are derandomized (a fixed sequence)
so that a run is reproducible; ``EXAMPLES`` is the number of cases the file tries.
"""

import dataclasses
import inspect
import math
import re

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import event, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import halfcar_gym  # noqa: F401
from halfcar_gym.envs.config import EnvArgumentError
from halfcar_gym.envs.halfcar_active import HalfCarActiveEnv
from halfcar_gym.envs.halfcar_mr import HalfCarMREnv
from halfcar_gym.physics.metrics import METRIC_NAMES
from halfcar_gym.physics.params import (
    ISO8608_CLASSES,
    EndStopParams,
    MRDamperParams,
    ParameterError,
    RoadParams,
    VehicleParams,
)

MR = "halfcar_gym/HalfCarMR-v0"
ACTIVE = "halfcar_gym/HalfCarActive-v0"
ENV_CLASSES = {MR: HalfCarMREnv, ACTIVE: HalfCarActiveEnv}
PARAM_CLASSES = (VehicleParams, MRDamperParams, RoadParams)

#: max_examples of each property below; their sum is the number of cases the file tries
N_FIELD, N_FIELDS, N_ISO, N_ENV, N_ACTION = 400, 200, 100, 200, 300
EXAMPLES = N_FIELD + N_FIELDS + N_ISO + 4 * N_ENV + 2 * N_ACTION


def _settings(n):
    return settings(max_examples=n, deadline=None, derandomize=True, database=None)


# anything a user might pass: numbers of every kind, bools, strings, containers, None
JUNK = st.one_of(
    st.none(), st.booleans(), st.integers(-10**20, 10**20),
    st.floats(allow_nan=True, allow_infinity=True), st.floats(-1e3, 1e3),
    st.text(max_size=4), st.sampled_from(["5", "nan", "inf", "-1", "D", "paper", b"1"]),
    st.lists(st.floats(0, 60), max_size=3), st.tuples(st.floats(0, 60), st.floats(0, 60)),
    st.complex_numbers(max_magnitude=10), st.builds(np.float32, st.floats(width=32)),
    st.builds(np.int64, st.integers(-1000, 1000)), st.just(np.bool_(True)), st.just({"a": 1}),
)


# ------------------------------------------------------------------ parameter dataclasses
def _is_valid_field(f: dataclasses.Field, value) -> bool:
    """The documented rule: a finite real number (no bool, no string) above the field's bound."""
    if isinstance(value, (bool, np.bool_, str, bytes)):
        return False
    try:
        v = float(value)
    except (TypeError, ValueError, OverflowError):
        return False
    low = f.metadata["low"]
    return math.isfinite(v) and (v > low if f.metadata["strict"] else v >= low)


def _fields(cls):
    return [f for f in dataclasses.fields(cls) if "low" in f.metadata]


FIELD = st.sampled_from([(cls, f) for cls in PARAM_CLASSES for f in _fields(cls)])
VALUE = st.one_of(JUNK, st.floats(-1.0, 1.0), st.just(0.0), st.just(-0.0), st.floats(1e-300, 1e300))


@_settings(N_FIELD)
@given(FIELD, VALUE)
def test_a_parameter_field_is_accepted_iff_documented_valid(field, value):
    cls, f = field
    if _is_valid_field(f, value):
        p = cls(**{f.name: value})
        assert getattr(p, f.name) == float(value) and type(getattr(p, f.name)) is float
        assert p.replace(**{f.name: value}) == p
    else:
        with pytest.raises(ParameterError, match=f"{cls.__name__}.{f.name} "):
            cls(**{f.name: value})


@_settings(N_FIELDS)
@given(st.sampled_from(PARAM_CLASSES), st.data())
def test_several_fields_raise_naming_an_invalid_one(cls, data):
    fields = _fields(cls)
    chosen = data.draw(st.lists(st.sampled_from(fields), min_size=1, max_size=len(fields), unique_by=lambda f: f.name))
    values = {f.name: data.draw(VALUE) for f in chosen}
    bad = [f.name for f in chosen if not _is_valid_field(f, values[f.name])]
    if not bad:
        p = cls(**values)
        assert all(getattr(p, k) == float(v) for k, v in values.items())
        return
    with pytest.raises(ParameterError) as err:
        cls(**values)
    assert any(f"{cls.__name__}.{name} " in str(err.value) for name in bad), str(err.value)


@_settings(N_ISO)
@given(st.one_of(JUNK, st.sampled_from(list(ISO8608_CLASSES)), st.sampled_from([c.lower() for c in ISO8608_CLASSES])))
def test_iso8608_class_gives_the_documented_road_or_names_road_class(road_class):
    key = str(road_class).upper()
    if key in ISO8608_CLASSES:
        road = RoadParams.iso8608(road_class)
        # the class's G_d(n0) is the OU road's one-sided PSD 4 sigma^2 alpha / (alpha^2 + (2 pi n0)^2)
        g = 4 * road.variance * road.alpha_r / (road.alpha_r**2 + (2 * math.pi * 0.1) ** 2)
        assert g == pytest.approx(ISO8608_CLASSES[key], rel=1e-12)
    else:
        with pytest.raises(ParameterError, match="road_class"):
            RoadParams.iso8608(road_class)


# ------------------------------------------------------------------ environment arguments
def _scaled(cls, low=0.5, high=2.0, **fixed):
    """``cls`` with every bounded field its default times a factor in [low, high]."""
    def make(factors):
        kw = {f.name: f.default * k for f, k in zip(_fields(cls), factors)}
        return cls(**{**kw, **fixed})
    return st.lists(st.floats(low, high), min_size=len(_fields(cls)), max_size=len(_fields(cls))).map(make)


@st.composite
def _periods(draw):
    sub = draw(st.sampled_from([1e-4, 2.5e-4, 5e-4, 1e-3, 2e-3, 0.005, 0.01]))
    return sub, draw(st.integers(1, 20)) * sub


SPEED = st.floats(1.0, 50.0)
WEIGHTS = st.one_of(st.just("paper"), st.dictionaries(st.sampled_from(METRIC_NAMES), st.floats(0, 1e6), min_size=8),
                    st.dictionaries(st.sampled_from(METRIC_NAMES), st.floats(-1, 1e6), max_size=8))
#: values in (and at the edges of) each argument's documented range; JUNK is drawn as often
VALID = {
    "render_mode": st.sampled_from([None, "rgb_array"]),
    "speed": SPEED,
    "speed_range": st.tuples(SPEED, SPEED).map(sorted).map(tuple),
    "speed_choices": st.lists(SPEED, min_size=1, max_size=4),
    "road": st.builds(RoadParams, alpha_r=st.floats(0.01, 5.0), variance=st.floats(0.0, 1.0)),
    "road_class": st.sampled_from([*ISO8608_CLASSES, *(c.lower() for c in ISO8608_CLASSES)]),
    "preview_distance": st.one_of(st.just(0.0), st.floats(0.0, 50.0)),
    "preview_points": st.integers(0, 500),
    "road_memory": st.floats(0.0, VehicleParams().wheelbase),
    "observation": st.sampled_from(["measured", "full"]),
    "reward_weights": WEIGHTS,
    "stroke_limit": st.one_of(st.none(), st.floats(1e-3, 1.0)),
    "divergence_penalty": st.floats(0.0, 1e12),
    "vehicle": _scaled(VehicleParams),
    "damper_front": _scaled(MRDamperParams, current_time_constant=0.01),
    "damper_rear": _scaled(MRDamperParams),
    "force_max": st.floats(1.0, 1e5),
    "integrator": st.sampled_from(["adaptive", "fixed"]),
    "end_stops": st.one_of(st.none(), st.booleans(),
                           st.builds(EndStopParams, bump_clearance=st.floats(1e-3, 1.0),
                                     bump_cubic=st.floats(0.0, 1e9))),
    "unilateral_tyres": st.booleans(),
    "events": st.lists(st.one_of(st.fixed_dictionaries({"kind": st.just("hump"), "at": st.floats(0.0, 100.0),
                                                        "height": st.floats(0.001, 0.3)}),
                                 st.fixed_dictionaries({"kind": st.just("pothole"), "depth": st.floats(0.001, 0.3)}),
                                 st.fixed_dictionaries({"kind": st.just("step"), "height": st.floats(-0.3, 0.3)})),
                       max_size=2),
    "random_road": st.booleans(),
    "sensor_noise": st.one_of(st.none(), st.just("default"),
                              st.dictionaries(st.sampled_from(["stroke_front", "heave_rate"]), st.floats(0.0, 1.0))),
    "preview_error": st.one_of(st.none(), st.just("default"),
                               st.fixed_dictionaries({}, optional={"height_noise": st.floats(0.0, 0.1),
                                                                   "resolution": st.floats(0.0, 0.01)})),
    "action_rate_limit": st.one_of(st.none(), st.floats(1e-3, 1e6)),
    "computation_delay": st.booleans(),
    "randomize": st.one_of(st.none(), st.just("default"),
                           st.fixed_dictionaries({}, optional={"tire_scale": st.just((0.8, 1.2)),
                                                               "road_class": st.just(["B", "C"])})),
}
KEYWORDS = {env_id: [k for k in inspect.signature(cls.__init__).parameters if k != "self"]
            for env_id, cls in ENV_CLASSES.items()}


def test_every_documented_keyword_has_a_strategy():
    """New keywords are still exercised (with JUNK), but get a strategy of valid values too."""
    for env_id, names in KEYWORDS.items():
        assert set(names) - {"control_period", "sub_step"} <= set(VALID), env_id


EXCLUSIVE = (("speed", "speed_range", "speed_choices"), ("road", "road_class"))


@st.composite
def _valid_kwargs(draw, env_id):
    """Arguments each inside its documented range, at most one of each exclusive group; their
    combination may still be refused (e.g. road_memory beyond a short car's wheelbase)."""
    names = [k for k in KEYWORDS[env_id] if k in VALID]
    for group in EXCLUSIVE:
        keep = draw(st.sampled_from((None, *group)))
        names = [k for k in names if k not in group or k == keep]
    chosen = draw(st.lists(st.sampled_from(names), unique=True, max_size=len(names))) if names else []
    kw = {k: draw(VALID[k]) for k in chosen}
    if draw(st.booleans()):
        kw["sub_step"], kw["control_period"] = draw(_periods())
    return kw


def _junk_kwargs(env_id):
    """(arguments, key): valid arguments and one keyword of the signature with JUNK (key), or
    any number of keywords with JUNK or valid values (key None)."""
    one = st.tuples(_valid_kwargs(env_id), st.sampled_from(KEYWORDS[env_id]), JUNK).map(
        lambda t: ({**t[0], t[1]: t[2]}, t[1]))
    anything = st.fixed_dictionaries({}, optional={k: st.one_of(VALID.get(k, st.nothing()), JUNK)
                                                   for k in KEYWORDS[env_id]})
    return st.one_of(one, anything.map(lambda kw: (kw, None)))


def _names(message: str, name: str) -> bool:
    """``message`` names the argument ``name`` (or a field of it: "road.variance" names road),
    not merely a longer one ("speed_range" does not name speed)."""
    return re.search(rf"(?<![\w.]){re.escape(name)}(?!\w)", message) is not None


def _make(env_id, kw):
    # gym.make reads render_mode itself first (gymnasium 1.4 fails on a non-string with an
    # AttributeError of its own): such a value goes to the class
    if isinstance(kw.get("render_mode"), (str, type(None))):
        return gym.make(env_id, disable_env_checker=True, **kw)
    return ENV_CLASSES[env_id](**kw)


def _check_env_kwargs(env_id, kw, junk_key=None):
    """Builds, resets and steps with finite values, or raises EnvArgumentError naming one of
    the arguments; the junk one if the others alone build."""
    if junk_key is not None:
        try:
            _make(env_id, {k: v for k, v in kw.items() if k != junk_key}).close()
        except EnvArgumentError:
            junk_key = None                 # the other arguments are refused already
    try:
        env = _make(env_id, kw)
    except EnvArgumentError as exc:
        msg = str(exc)
        if junk_key is not None:
            assert _names(msg, junk_key), f"{msg!r} does not name {junk_key}"
        assert any(_names(msg, name) for name in kw), f"{msg!r} names none of {sorted(kw)}"
        event("refused", msg.split()[0])
        return
    event("built")
    space = env.observation_space
    obs, info = env.reset(seed=0)
    assert obs.dtype == np.float32 and np.all(np.isfinite(obs)) and space.contains(obs)
    rng = np.random.default_rng(0)
    for _ in range(3):
        obs, reward, term, trunc, info = env.step(rng.uniform(-1.2, 1.2, 2).astype(np.float32))
        assert np.all(np.isfinite(obs)) and space.contains(obs)
        assert math.isfinite(reward)
        if term:
            with pytest.raises(gym.error.ResetNeeded):
                env.step(np.zeros(2, dtype=np.float32))
            break
    env.close()


@pytest.mark.parametrize("env_id", [MR, ACTIVE])
@_settings(N_ENV)
@given(data=st.data())
def test_valid_env_arguments_work_or_their_combination_is_refused_naming_one(env_id, data):
    _check_env_kwargs(env_id, data.draw(_valid_kwargs(env_id)))


@pytest.mark.parametrize("env_id", [MR, ACTIVE])
@_settings(N_ENV)
@given(data=st.data())
def test_any_env_argument_works_or_is_refused_naming_one(env_id, data):
    _check_env_kwargs(env_id, *data.draw(_junk_kwargs(env_id)))


# ------------------------------------------------------------------ actions
ACTIONS = st.one_of(
    hnp.arrays(np.float32, hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=3),
               elements=st.floats(width=32, allow_nan=True, allow_infinity=True)),
    hnp.arrays(np.float32, (2,), elements=st.floats(width=32, allow_nan=True, allow_infinity=True)),
    hnp.arrays(np.float32, (2,), elements=st.floats(-3.0, 3.0, width=32)),
    st.lists(st.floats(-1e6, 1e6), min_size=0, max_size=3), JUNK,
)
_ENVS: dict[str, gym.Env] = {}


def _stepping_env(env_id):
    if env_id not in _ENVS:
        _ENVS[env_id] = gym.make(env_id).unwrapped          # no TimeLimit: it never truncates
        _ENVS[env_id].reset(seed=0)
    return _ENVS[env_id]


@pytest.mark.parametrize("env_id", [MR, ACTIVE])
@_settings(N_ACTION)
@given(action=ACTIONS)
def test_an_action_is_used_iff_two_finite_numbers(env_id, action):
    env = _stepping_env(env_id)
    try:
        a = np.asarray(action, dtype=np.float64)
        ok = a.size == 2 and bool(np.all(np.isfinite(a)))
    except (TypeError, ValueError):
        ok = False
    if not ok:
        with pytest.raises(ValueError, match="action"):
            env.step(action)
        action = np.zeros(2, dtype=np.float32)               # the env still steps afterwards
        a = np.zeros(2)
    obs, reward, term, trunc, info = env.step(action)
    assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs) and math.isfinite(reward)
    assert not term and not trunc
    c = np.clip(a.reshape(2), -1.0, 1.0)
    assert info["action_clipped"] == bool(np.any(np.abs(a) > 1.0))
    if env_id == MR:                                         # Action Space: I = (a + 1) / 2 * I_max
        np.testing.assert_allclose(info["currents"], (c + 1.0) / 2.0 * 1.5, rtol=1e-12, atol=1e-15)
    else:                                                    # u = a * force_max
        np.testing.assert_allclose(info["forces"], c * 2000.0, rtol=1e-12, atol=1e-12)
