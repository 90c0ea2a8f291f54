"""Structured semi-active laws searched by CMA-ES (agents.structured)."""

import json

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("cma")

from halfcar_gym.agents.structured import (  # noqa: E402
    StructuredLaw,
    feature_names,
    law_from_json,
    start_gains,
    warm_gains,
)
from halfcar_gym.agents.train import load_config  # noqa: E402
from halfcar_gym.agents.trainers import train  # noqa: E402

import halfcar_gym  # noqa: E402, F401
from halfcar_gym import (
    registry,
)

pytestmark = pytest.mark.rl

KW = dict(preview_distance=5.0, preview_points=10)


def rollout_observations(env, steps=300, seed=4):
    """Observations of a car driven by on-off skyhook (all damper regimes occur)."""
    pol = registry.make("skyhook", env)
    obs, _ = env.reset(seed=seed)
    out = []
    for _ in range(steps):
        out.append(obs)
        obs, *_ = env.step(pol.act(obs))
    return np.array(out)


def test_start_gains_are_continuous_skyhook():
    """The search's starting point gives the same actions as baselines.ContinuousSkyhook."""
    env = gym.make("halfcar_gym/HalfCarMR-v0", speed=9.0, **KW)
    obs = rollout_observations(env)
    sky = registry.make("skyhook-continuous", env, saturation_speed=0.1)
    for order in (1, 3):
        law = StructuredLaw(env, start_gains(order, 9), 9, 14.5, 9.5)
        np.testing.assert_allclose(law.predict(obs)[0], sky.predict(obs)[0], atol=1e-6)


def test_law_only_dissipates_and_batches_candidates():
    """Current is zero whenever the asked force has the sign of the stroke rate (a damper cannot
    push it), within [0, I_max] otherwise; a block of candidates equals each law on its own."""
    env = gym.make("halfcar_gym/HalfCarMR-v0", speed=17.0, **KW)
    obs = rollout_observations(env, 200)
    rng = np.random.default_rng(0)
    gains = rng.normal(size=(3, 2, 2, len(feature_names(4))))
    laws = [StructuredLaw(env, g, 4, 14.5, 9.5) for g in gains]
    levels = laws[0].levels(np.tile(obs, (3, 1)).astype(np.float64), gains)
    for i, law in enumerate(laws):
        own = law.levels(obs.astype(np.float64))
        np.testing.assert_array_equal(levels[i * len(obs):(i + 1) * len(obs)], own)
        phi, rate, s = law.features(obs.astype(np.float64))
        fd = sum(s[:, None] ** k * phi @ gains[i, k].T for k in range(2))
        assert np.all(own[fd * rate >= 0] == 0.0)
        assert np.all((own >= 0) & (own <= 1))
        assert 0 < np.mean(own > 0) < 1


def test_bad_law_parameters_are_clear_errors():
    env = gym.make("halfcar_gym/HalfCarMR-v0", speed=10.0, **KW)
    with pytest.raises(ValueError, match="road_rates"):
        StructuredLaw(env, start_gains(1, 10), 10, 14.5, 9.5)      # 10 samples give 9 rates
    with pytest.raises(ValueError, match="gains"):
        StructuredLaw(env, np.zeros((1, 2, 5)), 0, 14.5, 9.5)
    with pytest.raises(ValueError, match="memory_rates"):
        StructuredLaw(env, start_gains(1, 0, 1), 0, 14.5, 9.5, memory_rates=1)   # no road_memory
    with pytest.raises(ValueError, match="speed_half_range"):
        StructuredLaw(env, start_gains(1, 0), 0, 14.5, 0.0)


def test_stored_road_rates_are_the_road_velocities_the_front_wheel_met():
    """Stored-road feature j is the mean vertical velocity of the road under the front wheel
    over the 0.5 m it travels from sample j to sample j - 1 (j = 0: still ahead of it)."""
    speed, steps = 10.0, 10                                # 0.5 m at 10 m/s = 10 control steps
    env = gym.make("halfcar_gym/HalfCarMR-v0", speed=speed, road_memory=2.814, **KW)
    law = StructuredLaw(env, start_gains(1, 0, 6), 0, 14.5, 9.5, memory_rates=6)
    car = env.unwrapped.batch
    obs, _ = env.reset(seed=8)
    feats, front = [], []
    for _ in range(120):
        feats.append(law.features(obs[None].astype(np.float64))[0][0, 10:16] * 0.3)
        front.append(car.wheel_road(0)[0])
        obs, *_ = env.step(np.zeros(2, dtype=np.float32))
    feats, front, dt = np.array(feats), np.array(front), steps * 0.005
    t = np.arange(60, 100)
    np.testing.assert_allclose(feats[t, 0], (front[t + steps] - front[t]) / dt, rtol=1e-4, atol=1e-6)
    for j in range(1, 6):
        met = (front[t - (j - 1) * steps] - front[t - j * steps]) / dt
        np.testing.assert_allclose(feats[t, j], met, rtol=1e-4, atol=1e-6)
    assert np.std(feats[:, 0]) > 1e-3


