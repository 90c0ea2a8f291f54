"""Learning curves on the benchmark's scale: shares from reference cells on the curve's own roads."""

import json

import numpy as np
import pytest

from halfcar_gym.evaluation.learning import Grid, compute_references, curve_folders, learning_rows, write_learning

GRID = {"speeds": [10.0, 20.0], "realizations": 2, "duration": 0.5, "transient": 0.2, "seed": 5, "every": 1}


def _curve(folder, js):
    lines = ["timesteps,wall_time,J"] + [f"{1000 * k},{60.0 * k},{j!r}" for k, j in enumerate(js)]
    (folder / "learning_curve.csv").write_text("\n".join(lines) + "\n")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A training folder whose curve passes through the references' own mean J."""
    root = tmp_path_factory.mktemp("curves")
    folder = root / "policy"
    folder.mkdir()
    (folder / "config.json").write_text(json.dumps({"eval": GRID}))
    (folder / "law.json").write_text("{}")
    _curve(folder, [1.0])
    out = root / "learning"
    compute_references([str(folder)], out, workers=1, progress=False)
    return folder, out


def _mean(out, grid, policy):
    cells = [json.loads(p.read_text()) for p in (out / grid.name / "cells").glob(f"{policy}@*.json")]
    assert sorted(c["cell"]["speed"] for c in cells) == list(grid.speeds)
    return float(np.mean([c["J"] for c in cells]))


def test_the_references_own_J_are_0_and_100_percent(run):
    folder, out = run
    (_, _, grid), = curve_folders(str(folder))
    assert grid == Grid((10.0, 20.0), 2, 0.5, 0.2, 5)
    ref, bound, mpc = (_mean(out, grid, p) for p in ("el-optimal", "clairvoyant", "mpc-preview"))
    assert bound < ref and bound <= mpc
    _curve(folder, [ref, 0.5 * (ref + bound), bound])
    rows = learning_rows([str(folder)], out)
    np.testing.assert_allclose([r["share"] for r in rows], [0.0, 0.5, 1.0], atol=1e-12)
    assert rows[0]["teacher_share"] == pytest.approx((ref - mpc) / (ref - bound), rel=1e-12)
    assert [r["wall_time"] for r in rows] == [0.0, 60.0, 120.0]


def test_the_written_table_is_rewritten_from_the_stored_cells_alone(run, tmp_path):
    folder, out = run
    _curve(folder, [_mean(out, curve_folders(str(folder))[0][2], "el-optimal")])
    assert json.loads((out / "policies.json").read_text()) == [str(folder)]
    first = write_learning(out, figures=False)
    again = write_learning(out, target=tmp_path, figures=False)
    for a, b in zip(first, again):
        assert a.read_text() == b.read_text()
    assert "| 1 | 0.0 | 0.0 | 0.0 |" in (out / "learning.md").read_text()


def test_a_policy_without_a_held_out_curve_is_named(tmp_path):
    folder = tmp_path / "p"
    folder.mkdir()
    (folder / "config.json").write_text(json.dumps({"eval": {"speeds": []}}))
    (folder / "law.json").write_text("{}")
    with pytest.raises(ValueError, match="has no learning curve"):
        curve_folders(str(folder))
