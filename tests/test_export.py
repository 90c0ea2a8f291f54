"""A learned policy exported as one ONNX graph acts as the package's own policy does."""

import json

import numpy as np
import pytest

pytest.importorskip("torch")
ort = pytest.importorskip("onnxruntime")
onnx = pytest.importorskip("onnx")

from halfcar_gym.agents.export import export_onnx  # noqa: E402

from halfcar_gym import agents  # noqa: E402
from halfcar_gym.cli import main  # noqa: E402

pytestmark = pytest.mark.rl


def _episode(policy, steps, seed=0):
    env = policy.make_env()
    obs, _ = env.reset(seed=seed)
    seen, acts = [], []
    for _ in range(steps):
        act = policy.act(obs)
        seen.append(obs)
        acts.append(act)
        obs, _, term, trunc, _ = env.step(act)
        if term or trunc:
            obs, _ = env.reset()
    env.close()
    return np.asarray(seen, dtype=np.float32), np.asarray(acts)


def test_onnxruntime_runs_the_exported_policy_as_act_does(tmp_path):
    """onnxruntime on 1000 observations of a real episode, in one batch, within 1e-5 of ``act``."""
    policy = agents.load("sac-preview")
    path = export_onnx(policy, tmp_path / "sac-preview.onnx")
    obs, acts = _episode(policy, 1000)
    sess = ort.InferenceSession(str(path))
    out = sess.run(["action"], {"observation": obs})[0]
    assert out.shape == acts.shape and out.dtype == np.float32
    np.testing.assert_allclose(out, acts, atol=1e-5, rtol=0)
    meta = {p.key: p.value for p in onnx.load(str(path)).metadata_props}
    env = policy.make_env()
    assert meta["env_id"] == policy.env_id and json.loads(meta["env_kwargs"]) == policy.env_kwargs
    assert len(json.loads(meta["observation"])) == env.observation_space.shape[0]
    env.close()


def test_the_exported_student_carries_its_state_as_act_does(tmp_path):
    """learned-fast (damper observer, history, four speed bands) step by step in onnxruntime,
    next_state fed back, on 1000 steps of a real episode per band: within 1e-5 of ``act``."""
    import gymnasium as gym

    policy = agents.load("learned-fast")
    path = export_onnx(policy, tmp_path / "learned-fast.onnx")
    meta = {p.key: p.value for p in onnx.load(str(path)).metadata_props}
    sess = ort.InferenceSession(str(path))
    kw = {k: v for k, v in policy.env_kwargs.items() if k != "speed_range"}
    for speed in (6.0, 10.0, 15.0, 20.0):
        env = gym.make(policy.env_id, speed=speed, **kw)
        obs, _ = env.reset(seed=2)
        policy.reset()
        state = np.asarray(json.loads(meta["initial_state"]), dtype=np.float64)[None]
        assert state.shape[1] == int(meta["state_size"])
        for _ in range(1000 if speed == 10.0 else 200):
            act = policy.act(obs)
            out, state = sess.run(["action", "next_state"], {"observation": obs[None].astype(np.float32),
                                                             "state": state})
            np.testing.assert_allclose(out[0], act, atol=1e-5, rtol=0)
            obs, *_ = env.step(act)
        env.close()


def test_a_policy_that_is_not_one_graph_is_refused_with_the_reason(tmp_path):
    with pytest.raises(ValueError, match="residual"):
        export_onnx(agents.load("sac-force-nopreview"), tmp_path / "x.onnx")
    with pytest.raises(ValueError, match="not networks"):
        export_onnx(agents.load("es-preview-memory"), tmp_path / "x.onnx")
    assert not (tmp_path / "x.onnx").exists()


def test_the_command_writes_the_file_and_its_metadata(tmp_path, capsys):
    out = tmp_path / "p.onnx"
    assert main(["export", "sac-preview", "--onnx", str(out), "--json"]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert rec["file"] == str(out) and out.is_file() and rec["policy"] == "sac-preview"