def test_a_law_without_stored_road_acts_alike_when_the_env_stores_it():
    """warm_gains carries a law over to the stored-road layout (zero gains on the new features):
    on the same road the car is driven exactly as before."""
    rng = np.random.default_rng(3)
    runs = []
    for memory in (0.0, 2.814):
        env = gym.make("halfcar_gym/HalfCarMR-v0", speed=16.0, road_memory=memory, **KW)
        if memory == 0.0:
            law = StructuredLaw(env, start_gains(2, 9) + 0.3 * rng.normal(size=(2, 2, 20)), 9, 14.5, 9.5)
            start = law.to_json()
        else:
            law = StructuredLaw(env, start_gains(3, 9, 6), 9, 14.5, 9.5, memory_rates=6)
            law.gains = warm_gains(start, law)
        obs, _ = env.reset(seed=2)
        acts = []
        for _ in range(200):
            acts.append(law.act(obs))
            obs, *_ = env.step(acts[-1])
        runs.append((np.array(acts), obs[:23]))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    with pytest.raises(ValueError, match="road_rate_4"):
        warm_gains(start, StructuredLaw(env, start_gains(3, 4, 6), 4, 14.5, 9.5, memory_rates=6))


def tiny(generations=3):
    cfg = load_config("es-preview")
    cfg["search"].update(popsize=4, realizations=2, duration=0.4, transient=0.1, generations=generations,
                         speeds=[6.0, 22.0])
    cfg["eval"].update(every=2, realizations=1, duration=0.4, transient=0.1)
    return cfg


def test_search_is_reproducible_resumable_and_never_worse_than_its_start(tmp_path):
    a = train(tiny(), tmp_path / "a", progress=False)
    b = train(tiny(), tmp_path / "b", timesteps=1, progress=False)        # interrupted after 1 generation
    b = train(tiny(), tmp_path / "b", resume=True, progress=False)
    law_a = json.loads((tmp_path / "a" / "law.json").read_text())
    assert law_a == json.loads((tmp_path / "b" / "law.json").read_text())
    points_b = {c["generation"]: (c["objective"], c["J"]) for c in b.curve}   # b also ends at 1
    assert all(points_b[c["generation"]] == (c["objective"], c["J"]) for c in a.curve)
    assert all(c["objective"] <= 1.0 for c in a.curve)
    assert a.curve[0]["generation"] == 0 and a.curve[-1]["generation"] == 3
    from halfcar_gym.agents import load
    law = load(str(tmp_path / "a"))
    np.testing.assert_array_equal(law.gains, law_a["gains"])


def test_search_from_a_shipped_law_saves_it_and_starts_there(tmp_path):
    """A search started from es-preview-memory on its env saves that law in its config, and its
    generation-0 held-out J is es-preview-memory's own."""
    from halfcar_gym.agents.train import held_out_J_of

    from halfcar_gym import agents

    if "es-preview-memory" not in agents.available():
        pytest.skip("es-preview-memory is not shipped")
    cfg = tiny(1)
    cfg["env_kwargs"].update(preview_points=20, road_memory=2.814)
    cfg["law"].update(road_rates=19, memory_rates=12, start="es-preview-memory")
    cfg["eval"]["every"] = 1
    res = train(cfg, tmp_path / "run", progress=False)
    saved = json.loads((tmp_path / "run" / "config.json").read_text())
    assert saved["law"]["start"] == json.loads((agents.POLICY_DIR / "es-preview-memory" / "law.json").read_text())
    assert res.curve[0]["J"] == held_out_J_of(agents.load("es-preview-memory"), cfg)
    finer = dict(cfg, env_kwargs=dict(cfg["env_kwargs"], preview_points=10))     # other road samples
    with pytest.raises(ValueError, match="preview"):
        train(finer, tmp_path / "finer", progress=False)
    with pytest.raises(ValueError, match="start"):
        train(dict(cfg, law=dict(cfg["law"], start="skyhook")), tmp_path / "other", progress=False)


