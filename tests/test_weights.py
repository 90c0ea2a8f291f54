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


# --- the paper's binary coding (section 5.3) ---------------------------------------------------

def test_binary_decoding_against_a_hand_computation():
    """All zeros and all ones give the range ends; 1010 of 4 bits is k = 10, so low + 10/15 of the range."""
    b = [(0.0, 3.0)] * 6
    np.testing.assert_array_equal(W.decode_binary(np.zeros(24, dtype=bool), b, 4), np.zeros(6))
    np.testing.assert_array_equal(W.decode_binary(np.ones(24, dtype=bool), b, 4), np.full(6, 3.0))
    bits = np.zeros(24, dtype=bool)
    bits[0:4] = [1, 0, 1, 0]                          # k = 8 + 2 = 10 -> 3 * 10 / 15 = 2
    bits[20:24] = [0, 0, 0, 1]                        # k = 1 -> 3 / 15 = 0.2
    np.testing.assert_allclose(W.decode_binary(bits, b, 4), [2.0, 0, 0, 0, 0, 0.2], rtol=0, atol=1e-15)
    lo = np.array(W.DEFAULT_BOUNDS)[:, 0]
    hi = np.array(W.DEFAULT_BOUNDS)[:, 1]
    np.testing.assert_array_equal(W.decode_binary(np.zeros(6 * W.DEFAULT_BITS, dtype=bool)), lo)
    np.testing.assert_allclose(W.decode_binary(np.ones(6 * W.DEFAULT_BITS, dtype=bool)), hi, rtol=1e-15)
    with pytest.raises(ValueError, match="chromosome"):
        W.decode_binary(np.zeros(23, dtype=bool), b, 4)
    with pytest.raises(ValueError, match="coding"):
        W.select_weights(coding="gray", population=4, generations=1)
    with pytest.raises(ValueError, match="bits"):
        W.select_weights(coding="binary", bits=1, population=4, generations=1)


def _t(weights) -> np.ndarray:
    """rho3..rho8 as fractions of their log10 ranges, in [0, 1]."""
    b = np.array(W.DEFAULT_BOUNDS)
    x = np.log10([weights[k] for k in W.FREE_WEIGHTS])
    return (x - b[:, 0]) / (b[:, 1] - b[:, 0])


@pytest.fixture
def dtlz2(monkeypatch):
    """Replace the closed loop by DTLZ2 of the six variables (Deb et al. 2002): objectives
    (1 + g) times a point of the unit sphere's octant, g = sum of (t_i - 0.5)^2 over t_3..t_6, so
    the Pareto front is the octant itself (|f| = 1, reached at t_3..t_6 = 0.5); random points
    have E[g] = 1/3.  The MR bounds of (39)-(40) are 1 and 9 N^2, the combined force 2 N."""
    from types import SimpleNamespace

    def f(weights):
        t = np.clip(_t(weights), 0.0, 1.0)               # log10 round-off at the range ends
        g = float(np.sum((t[2:] - 0.5) ** 2))
        a, b = t[0] * np.pi / 2, t[1] * np.pi / 2
        return (1 + g) * np.array([np.cos(a) * np.cos(b), np.cos(a) * np.sin(b), np.sin(a)])

    def design(v, weights, rtol):
        return weights

    def closed_loop_rms(weights, pd, **kw):
        f1, f2, f3 = np.sqrt(f(weights))
        return SimpleNamespace(rms={"heave_acc": f1, "stroke_front": f2, "stroke_rear": 0.0, "tire_front": f3,
                                    "tire_rear": 0.0, "combined_front": 2.0, "combined_rear": 2.0})

    def linearization(v, i_front, i_rear, **kw):
        force = 3.0 if i_front > 0 else 1.0
        return SimpleNamespace(rms={"force_front": force, "force_rear": force})

    monkeypatch.setattr(W.hinf, "design", design)
    monkeypatch.setattr(W.hinf, "closed_loop_rms", closed_loop_rms)
    monkeypatch.setattr(W, "equivalent_linearization", linearization)
    return f


