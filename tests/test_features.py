"""The physical feature observation against a hand-built road and the structured law it extends."""

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from halfcar_gym.agents import load  # noqa: E402
from halfcar_gym.agents.features import FeatureMap  # noqa: E402
from halfcar_gym.agents.structured import FEATURE_NAMES, ROAD_RATE_SCALE, load_law  # noqa: E402
from halfcar_gym.agents.trainers import train  # noqa: E402
from halfcar_gym.baselines.base import ObservationLayout  # noqa: E402

pytestmark = pytest.mark.rl

ENV = "halfcar_gym/HalfCarMR-v0"
KW = {"speed_range": [5.0, 24.0], "preview_distance": 5.0, "preview_points": 20, "road_memory": 2.814}


def ramp_observation(speed, slope, rng):
    """An observation of random measured signals on a straight road of ``slope`` [m/m]."""
    env = gym.make(ENV, **KW)
    cfg = env.unwrapped.config
    lay = ObservationLayout(cfg)
    obs = rng.normal(size=(1, lay.size)) * 0.1
    obs[0, lay.index["speed"]] = speed
    obs[0, lay.index["applied_front"]], obs[0, lay.index["applied_rear"]] = 0.5, 1.5
    obs[0, lay.preview] = slope * lay.preview_points            # height grows along the road
    obs[0, lay.memory] = slope * lay.memory_points
    env.close()
    return obs, lay, cfg


def test_road_rates_of_a_ramp_are_the_speed_times_its_slope():
    """On a straight road every sample velocity is V * slope; s and the currents as defined."""
    speed, slope = 17.0, 0.01
    obs, lay, cfg = ramp_observation(speed, slope, np.random.default_rng(0))
    fmap = FeatureMap(ENV, KW, {"speed_order": 2})
    z = fmap(obs)[0].astype(np.float64)
    n_meas, n_rates = len(FEATURE_NAMES), len(cfg.preview) - 1 + len(cfg.memory)
    n_phi = n_meas + n_rates
    assert fmap.size == z.size == 2 * n_phi + 3
    np.testing.assert_allclose(z[n_meas:n_phi], speed * slope / ROAD_RATE_SCALE, rtol=1e-5)
    s = (speed - 14.5) / 9.5
    np.testing.assert_allclose(z[n_phi:2 * n_phi], s * z[:n_phi], rtol=1e-5)
    np.testing.assert_allclose(z[-3:], [s, 0.5 / cfg.damper_front.current_max,
                                        1.5 / cfg.damper_rear.current_max], rtol=1e-6)
    scales = np.array([sc for _, sc in FEATURE_NAMES])
    raw = np.concatenate([lay.strokes(obs)[0], lay.body_rates(obs)[0],
                          obs[0, [lay.index[k] for k in ("heave_acc", "pitch_acc", "wheel_acc_front",
                                                          "wheel_acc_rear")]]])
    np.testing.assert_allclose(z[:n_meas], raw / scales, rtol=1e-5)


def test_a_linear_map_of_the_features_is_the_searched_law():
    """With the law's order, gains G_k on s^k phi (and the bias on s^k) give the law's force."""
    law = load_law("agents/policies/es-preview-memory")
    order = law.gains.shape[0]
    fmap = FeatureMap(ENV, KW, {"speed_order": order})
    env = gym.make(ENV, speed=8.0, preview_distance=5.0, preview_points=20, road_memory=2.814)
    obs, _ = env.reset(seed=3)
    rows = []
    for _ in range(200):
        rows.append(obs)
        obs, *_ = env.step(law.act(obs))
    obs = np.array(rows)
    z = fmap(obs).astype(np.float64)
    n_phi = law.gains.shape[2] - 1
    s = z[:, -3]
    f = sum(z[:, k * n_phi:(k + 1) * n_phi] @ law.gains[k, :, :-1].T + s[:, None] ** k * law.gains[k, :, -1]
            for k in range(order))
    np.testing.assert_allclose(f, law.desired_force(obs)[0], rtol=1e-4, atol=1e-5)


def test_bad_feature_spec_is_a_clear_error():
    for spec in ({"speed_order": 0}, {"speed_order": 1.5}, {"speed_order": 9}):
        with pytest.raises(ValueError, match="speed_order"):
            FeatureMap(ENV, KW, spec)
    with pytest.raises(ValueError, match="features"):
        FeatureMap(ENV, KW, 2)
    with pytest.raises(ValueError, match="semi-active"):
        FeatureMap("halfcar_gym/HalfCarActive-v0", {}, {"speed_order": 1})
    fmap = FeatureMap(ENV, KW, {"speed_order": 1})
    with pytest.raises(ValueError, match="entries"):
        fmap(np.zeros((2, 5)))


def test_feature_agent_trains_loads_and_acts_on_the_mapped_observation(tmp_path):
    cfg = {"name": "features-smoke", "algo": "sac", "env_id": ENV, "env_kwargs": {**KW, "control_period": 0.005},
           "residual": {"base": "skyhook-continuous", "authority": 2.0, "repeat": 2, "space": "force"},
           "features": {"speed_order": 2}, "n_envs": 2, "timesteps": 300, "seed": 0,
           "policy_kwargs": {"net_arch": [16, 16]}, "checkpoint_every": 0, "privileged_critic": True,
           "hyperparams": {"learning_starts": 100, "batch_size": 32, "buffer_size": 1000},
           "eval": {"speeds": [10.0], "realizations": 1, "duration": 0.2, "transient": 0.1, "seed": 7,
                    "every": 0}}
    train(cfg, tmp_path, timesteps=300, progress=False)
    pol = load(str(tmp_path))
    assert pol.features.size == pol.model.actor.features_extractor.n     # the actor reads the features
    env = gym.make(ENV, speed=12.0, **{k: v for k, v in KW.items() if k != "speed_range"})
    obs, _ = env.reset(seed=2)
    z = pol.normalize(pol.features(obs[None]))
    pol.reset()
    a_pol = pol.predict(obs[None])[0]
    r = pol.model.predict(z, deterministic=True)[0]
    np.testing.assert_array_equal(a_pol, pol.residual.act(obs[None], r))
    pol.reset()
    np.testing.assert_array_equal(pol.predict(obs[None])[0], a_pol)            # deterministic