def test_residual_agent_on_a_structured_law_starts_as_the_law():
    """A residual of 0 on a searched law reproduces that law (agents.residual)."""
    from halfcar_gym.agents.residual import ResidualSpec

    from halfcar_gym import agents

    if "es-preview-memory" not in agents.available():
        pytest.skip("es-preview-memory is not shipped")
    law = agents.load("es-preview-memory")
    kw = {k: v for k, v in law.env_kwargs.items() if k != "speed_range"}
    spec = ResidualSpec({"base": "es-preview-memory"}, "halfcar_gym/HalfCarMR-v0", kw)
    env = gym.make("halfcar_gym/HalfCarMR-v0", speed=12.0, **kw)
    obs = rollout_observations(env, 100)
    np.testing.assert_array_equal(spec.act(obs, np.zeros((len(obs), 2))), law.predict(obs)[0])


def test_residual_training_keeps_its_structured_base(tmp_path):
    """The base law is copied into the saved configuration, and loading uses that copy."""
    from halfcar_gym.agents.train import load_config

    from halfcar_gym import agents

    if "es-nopreview" not in agents.available():
        pytest.skip("es-nopreview is not shipped")
    cfg = load_config("sac-residual-es-nopreview")
    cfg.update(n_envs=2, timesteps=64, actor_delay=0, checkpoint_every=0, eval={},
               hyperparams=dict(cfg["hyperparams"], learning_starts=32, batch_size=16, buffer_size=500),
               policy_kwargs={"net_arch": [8, 8]})
    train(cfg, tmp_path / "run", progress=False)
    saved = json.loads((tmp_path / "run" / "config.json").read_text())
    assert saved["residual"]["law"] == json.loads((agents.POLICY_DIR / "es-nopreview" / "law.json").read_text())
    saved["residual"]["law"]["gains"] = np.zeros_like(saved["residual"]["law"]["gains"]).tolist()
    (tmp_path / "run" / "config.json").write_text(json.dumps(saved))
    assert not np.any(agents.load(str(tmp_path / "run")).residual.base.gains)


@pytest.mark.parametrize("speed", [5.0, 20.0])
def test_shipped_laws_beat_continuous_skyhook_and_the_law_with_less_road_information(speed):
    """On fresh roads (seed 99: neither the search's nor the benchmark's), paired per-road J
    ratios: the 95 % t-interval lies below 1 for es-preview-memory / skyhook-continuous,
    es-nopreview / skyhook-continuous and es-preview-memory / es-nopreview (100 roads: 8.5 / 8.2,
    4.7 / 1.7 and 4.0 / 6.6 % lower at 5 / 20 m/s)."""
    from scipy import stats

    from halfcar_gym import agents
    from halfcar_gym.evaluation.evaluate import evaluate

    laws = {"es-preview-memory", "es-nopreview"}
    if not laws <= set(agents.available()):
        pytest.skip("the searched laws are not shipped")
    env = gym.make("halfcar_gym/HalfCarMR-v0", **KW)
    runs = {name: (agents.load(name), json.loads((agents.POLICY_DIR / name / "config.json").read_text())
                   ["env_kwargs"]) for name in laws}
    runs["skyhook-continuous"] = (registry.make("skyhook-continuous", env), KW)
    J = {name: evaluate(pol, speed, env_kwargs={k: v for k, v in kw.items() if k != "speed_range"},
                        realizations=12, duration=6.0, seed=99).J_per_road
         for name, (pol, kw) in runs.items()}
    for law, ref in (("es-preview-memory", "skyhook-continuous"), ("es-nopreview", "skyhook-continuous"),
                     ("es-preview-memory", "es-nopreview")):
        r = J[law] / J[ref]
        upper = r.mean() + stats.t.ppf(0.975, r.size - 1) * r.std(ddof=1) / np.sqrt(r.size)
        assert upper < 1.0, (law, ref, r.mean(), upper)


