"""Equivalent linearization against Monte-Carlo simulation of the nonlinear model.

Acceptance: strokes, tyre deflections and accelerations within 8 %, damper forces
within 12 % at 5, 10, 20 m/s and 0 / 1.5 A.  The Monte-Carlo estimate has its own sampling
error, so each check allows the 95 % confidence half-width on top of the band.  The start-up
transient (40 s) covers about six time constants of the damper's slow mode, (C1 + C2) / K1 =
3.9-6.7 s.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from halfcar_gym.analysis.verification import ACCEPTANCE, compare, format_table, plot_comparison
from halfcar_gym.physics.metrics import METRIC_NAMES


def _check(res):
    failures = []
    for r in res.rows:
        for k, ok in r.within(include_ci=True).items():
            if not ok:
                failures.append((r.speed, r.current_front, k, r.rel_error[k], r.ci95[k] / r.monte_carlo[k]))
    assert not failures, failures


def test_linearization_matches_monte_carlo_reduced_sample():
    """16 roads x 100 s per case (CI half-widths of a few per cent)."""
    res = compare((5.0, 10.0, 20.0), (0.0, 1.5), duration=100.0, transient=40.0, realizations=16, seed=0)
    assert len(res.rows) == 6
    _check(res)
    # the sampling error stays well below the bands, so the check is not vacuous
    for r in res.rows:
        for k in METRIC_NAMES:
            assert r.ci95[k] / r.monte_carlo[k] < 0.75 * ACCEPTANCE[k]


@pytest.mark.slow
def test_linearization_matches_monte_carlo_full_sample():
    """40 roads x 200 s per case."""
    res = compare((5.0, 10.0, 20.0), (0.0, 1.5), duration=200.0, transient=40.0, realizations=40, seed=1)
    _check(res)
    # the known signs of the Gaussian closure's error: forces under-predicted
    for r in res.rows:
        assert r.rel_error["force_front"] < 0 and r.rel_error["force_rear"] < 0


def test_report_table_figure_and_cli(tmp_path, capsys):
    res = compare((8.0,), ((1.0, 0.5),), duration=5.0, transient=5.0, realizations=3, seed=2)
    text = format_table(res)
    assert "8" in text and "1/0.5" in text and "max |err|" in text
    row = res.rows[0]
    for k in METRIC_NAMES:
        assert row.rel_error[k] == pytest.approx(row.linear[k] / row.monte_carlo[k] - 1)
    png = plot_comparison(res, tmp_path / "v.png", n_curve=8)
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"

    from halfcar_gym.cli import main

    assert main(["verify", "--speeds", "6", "--currents", "0.5", "--duration", "3", "--transient", "2",
                 "--realizations", "2", "--out", str(tmp_path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert (tmp_path / "verify_linearization.png").exists()
    assert out["rows"][0]["speed"] == 6.0 and set(out["rows"][0]["rel_error"]) == set(METRIC_NAMES)
    assert np.isfinite(out["rows"][0]["J_monte_carlo"])
    assert main(["verify", "--speeds", "-1", "--realizations", "2"]) == 2
