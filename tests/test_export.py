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


def test_a_policy_with_state_between_steps_is_refused_with_the_reason(tmp_path):
    with pytest.raises(ValueError, match="observation history"):
        export_onnx(agents.load("learned-fast"), tmp_path / "x.onnx")
    with pytest.raises(ValueError, match="residual"):
        export_onnx(agents.load("sac-force-nopreview"), tmp_path / "x.onnx")
    assert not (tmp_path / "x.onnx").exists()


def test_the_command_writes_the_file_and_its_metadata(tmp_path, capsys):
    out = tmp_path / "p.onnx"
    assert main(["export", "sac-preview", "--onnx", str(out), "--json"]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert rec["file"] == str(out) and out.is_file() and rec["policy"] == "sac-preview"