def shipped_observations(name, speed=13.0, steps=300):
    """A shipped law, and observations of its own env on a road driven by on-off skyhook."""
    from halfcar_gym import agents

    if name not in agents.available():
        pytest.skip(f"{name} is not shipped")
    law = agents.load(name)
    env = gym.make(law.env_id, speed=speed, **{k: v for k, v in law.env_kwargs.items() if k != "speed_range"})
    return law, env, rollout_observations(env, steps).astype(np.float64)


def law_formula(law_json, obs, layout, signed=False):
    """The law of agents/structured.py's docstring computed from law.json and the observation
    columns with numpy alone: (N, 2) current fractions."""
    col = layout.index
    v = obs[:, col["speed"]]
    strokes = obs[:, [col["stroke_front"], col["stroke_rear"]]]
    rate = obs[:, [col["stroke_rate_front"], col["stroke_rate_rear"]]]
    a, b = layout.config.vehicle.a, layout.config.vehicle.b
    heave, pitch = obs[:, col["heave_rate"]], obs[:, col["pitch_rate"]]
    body = np.column_stack([heave + a * pitch, heave - b * pitch])
    acc = obs[:, [col[k] for k in ("heave_acc", "pitch_acc", "wheel_acc_front", "wheel_acc_rear")]]
    measured = np.column_stack([strokes, rate, body, acc])
    h, d = obs[:, layout.preview], np.asarray(layout.preview_points)
    road = v[:, None] * np.diff(h, axis=1) / np.diff(d)
    hm = np.column_stack([h[:, :1], obs[:, layout.memory]])
    dm = np.concatenate([d[:1], layout.memory_points])
    stored = v[:, None] * np.diff(hm, axis=1) / np.diff(dm) if len(layout.memory_points) else np.zeros((len(v), 0))
    raw = np.column_stack([measured, road[:, : law_json["road_rates"]], stored[:, : law_json.get("memory_rates", 0)],
                           np.ones(len(v))])
    n_plain = raw.shape[1]
    g = np.asarray(law_json["gains"])
    s = (v - law_json["speed_center"]) / law_json["speed_half_range"]
    fd = np.zeros((len(v), 2))
    for c in range(2):
        phi = raw
        if signed:
            phi = np.column_stack([raw, np.column_stack([measured, np.ones(len(v))]) * np.sign(rate[:, c:c + 1])])
        phi = phi / np.asarray(law_json["feature_scales"])
        assert phi.shape[1] == (n_plain + 11 if signed else n_plain) == g.shape[2]
        fd[:, c] = sum(s ** k * (phi @ g[k, c]) for k in range(g.shape[0]))
    return np.clip(-fd * np.sign(rate), 0.0, 1.0)


@pytest.mark.parametrize("name", ["es-preview-memory", "es-nopreview"])
def test_shipped_laws_keep_their_formula_with_the_signed_option_off(name):
    """The shipped laws are the plain law (no ``signed`` in law.json), their currents those of
    the docstring's formula computed here from the observation columns; the same law carried
    into the ``signed`` layout (zero gains on the signed features) gives bit-identical actions."""
    from halfcar_gym import agents

    law, env, obs = shipped_observations(name)
    saved = json.loads((agents.POLICY_DIR / name / "law.json").read_text())
    assert "signed" not in saved and not law.signed
    assert all(law.to_json()[k] == v for k, v in saved.items())
    np.testing.assert_allclose(law.levels(obs), law_formula(saved, obs, law.layout), rtol=1e-12, atol=1e-12)
    wide = StructuredLaw(env.unwrapped, start_gains(3, law.road_rates, law.memory_rates, True), law.road_rates,
                         law.speed_center, law.speed_half_range, memory_rates=law.memory_rates, signed=True)
    wide.gains = warm_gains(saved, wide)
    np.testing.assert_array_equal(wide.predict(obs)[0], law.predict(obs)[0])


