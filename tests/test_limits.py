"""Physical limits (options outside the paper): end stops and unilateral tyres, against hand calculations."""

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from scipy.optimize import brentq

import halfcar_gym  # noqa: F401  (registers the envs)
from halfcar_gym.envs.config import EnvArgumentError, build_config
from halfcar_gym.physics import kernels
from halfcar_gym.physics.params import EndStopParams, MRDamperParams, ParameterError, VehicleParams
from halfcar_gym.physics.simulator import HalfCarBatch

G = 9.80665
VEH = VehicleParams()
STOPS = EndStopParams()


def hand_loads(v):
    """Static wheel loads [N]: the body's weight shared by the lever rule, plus the wheel's own."""
    return (v.sprung_mass * G * v.b / (v.a + v.b) + v.unsprung_mass_front * G,
            v.sprung_mass * G * v.a / (v.a + v.b) + v.unsprung_mass_rear * G)


def rhs(x, kind, end_stops=None, unilateral=False, h=(0.0, 0.0), act=(0.0, 0.0)):
    p = kernels.pack_params(VEH, MRDamperParams(), MRDamperParams(), end_stops, unilateral)
    dx = np.zeros(kernels.N_STATES)
    kernels.rhs(np.asarray(x, dtype=float), h[0], h[1], p, kind, act[0], act[1], dx)
    return dx


@pytest.mark.parametrize("kind", [kernels.SEMI_ACTIVE, kernels.ACTIVE])
@pytest.mark.parametrize("side, stroke", [("bump", -(STOPS.bump_clearance + 0.013)),
                                          ("rebound", STOPS.rebound_clearance + 0.021)])
def test_stop_force_is_the_law_on_body_and_wheel(kind, side, stroke):
    """A prescribed front stroke beyond a clearance: the stop adds k d + k3 d^3 to the body
    (heave and pitch through a) and its opposite to the front wheel, nothing elsewhere."""
    x = np.zeros(kernels.N_STATES)
    x[4] = x[8] = -stroke                  # front wheel (and damper node) moved: stroke = -y_f
    d = abs(stroke) - (STOPS.bump_clearance if side == "bump" else STOPS.rebound_clearance)
    k, k3 = (STOPS.bump_stiffness, STOPS.bump_cubic) if side == "bump" else (STOPS.rebound_stiffness,
                                                                               STOPS.rebound_cubic)
    f = (k * d + k3 * d ** 3) * (1.0 if side == "bump" else -1.0)    # on the body, upward
    on, off = rhs(x, kind, STOPS), rhs(x, kind)
    assert (on[1] - off[1]) * VEH.sprung_mass == pytest.approx(f, rel=1e-12)
    assert (on[3] - off[3]) * VEH.pitch_inertia == pytest.approx(VEH.a * f, rel=1e-12)
    assert (on[5] - off[5]) * VEH.unsprung_mass_front == pytest.approx(-f, rel=1e-12)
    assert on[7] == off[7] and np.array_equal(on[8:], off[8:])


def test_default_bump_stop_values_as_documented():
    """10 kN at 25 mm penetration, tangent stiffness about 1.1 MN/m there (EndStopParams' docstring)."""
    s = -(STOPS.bump_clearance + 0.025)
    assert STOPS.force(s) == pytest.approx(10e3, rel=0.01)
    tangent = (STOPS.force(s - 1e-6) - STOPS.force(s + 1e-6)) / 2e-6
    assert tangent == pytest.approx(1.1e6, rel=0.05)
    assert STOPS.force(0.0) == STOPS.force(-STOPS.bump_clearance) == STOPS.force(STOPS.rebound_clearance) == 0.0


@pytest.mark.parametrize("kind", [kernels.SEMI_ACTIVE, kernels.ACTIVE])
def test_unilateral_tyre_cannot_pull(kind):
    """Wheels 0.1 m above the road (more than the static tyre deflection): the linear tyre pulls
    with K_t 0.1, the unilateral one only releases the static load W (no force at all in total)."""
    x = np.zeros(kernels.N_STATES)
    x[4] = x[8] = x[6] = x[10] = 0.1
    wf, wr = hand_loads(VEH)
    lin, uni = rhs(x, kind), rhs(x, kind, unilateral=True)
    assert lin[5] * VEH.unsprung_mass_front - uni[5] * VEH.unsprung_mass_front == pytest.approx(
        -VEH.tire_front * 0.1 + wf, rel=1e-12)
    assert lin[7] * VEH.unsprung_mass_rear - uni[7] * VEH.unsprung_mass_rear == pytest.approx(
        -VEH.tire_rear * 0.1 + wr, rel=1e-12)
    # in contact the two tyres agree
    x[4] = x[6] = 0.5 * wf / VEH.tire_front
    assert np.array_equal(rhs(x, kind, unilateral=True), rhs(x, kind))


