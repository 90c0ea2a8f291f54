"""NSGA-II weight selection (section 5.3): a small budget beats random weights."""

from __future__ import annotations

import numpy as np
import pytest

from halfcar_gym.control import weights as W
from halfcar_gym.physics.metrics import PAPER_WEIGHTS


def _violation(e) -> float:
    return sum(max(0.0, g) for g in e.constraints)


def _beats(front_f, front_feasible, sample) -> bool:
    """Deb's constrained dominance of the sample by one front member: a feasible member beats an
    infeasible sample; among feasible points, Pareto dominance."""
    if _violation(sample) > 0:
        return bool(front_feasible.any())
    return any(W.dominates(f, sample.objectives) for f, ok in zip(front_f, front_feasible) if ok)


# the cheapest closed loop (no preview: exact Lyapunov, no frequency integration) for the search
FAST = dict(speeds=(10.0,), preview_distance=0.0, rear_preview=False)


@pytest.fixture(scope="module")
def search():
    return W.select_weights(population=20, generations=12, seed=3, **FAST)


def test_front_dominates_random_weights(search):
    rng = np.random.default_rng(11)
    b = np.array(W.DEFAULT_BOUNDS)
    assert search.front_feasible.any()
    for _ in range(20):
        e = W.evaluate_weights(10.0 ** rng.uniform(b[:, 0], b[:, 1]), **FAST)
        assert _beats(search.front_objectives, search.front_feasible, e), e


def test_front_is_mutually_non_dominated_and_compromise_on_it(search):
    f = search.front_objectives[search.front_feasible]
    for i in range(len(f)):
        assert not any(W.dominates(f[j], f[i]) for j in range(len(f)) if j != i)
    c = search.compromise
    assert c.feasible
    assert any(np.allclose(c.objectives, row, rtol=1e-6) for row in f)
    assert search.evaluations >= 20 * 12


def test_paper_weights_evaluation_and_defaults():
    e = W.evaluate_weights(PAPER_WEIGHTS)
    assert len(e.objectives) == 3 and all(v > 0 for v in e.objectives)
    assert len(e.constraints) == 4
    with pytest.raises(ValueError, match="weights"):
        W.evaluate_weights([1.0, 2.0])
    with pytest.raises(ValueError, match="population"):
        W.select_weights(population=2, generations=1)


def test_interrupted_search_resumes_to_the_uninterrupted_result(tmp_path, monkeypatch):
    """A run killed mid-generation continues from its checkpoint and ends bit for bit like one
    that was never interrupted; a checkpoint of other settings is refused."""
    kw = dict(population=8, generations=4, seed=5, **FAST)
    whole = W.select_weights(**kw)
    ck = tmp_path / "nsga.pkl"
    real, calls = W.hinf.design, {"n": 0}

    def failing(*a, **k):
        calls["n"] += 1
        if calls["n"] > 20:                       # inside the third generation
            raise RuntimeError("killed")
        return real(*a, **k)

    monkeypatch.setattr(W.hinf, "design", failing)
    with pytest.raises(RuntimeError, match="killed"):
        W.select_weights(checkpoint=ck, **kw)
    monkeypatch.setattr(W.hinf, "design", real)
    assert ck.exists() and not (tmp_path / "nsga.pkl.tmp").exists()
    resumed = W.select_weights(checkpoint=ck, **kw)
    np.testing.assert_array_equal(resumed.front_weights, whole.front_weights)
    np.testing.assert_array_equal(resumed.front_objectives, whole.front_objectives)
    with pytest.raises(ValueError, match="another search"):
        W.select_weights(checkpoint=ck, **{**kw, "seed": 6})