def test_signed_features_follow_the_formula_and_batch_candidates():
    """With random gains the signed law equals the independent formula; a gain -b on a corner's
    bias*sign alone asks for the current share clip(b, 0, 1) whichever way the stroke moves;
    a block of candidates equals each law on its own (bit for bit); the law round-trips law.json."""
    env = gym.make("halfcar_gym/HalfCarMR-v0", speed=11.0, road_memory=2.814, **KW)
    obs = rollout_observations(env, 200).astype(np.float64)
    names = feature_names(9, 4, signed=True)
    assert names[:len(feature_names(9, 4))] == feature_names(9, 4) and names[-1] == "bias*sign"
    rng = np.random.default_rng(5)
    gains = rng.normal(size=(3, 2, 2, len(names)))
    laws = [StructuredLaw(env, g, 9, 14.5, 9.5, memory_rates=4, signed=True) for g in gains]
    for law in laws:
        np.testing.assert_allclose(law.levels(obs), law_formula(law.to_json(), obs, law.layout, signed=True),
                                   rtol=1e-12, atol=1e-12)
        again = law_from_json(env.unwrapped, json.loads(json.dumps(law.to_json())))
        np.testing.assert_array_equal(again.levels(obs), law.levels(obs))
    block = laws[0].levels(np.tile(obs, (2, 1)), gains[:2])
    for i in range(2):
        np.testing.assert_array_equal(block[i * len(obs):(i + 1) * len(obs)], laws[i].levels(obs))
    g = np.zeros((1, 2, len(names)))
    g[0, 0, -1], g[0, 1, -1] = -0.4, -1.7
    rate = laws[0].layout.strokes(obs)[:, 2:]
    moving = np.all(rate != 0, axis=1)
    levels = StructuredLaw(env, g, 9, 14.5, 9.5, memory_rates=4, signed=True).levels(obs)
    np.testing.assert_array_equal(levels[moving], np.broadcast_to([0.4, 1.0], levels[moving].shape))
    assert np.mean(rate[:, 0] > 0) > 0.2 and np.mean(rate[:, 0] < 0) > 0.2
    with pytest.raises(ValueError, match="signed"):
        StructuredLaw(env, g, 9, 14.5, 9.5, memory_rates=4, signed="yes")
    with pytest.raises(ValueError, match="gains"):
        StructuredLaw(env, g, 9, 14.5, 9.5, memory_rates=4)          # signed gains on a plain law


def test_signed_search_from_a_shipped_law_starts_there(tmp_path):
    """A ``signed`` search warm-started from es-preview-memory: its generation-0 held-out J is
    es-preview-memory's own (the signed gains start at zero), with ``sigma_start`` 0 the start
    law's gains stay exactly its own (others take the smaller first step ``sigma_start`` > 0), and
    the saved law is signed and loads as saved."""
    from halfcar_gym.agents.structured import start_steps
    from halfcar_gym.agents.train import held_out_J_of

    from halfcar_gym import agents

    if "es-preview-memory" not in agents.available():
        pytest.skip("es-preview-memory is not shipped")
    cfg = tiny(1)
    cfg["env_kwargs"].update(preview_points=20, road_memory=2.814)
    cfg["law"].update(road_rates=19, memory_rates=12, signed=True, start="es-preview-memory")
    cfg["search"].update(sigma0=0.3, sigma_start=0.0, generations=2)
    cfg["eval"]["every"] = 1
    res = train(cfg, tmp_path / "run", progress=False)
    assert res.curve[0]["J"] == held_out_J_of(agents.load("es-preview-memory"), cfg)
    assert all(c["objective"] <= 1.0 for c in res.curve)
    law = agents.load(str(tmp_path / "run"))
    saved = json.loads((tmp_path / "run" / "law.json").read_text())
    assert law.signed and saved["signed"] and saved["features"][-1] == "bias*sign"
    np.testing.assert_array_equal(law.gains, saved["gains"])
    start = json.loads((agents.POLICY_DIR / "es-preview-memory" / "law.json").read_text())
    n_plain = len(start["features"])
    assert saved["features"][:n_plain] == start["features"]
    np.testing.assert_array_equal(law.gains[:, :, :n_plain], start["gains"])
    assert res.curve[-1]["objective"] == 1.0 or np.any(law.gains[:, :, n_plain:])
    steps = start_steps(start, law, 0.03, 0.3)
    np.testing.assert_allclose(steps[:, :, :n_plain], 0.1)
    np.testing.assert_array_equal(steps[:, :, n_plain:], 1.0)
    with pytest.raises(ValueError, match="sigma_start"):
        start_steps(None, law, 0.03, 0.3)
    with pytest.raises(ValueError, match="sigma_start"):
        start_steps(start, law, -0.1, 0.3)
    np.testing.assert_array_equal(start_steps(start, law, 0.0, 0.3)[:, :, :n_plain], 0.0)
