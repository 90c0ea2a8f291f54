"""Imitation (behaviour cloning + DAgger) of a registry policy by a small network."""

import json

import numpy as np
import pytest

pytest.importorskip("torch")

from halfcar_gym.agents import load  # noqa: E402
from halfcar_gym.agents.config import training_config  # noqa: E402
from halfcar_gym.agents.imitation import StudentFeatures, env_config_of, imitate, load_student  # noqa: E402

pytestmark = pytest.mark.rl

ROADS = 2
TINY = dict(speeds=[10.0], roads=ROADS, duration=0.4, epochs=4, hidden=[16], eval_roads=0, progress=False)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """One round of behaviour cloning and one of DAgger, imitating mpc-preview's currents."""
    out = tmp_path_factory.mktemp("imitate") / "student"
    res = imitate("mpc-preview", out, labels="current", rounds=1, **TINY)
    return out, res


def test_imitation_lowers_the_students_imitation_loss(run):
    _, res = run
    for row in res.curve:
        assert row["loss"] < row["loss_before"]


def _applied(out, k):
    """(steps, roads, 2) applied currents [A] of round k's observations, and the features."""
    with np.load(out / "data" / f"round-{k}.npz") as z:
        x = z["x"]
    cfg = json.loads((out / "config.json").read_text())
    feats = StudentFeatures(env_config_of(cfg["env_id"], cfg["env_kwargs"]))
    cols = [feats.layout.index["applied_front"], feats.layout.index["applied_rear"]]
    return x[:, cols].reshape(-1, ROADS, 2).astype(np.float64), x


def test_round_zero_holds_the_teachers_states_and_dagger_the_students(run):
    """The applied currents in each round's observations are the previous step's actions of the
    policy that drove: the teacher's labels in round 0, the round-0 student's outputs in round 1."""
    out, _ = run
    cfg = json.loads((out / "config.json").read_text())
    config = env_config_of(cfg["env_id"], cfg["env_kwargs"])
    offset, scale = np.asarray(config.action_offset), np.asarray(config.action_scale)
    applied0, _ = _applied(out, 0)
    with np.load(out / "data" / "round-0.npz") as z:
        labels = z["y"].reshape(-1, ROADS, 2).astype(np.float64)
    np.testing.assert_allclose(applied0[1:], offset + scale * labels[:-1], atol=1e-5)
    applied1, x1 = _applied(out, 1)
    student = load_student(out / "rounds" / "student-0.npz", config)
    driven = offset + scale * student.output(x1.astype(np.float64)).reshape(-1, ROADS, 2)
    np.testing.assert_allclose(applied1[1:], driven[:-1], atol=1e-5)
    assert np.max(np.abs(applied1[1:] - (offset + scale * labels[:-1]))) > 1e-3      # not the teacher's drive


def test_resumed_run_gives_the_uninterrupted_result(run, tmp_path):
    out, _ = run
    part = tmp_path / "student"
    imitate("mpc-preview", part, labels="current", rounds=0, **TINY)
    imitate("mpc-preview", part, labels="current", rounds=1, resume=True, **TINY)
    with np.load(out / "student.npz") as a, np.load(part / "student.npz") as b:
        for key in a.files:
            np.testing.assert_allclose(b[key].astype(float) if key != "labels" else 0,
                                       a[key].astype(float) if key != "labels" else 0, rtol=1e-9, atol=1e-12)


def test_a_finished_folder_is_not_overwritten_without_resume(run):
    out, _ = run
    with pytest.raises(ValueError, match="resume"):
        imitate("mpc-preview", out, labels="current", rounds=1, **TINY)


def test_the_folder_loads_as_a_policy_that_acts_deterministically(run):
    out, _ = run
    a, b = load(str(out)), load(str(out))
    env = a.make_env()
    obs, _ = env.reset(seed=3)
    for _ in range(5):
        act = a.act(obs)
        np.testing.assert_array_equal(act, b.act(obs))
        assert act.dtype == np.float32 and np.all(np.abs(act) <= 1.0)
        obs, *_ = env.step(act)
    env.close()


