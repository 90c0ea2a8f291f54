"""The command line: help for every subcommand, simulate's JSON, clear errors."""

import json

import pytest

from halfcar_gym.cli import build_parser, main
from halfcar_gym.linearization import equivalent_linearization
from halfcar_gym.metrics import METRIC_NAMES

SUBCOMMANDS = ("analyze", "benchmark", "damper", "reproduce", "simulate", "train", "verify", "weights")


def test_every_subcommand_has_help(capsys):
    parser = build_parser()
    names = set(parser._subparsers._group_actions[0].choices)
    assert set(SUBCOMMANDS) <= names
    for name in SUBCOMMANDS:
        with pytest.raises(SystemExit) as exc:
            main([name, "--help"])
        assert exc.value.code == 0
    assert "usage" in capsys.readouterr().out


def test_simulate_json_agrees_with_the_linearization(capsys):
    """simulate --json gives every metric; at 0 A its rms lies within the Gaussian closure's
    known error (8 %, forces 12 %) plus the Monte-Carlo interval of the equivalent linearization."""
    assert main(["simulate", "--speed", "10", "--realizations", "8", "--duration", "40",
                 "--transient", "10", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["rms"]) == set(METRIC_NAMES) == set(out["ci95"])
    lin = equivalent_linearization(10.0, 0.0, 0.0).rms
    for k in METRIC_NAMES:
        tol = 0.12 if k.startswith("force") else 0.08
        assert abs(lin[k] / out["rms"][k] - 1) < tol + out["ci95"][k] / out["rms"][k], k


def test_bad_input_is_one_clear_line(capsys):
    """Exit code 2 and one line naming the flag (more cases in test_cli_errors.py)."""
    assert main(["simulate", "--speed", "-3", "--json"]) == 2
    err = capsys.readouterr().err
    assert "--speed" in err and "Traceback" not in err
    assert main(["simulate", "--current-front", "2.0", "--json"]) == 2
    assert "--current-front" in capsys.readouterr().err


def test_weights_json_evaluates_the_compromise_and_the_paper_alike(capsys, tmp_path):
    """weights --json: a front of non-dominated points, the compromise and the paper's rho with
    objectives re-evaluated independently by evaluate_weights; a rerun resumes the finished search."""
    from halfcar_gym.metrics import PAPER_WEIGHTS
    from halfcar_gym.weights import dominates, evaluate_weights

    cmd = ["weights", "--population", "6", "--generations", "2", "--preview-distance", "0",
           "--out", str(tmp_path), "--json"]
    assert main(cmd) == 0
    out = json.loads(capsys.readouterr().out)
    assert (tmp_path / "fig05_pareto.png").stat().st_size > 0
    assert json.loads((tmp_path / "weights.json").read_text()) == out
    f = out["objectives"]
    assert not any(dominates(a, b) for a in f for b in f)
    comp = evaluate_weights(out["compromise_weights"], preview_distance=0.0)
    assert comp.objectives == pytest.approx(out["compromise"], rel=1e-3)   # the search bisects Gamma_min to 1e-3
    assert evaluate_weights(PAPER_WEIGHTS, preview_distance=0.0).objectives == pytest.approx(out["paper"], rel=1e-12)
    assert main(cmd) == 0                                          # resumes: nothing left to do
    assert json.loads(capsys.readouterr().out) == out
