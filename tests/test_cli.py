"""The command line: help for every subcommand, simulate's JSON, clear errors."""

import json

import pytest

from halfcar_gym.analysis.linearization import equivalent_linearization
from halfcar_gym.cli import build_parser, main
from halfcar_gym.physics.metrics import COMFORT_METRIC_NAMES, METRIC_NAMES

SUBCOMMANDS = ("analyze", "benchmark", "bound", "curves", "damper", "export", "imitate", "pages", "reproduce",
               "simulate", "train", "verify", "weights")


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
    assert set(out["rms"]) == set(METRIC_NAMES + COMFORT_METRIC_NAMES) == set(out["ci95"])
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
    from halfcar_gym.control.weights import dominates, evaluate_weights
    from halfcar_gym.physics.metrics import PAPER_WEIGHTS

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


def _diverging(monkeypatch, bound):
    """Make every Monte-Carlo run of the CLI count a state entry beyond ``bound`` [SI] as a blow-up."""
    import functools

    import halfcar_gym.analysis.montecarlo as mc

    monkeypatch.setattr(mc, "simulate_rms", functools.partial(mc.simulate_rms, state_bound=bound))


def test_the_statistics_are_over_the_roads_that_ran_to_the_end():
    """With a state bound some roads exceed, each survivor's rms is that of the same road in a run
    where no road diverges, and the pooled rms is over the survivors only."""
    import numpy as np

    from halfcar_gym.analysis.montecarlo import simulate_rms

    kw = dict(duration=3.0, transient=0.5, realizations=8, seed=1)
    full = simulate_rms(10.0, 0.0, 0.0, **kw)
    cut = simulate_rms(10.0, 0.0, 0.0, state_bound=1.5, **kw)
    assert full.diverged == 0 and 2 <= cut.realizations < 8 and cut.realizations + cut.diverged == 8
    match = [int(np.argmin(np.abs(full.per_realization - row).max(axis=1))) for row in cut.per_realization]
    assert len(set(match)) == cut.realizations
    assert np.allclose(cut.per_realization, full.per_realization[match], rtol=1e-12, atol=0)
    pooled = np.sqrt(np.mean(full.per_realization[match] ** 2, axis=0))
    assert np.allclose([cut.rms[k] for k in METRIC_NAMES], pooled, rtol=1e-12)


def test_simulate_shows_the_diverged_roads(monkeypatch, capsys):
    from halfcar_gym.analysis.montecarlo import simulate_rms

    lib = simulate_rms(10.0, 0.0, 0.0, duration=3.0, transient=0.5, realizations=8, seed=1, state_bound=1.5)
    assert lib.diverged > 0
    _diverging(monkeypatch, 1.5)
    cmd = ["simulate", "--speed", "10", "--duration", "3", "--transient", "0.5", "--realizations", "8",
           "--seed", "1"]
    assert main(cmd) == 0
    text = capsys.readouterr().out
    assert f"{lib.diverged} diverged*" in text and f"* {lib.diverged} of 8 roads diverged" in text
    assert [line for line in text.splitlines() if line.startswith("J (Eq. 26)")][0].endswith("*")
    assert main(cmd + ["--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["diverged"] == lib.diverged and out["realizations"] == 8 - lib.diverged


def test_verify_table_marks_rows_with_diverged_roads_and_does_not_pass_them():
    """A row whose Monte-Carlo lost roads is marked and fails the check, whatever its errors; a row
    with fewer than two surviving roads (no interval) is not within its band."""
    import math

    from halfcar_gym.analysis.verification import ComparisonRow, Verification, format_table

    same = {k: 1.0 for k in METRIC_NAMES}
    ci = {k: 0.01 for k in METRIC_NAMES}
    zero = {k: 0.0 for k in METRIC_NAMES}

    def row(speed, diverged, ci95=ci):
        return ComparisonRow(speed=speed, current_front=0.0, current_rear=0.0, linear=same, monte_carlo=same,
                             ci95=ci95, rel_error=zero, iterations=3, J_linear=1.0, J_monte_carlo=1.0,
                             diverged=diverged)

    clean = Verification(rows=(row(5.0, 0),), duration=10.0, transient=1.0, realizations=4, seed=0)
    assert clean.passed() and format_table(clean).endswith("yes")
    lost = Verification(rows=(row(5.0, 0), row(10.0, 2)), duration=10.0, transient=1.0, realizations=4, seed=0)
    text = format_table(lost)
    assert not lost.passed() and lost.diverged() == 2 and text.endswith("NO (roads diverged)")
    assert [line for line in text.splitlines() if line.strip().startswith("10 ")][0].endswith("2*")
    assert "* 2 Monte-Carlo roads diverged" in text
    alone = row(5.0, 3, ci95={k: math.inf for k in METRIC_NAMES})
    assert not any(alone.within().values())
    assert "inf" not in format_table(Verification(rows=(alone,), duration=10.0, transient=1.0, realizations=4,
                                                  seed=0))