@pytest.mark.parametrize("change, message", [
    ({"teacher": "no-such-policy"}, "teacher"),
    ({"teacher": "skyhook-continuous", "labels": "force"}, "force demand"),
    ({"roads": 0}, "roads"),
    ({"speeds": []}, "speeds"),
])
def test_an_imitation_config_names_the_bad_key(change, message):
    spec = {"teacher": "mpc-preview", **change}
    with pytest.raises(ValueError, match=message):
        training_config({"algo": "imitation", "env_id": "halfcar_gym/HalfCarMR-v0", "imitation": spec})


def test_each_car_acts_as_it_would_alone(run):
    """The student keeps its state per car, so a speed schedule can run it on some cars of a batch."""
    out, _ = run
    whole, parts = load(str(out)), load(str(out))
    env = whole.make_env()
    obs = []
    for seed in range(3):
        o, _ = env.reset(seed=seed)
        obs.append(o)
    batch = np.array(obs)
    for _ in range(4):
        act = whole.predict(batch)[0]
        split = np.empty_like(act)
        for rows in ([0, 2], [1]):
            split[rows] = parts.predict_rows(batch[rows], np.array(rows), 3)
        np.testing.assert_array_equal(split, act)
        batch = batch + 1e-3 * act.sum()          # any next observation, the same for both
    env.close()


FINETUNE = {"generations": 2, "popsize": 4, "roads": 2, "duration": 0.3, "transient": 0.1}


@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    """Behaviour cloning, then CMA-ES on the output layer."""
    out = tmp_path_factory.mktemp("finetune") / "student"
    imitate("mpc-preview", out, labels="current", rounds=0, finetune=FINETUNE, **TINY)
    return out


def test_finetuning_changes_only_the_output_layer_and_its_objective_is_the_evaluated_J_ratio(tuned):
    """The recorded objective (mean J ratio to the imitated student on the fine-tuning roads) is
    what ``evaluate`` gives for the written student on those roads, a second computation of J."""
    from halfcar_gym.agents.imitation import TRAIN_SEED

    from halfcar_gym.evaluation.evaluate import evaluate

    cfg = json.loads((tuned / "config.json").read_text())
    config = env_config_of(cfg["env_id"], cfg["env_kwargs"])
    imitated, final = load_student(tuned / "rounds" / "student-0.npz", config), load(str(tuned))
    for (w0, b0), (w1, b1) in zip(imitated.weights[:-1], final.weights[:-1]):
        np.testing.assert_array_equal(w0, w1)
        np.testing.assert_array_equal(b0, b1)
    from halfcar_gym.agents.common import read_curve

    best = read_curve(tuned / "learning_curve.csv")[-1]["objective"]
    imitated.bind_env(cfg["env_id"], cfg["env_kwargs"])
    ratios = []
    for i, v in enumerate(cfg["imitation"]["speeds"]):
        kw = dict(env_kwargs=cfg["env_kwargs"], realizations=FINETUNE["roads"], duration=FINETUNE["duration"],
                  transient=FINETUNE["transient"], seed=TRAIN_SEED + cfg["seed"] + 1, speed_index=i)
        ratios.append(evaluate(final, v, **kw).J_per_road / evaluate(imitated, v, **kw).J_per_road)
    assert np.mean(ratios) == pytest.approx(best, rel=1e-9)
    assert best <= 1.0


def test_resumed_finetuning_gives_the_uninterrupted_result(tuned, tmp_path):
    part = tmp_path / "student"
    imitate("mpc-preview", part, labels="current", rounds=0, finetune=dict(FINETUNE, generations=1), **TINY)
    imitate("mpc-preview", part, labels="current", rounds=0, finetune=FINETUNE, resume=True, **TINY)
    with np.load(tuned / "student.npz") as a, np.load(part / "student.npz") as b:
        for key in a.files:
            if key != "labels":
                np.testing.assert_array_equal(b[key], a[key])


def test_features_hold_the_previous_observations_newest_first(run):
    out, _ = run
    cfg = json.loads((out / "config.json").read_text())
    feats = StudentFeatures(env_config_of(cfg["env_id"], cfg["env_kwargs"]), history=3)
    d = feats.layout.size
    rng = np.random.default_rng(0)
    seen = []
    for t in range(5):
        obs = 1e-3 * rng.standard_normal((2, d))
        x = feats(obs)
        seen.append(obs)
        for j in range(3):
            expected = seen[max(t - 1 - j, 0)]          # the first observation stands in before the start
            np.testing.assert_array_equal(x[:, (1 + j) * d:(2 + j) * d], expected)
        np.testing.assert_array_equal(x[:, :d], obs)