@pytest.mark.parametrize("coding", W.CODINGS)
def test_search_finds_a_known_pareto_front(dtlz2, coding):
    """Both codings converge to DTLZ2's front (|f| = 1) and spread over it; the binary front's
    weights lie on the 2^bits grid of the log10 ranges."""
    s = W.select_weights(population=40, generations=60, seed=1, coding=coding, bits=8)
    assert s.front_feasible.all() and len(s.front_objectives) >= 20
    norm = np.linalg.norm(s.front_objectives, axis=1)                    # 1 + g; random points: E[g] = 1/3
    assert norm.min() >= 1 - 1e-12 and np.median(norm) < 1.05 and norm.max() < 1.2, norm
    assert np.all(s.front_objectives.max(axis=0) > 0.9)                  # the three extremes are reached
    for row, obj in zip(s.front_weights, s.front_objectives):      # the weights returned are those evaluated
        np.testing.assert_allclose(dtlz2(dict(zip(W.FREE_WEIGHTS, row))), obj, rtol=1e-9)
    if coding == "binary":
        k = np.array([_t(dict(zip(W.FREE_WEIGHTS, row))) for row in s.front_weights]) * (2**8 - 1)
        np.testing.assert_allclose(k, np.round(k), atol=1e-6)
        assert s.coding == "binary" and s.bits == 8


def test_binary_search_is_deterministic_and_resumes(dtlz2, tmp_path, monkeypatch):
    """The same seed gives the same front, another seed another; a binary search killed
    mid-generation resumes from its checkpoint to the uninterrupted result."""
    kw = dict(population=12, generations=6, coding="binary", bits=8)
    a, b = W.select_weights(seed=4, **kw), W.select_weights(seed=4, **kw)
    np.testing.assert_array_equal(a.front_weights, b.front_weights)
    np.testing.assert_array_equal(a.front_objectives, b.front_objectives)
    assert not np.array_equal(W.select_weights(seed=5, **kw).front_objectives, a.front_objectives)
    ck = tmp_path / "nsga.pkl"
    real, calls = W.hinf.design, {"n": 0}

    def failing(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] > 30:                       # inside the third generation
            raise RuntimeError("killed")
        return real(*args, **kwargs)

    monkeypatch.setattr(W.hinf, "design", failing)
    with pytest.raises(RuntimeError, match="killed"):
        W.select_weights(seed=4, checkpoint=ck, **kw)
    monkeypatch.setattr(W.hinf, "design", real)
    resumed = W.select_weights(seed=4, checkpoint=ck, **kw)
    np.testing.assert_array_equal(resumed.front_weights, a.front_weights)
    np.testing.assert_array_equal(resumed.front_objectives, a.front_objectives)
    with pytest.raises(ValueError, match="another search"):
        W.select_weights(seed=4, checkpoint=ck, **{**kw, "bits": 9})


def test_cli_binary_coding(tmp_path, capsys):
    """weights --coding binary --bits 6: the compromise's rho lie on the 6-bit grid of the ranges
    and re-evaluate to the reported objectives; --bits without the binary coding is refused."""
    import json

    from halfcar_gym.cli import main

    cmd = ["weights", "--coding", "binary", "--bits", "6", "--population", "4", "--generations", "1",
           "--preview-distance", "0", "--out", str(tmp_path / "w"), "--json"]
    assert main(cmd) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["coding"] == "binary" and out["bits"] == 6
    k = _t(out["compromise_weights"]) * 63
    np.testing.assert_allclose(k, np.round(k), atol=1e-9)
    comp = W.evaluate_weights(out["compromise_weights"], preview_distance=0.0)
    assert comp.objectives == pytest.approx(out["compromise"], rel=1e-3)   # the search bisects Gamma_min to 1e-3
    assert main(["weights", "--bits", "6", "--out", str(tmp_path / "x")]) == 2
    assert "--bits" in capsys.readouterr().err and not (tmp_path / "x").exists()