def test_limits_never_reached_give_the_paper_model():
    """Clearances beyond any stroke and tyres that never unload: the options-on path equals the
    paper's path to rounding (the options-off path is the paper's code, untouched)."""
    far = EndStopParams(bump_clearance=0.5, rebound_clearance=0.5)
    out = []
    for kw in ({}, {"end_stops": far, "unilateral_tyres": True}):
        b = HalfCarBatch(2, events=[{"kind": "hump", "at": 2.0, "height": 0.03, "length": 4.0}], random_road=False,
                         **kw)
        b.reset(5.0, [np.random.default_rng(i) for i in range(2)])
        rows = []
        for _ in range(400):
            rows.append(b.step([[0.3, 0.3], [1.2, 0.0]]).mean_square.copy())
            if b.lift_off is not None:
                assert not b.lift_off.any()
        out.append((np.array(rows), b.state.copy()))
    assert np.abs(out[0][0]).max() > 0
    np.testing.assert_allclose(out[1][0], out[0][0], rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(out[1][1], out[0][1], rtol=1e-9, atol=1e-13)


def test_car_pulled_onto_the_bump_stop_settles_where_the_law_says():
    """Quasi-static: an actuator pulling the front body corner down with F settles where spring
    and stop balance it, K_f |s| + k d + k3 d^3 = F (the front suspension then carries no net
    force); without stops the spring alone, |s| = F / K_f."""
    veh = VEH.replace(damping_front=20e3, damping_rear=20e3)   # settles within the run
    pull = 5000.0
    k, k3, c = STOPS.bump_stiffness, STOPS.bump_cubic, STOPS.bump_clearance
    depth = brentq(lambda s: veh.spring_front * s + k * (s - c) + k3 * (s - c) ** 3 - pull, c, 0.5)
    for stops, expect in ((STOPS, depth), (None, pull / veh.spring_front)):
        b = HalfCarBatch(1, model="active", vehicle=veh, end_stops=stops,
                         events=[{"kind": "step", "at": 1e3, "height": 0.01}], random_road=False)
        b.reset(10.0, [np.random.default_rng(0)])
        for _ in range(1200):                   # 6 s
            res = b.step([[-pull, 0.0]])
        assert -res.last[0, 2] == pytest.approx(expect, rel=1e-4)
        assert abs(res.last[0, 3]) < 1e-6
    assert depth < pull / veh.spring_front


def fall_time(veh, drop):
    """Hand calculation: a front wheel released above the road falls under its static load W_f
    (gravity plus the suspension's preload) against K_f and C_f, the body held (M >> m_f):
    m y'' + C y' + K y = -W, y(0) = y'(0) = 0, until it has fallen ``drop`` [m]."""
    m, k, c = veh.unsprung_mass_front, veh.spring_front, veh.damping_front
    w = hand_loads(veh)[0]
    om = math.sqrt(k / m)
    z = c / (2.0 * math.sqrt(k * m))
    od = om * math.sqrt(1.0 - z * z)

    def y(t):
        return -w / k * (1.0 - math.exp(-z * om * t) * (math.cos(od * t) + z * om / od * math.sin(od * t)))

    return brentq(lambda t: y(t) + drop, 0.0, math.pi / od), math.sqrt(2.0 * drop * m / w)


def drive_off_a_step(unilateral, depth=0.05, dt=1e-4, speed=10.0):
    """An active car (no actuator force) driving off a step down; per sub-step: front lift-off
    seconds, states and road heights."""
    b = HalfCarBatch(1, model="active", dt=dt, substeps=1, unilateral_tyres=unilateral,
                     events=[{"kind": "step", "at": 0.5, "height": -depth, "length": 100.0}], random_road=False)
    b.reset(speed, [np.random.default_rng(0)])
    lift, states, road = [], [], []
    for _ in range(int(0.2 / dt)):        # the rear wheel meets the step after 0.33 s
        states.append(b.state[0].copy())
        road.append(b.wheel_road(0))
        b.step([[0.0, 0.0]])
        lift.append(0.0 if b.lift_off is None else b.lift_off[0, 0])
    return np.array(lift), np.array(states), np.array(road)


def test_wheel_off_a_step_flies_for_the_free_fall_time():
    """The step (50 mm) is deeper than the static tyre deflection W_f / K_tf (27.6 mm): the wheel
    leaves the ground and flies until it has fallen the difference; its first flight lasts the
    hand-calculated fall time (within the sampling step and the body's small motion)."""
    dt, depth = 1e-4, 0.05
    lift, _, _ = drive_off_a_step(True, depth, dt)
    off = np.flatnonzero(lift > 0)
    assert off.size
    first = off[: np.argmax(np.diff(np.append(off, off[-1] + 2)) > 1) + 1]   # the first contiguous run
    flight = lift[first].sum()
    drop = depth - hand_loads(VEH)[0] / VEH.tire_front
    t_hand, t_free = fall_time(VEH, drop)
    assert flight == pytest.approx(t_hand, rel=0.02, abs=3 * dt)
    assert t_free == pytest.approx(t_hand, rel=0.1)      # nearly the constant-acceleration fall


@pytest.mark.parametrize("unilateral", [True, False])
def test_tyre_tension_only_with_linear_tyres(unilateral):
    """The total tyre force from the front wheel's equation of motion, W_f + m_f y_f'' + S_f with
    the suspension force on the body S_f = -K_f s - C_f s' (active model, no actuator force), is
    never negative with unilateral tyres; the linear tyre pulls (negative) after the step."""
    _, states, road = drive_off_a_step(unilateral)
    p = kernels.pack_params(VEH, MRDamperParams(), MRDamperParams(), None, unilateral)
    w = hand_loads(VEH)[0]
    dx = np.zeros(kernels.N_STATES)
    total = []
    for x, (hf, hr) in zip(states, road):
        kernels.rhs(x, hf, hr, p, kernels.ACTIVE, 0.0, 0.0, dx)
        s = x[0] + VEH.a * x[2] - x[4]
        ds = x[1] + VEH.a * x[3] - x[5]
        total.append(w + VEH.unsprung_mass_front * dx[5] - VEH.spring_front * s - VEH.damping_front * ds)
    total = np.array(total)
    if unilateral:
        assert total.min() >= -1e-9 * w
        assert total.min() == pytest.approx(0.0, abs=1e-9 * w)     # it did leave the ground
    else:
        assert total.min() < -0.1 * w


@pytest.mark.parametrize("env_id", ["halfcar_gym/HalfCarMR-v0", "halfcar_gym/HalfCarActive-v0"])
def test_env_checker_and_info_with_the_options_on(env_id):
    env = gym.make(env_id, end_stops={"bump_clearance": 0.05}, unilateral_tyres=True)
    check_env(env.unwrapped, skip_render_check=True)
    env.reset(seed=3)
    _, _, _, _, info = env.step(env.action_space.sample())
    assert 0.0 <= info["lift_off_front"] <= 0.005 and 0.0 <= info["lift_off_rear"] <= 0.005
    assert env.unwrapped.config.end_stops == EndStopParams(bump_clearance=0.05)
    off = gym.make(env_id)
    off.reset(seed=3)
    assert "lift_off_front" not in off.step(off.action_space.sample())[4]


def test_vector_env_reports_lift_off():
    from halfcar_gym.envs.vector import HalfCarMRVectorEnv

    env = HalfCarMRVectorEnv(num_envs=2, unilateral_tyres=True)
    env.reset(seed=0)
    info = env.step(np.zeros((2, 2), dtype=np.float32))[4]
    assert info["lift_off_front"].shape == (2,) and info["_lift_off_rear"].all()
    env.close()


@pytest.mark.parametrize("kwargs, names", [
    ({"end_stops": "hard"}, "end_stops"),
    ({"end_stops": 1.0}, "end_stops"),
    ({"end_stops": {"bump_clearance": -0.1}}, "bump_clearance"),
    ({"end_stops": {"clearance": 0.1}}, "end_stops"),
    ({"unilateral_tyres": "yes"}, "unilateral_tyres"),
    ({"unilateral_tyres": 1}, "unilateral_tyres"),
])
def test_bad_options_get_a_one_line_error(kwargs, names):
    with pytest.raises(EnvArgumentError, match=names) as exc:
        build_config("semi-active", **kwargs)
    assert "\n" not in str(exc.value)
    with pytest.raises(ParameterError, match=names):
        HalfCarBatch(1, **kwargs)


def test_end_stop_params_validate_each_field():
    for name in ("bump_clearance", "rebound_clearance"):
        with pytest.raises(ParameterError, match=f"EndStopParams.{name}"):
            EndStopParams(**{name: 0.0})
    for name in ("bump_stiffness", "bump_cubic", "rebound_stiffness", "rebound_cubic"):
        with pytest.raises(ParameterError, match=f"EndStopParams.{name}"):
            EndStopParams(**{name: -1.0})
