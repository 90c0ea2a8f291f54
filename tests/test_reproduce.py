"""The reproduction pipeline: every figure, a verdict for every claim, consistent reports."""

import json

import matplotlib.image as mpimg
import numpy as np
import pytest

from halfcar_gym.reproduce import SCHEMES, claims, run, write_figures, write_report


@pytest.fixture(scope="module")
def rep():
    return run(np.array([6.0, 14.0, 20.0]), mc_speeds=np.array([14.0]), realizations=3, duration=5.0,
               transient=2.0, psd_speed=20.0, nsga=(6, 2), progress=False)


def test_every_figure_is_a_png_with_content(rep, tmp_path):
    figs = write_figures(rep, tmp_path)
    names = {p.stem for p in figs}
    assert {"fig05_pareto", "fig06_road_psd", "fig11_overall_J", "fig18_heave_acc_psd", "fig19_pitch_acc_psd"} <= names
    assert len(figs) == 15
    for p in figs:
        img = mpimg.imread(p)
        assert img.shape[0] > 300 and img.std() > 0.01


def test_every_claim_has_a_verdict_and_the_reports_agree(rep, tmp_path):
    figs = write_figures(rep, tmp_path)
    md, html, js = write_report(rep, tmp_path, figs)
    cl = claims(rep)
    assert len(cl) >= 25 and {c.verdict for c in cl} <= {"reproduced", "partly", "not reproduced"}
    text = md.read_text()
    for c in cl:
        assert c.text in text
    assert html.read_text().count("data:image/png;base64,") == len(figs)
    data = json.loads(js.read_text())
    assert [c["verdict"] for c in data["claims"]] == [c.verdict for c in cl]


def test_schemes_are_ordered_as_physics_demands(rep):
    """Independent sanity: active control with preview beats the same without (Eq. 42), both
    beat the passive car, and the MR equivalents sit between passive and active."""
    J = rep.J
    assert np.all(J["c"] < J["b"]) and np.all(J["b"] < J["a"])
    for s in "de":
        assert np.all(J[s] < J["a"]) and np.all(J[s] > J["c"])
    assert set(rep.J) == set(SCHEMES)
