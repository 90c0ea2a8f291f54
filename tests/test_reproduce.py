"""The reproduction pipeline: every figure, a verdict for every claim, consistent reports."""

import json

import matplotlib.image as mpimg
import numpy as np
import pytest

from halfcar_gym.paper import reproduce
from halfcar_gym.paper.claims import CHOICES, FAVOURABLE, SCHEMES, claims, variants
from halfcar_gym.paper.figures import write_figures
from halfcar_gym.paper.report import write_report
from halfcar_gym.paper.reproduce import run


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


def test_sensitivity_table_has_every_claim_and_variant(rep):
    cl = claims(rep)
    names = [n for n, _, _ in variants()] + [FAVOURABLE]
    cells = {(r["claim_id"], r["variant"]) for r in rep.sensitivity}
    assert len(rep.sensitivity) == len(cl) * len(names) == len(cells)
    assert cells == {(i + 1, n) for i in range(len(cl)) for n in names}
    default = [r for r in rep.sensitivity if r["variant"] == "default"]
    assert [(r["claim"], r["verdict"], r["reason"]) for r in default] == [(c.text, c.verdict, c.reason) for c in cl]


def test_robust_and_hinging_marks_follow_the_table(rep):
    fields = {f for f, *_ in CHOICES} | {"combination"}
    by = {}
    for r in rep.sensitivity:
        by.setdefault(r["claim_id"], []).append(r)
    for rows in by.values():
        base = next(r for r in rows if r["variant"] == "default")["verdict"]
        movers = {r["choice"] for r in rows if r["verdict"] != base}
        marks = {r["robustness"] for r in rows}
        assert len(marks) == 1
        mark = marks.pop()
        if movers:
            named = set(mark.removeprefix("hinging on ").split(", "))
            assert mark.startswith("hinging on ") and named == movers and named <= fields
        else:
            assert mark == "robust"


def test_sensitivity_csv_parses_and_the_report_names_choices_and_mode(rep, tmp_path):
    import csv
    write_report(rep, tmp_path, [])
    with open(tmp_path / "sensitivity.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == list(rep.sensitivity[0])
    assert [(int(r["claim_id"]), r["variant"], r["verdict"]) for r in rows] == \
        [(r["claim_id"], r["variant"], r["verdict"]) for r in rep.sensitivity]
    text = (tmp_path / "report.md").read_text()
    head = text.splitlines()[2]
    assert head.startswith("Mode: **custom**") and "m/s" in head
    assert "What this means when you use the package" in text and "Sensitivity of the verdicts" in text
    for fld in ("preview_distance", "margin", "adjoint", "noise", "feedback", "filter_noise",
                "rear_preview_at_zero", "combined_sign", "matched_force", "matched_share", "road_source"):
        assert f"(`{fld}`)" in text
    assert "Stand under every choice" in text and "Fall under every choice" in text
    assert (tmp_path / "paper_choices.md").read_text().count("| # | where | claim |") == 1
    assert "Sensitivity" in (tmp_path / "report.html").read_text()


def test_reasons_are_sentences_and_both_readings_are_judged(rep):
    cl = claims(rep)
    for c in cl:
        assert ": ;" not in c.reason and not c.reason.endswith(":") and len(c.reason.split()) >= 4, c
    fig18 = next(c for c in cl if c.where == "Fig. 18")
    assert fig18.reason.count(" Hz ") == 4
    texts = [c.text for c in cl]
    assert any("combined force" in t for t in texts) and any("actuator force U alone" in t for t in texts)
    assert sum("no preview at either wheel" in t for t in texts) == 2


def test_reproduce_still_offers_the_names_of_claims_figures_and_report():
    """The CLI's and users' former imports from halfcar_gym.paper.reproduce keep working."""
    assert (reproduce.claims, reproduce.write_figures, reproduce.write_report, reproduce.SCHEMES) == \
        (claims, write_figures, write_report, SCHEMES)


def test_the_choices_page_says_where_appendix_c_leaves_the_filter_unsolvable(rep, tmp_path):
    """The speeds named are those at which the filter with Appendix C's terms fails to exist,
    checked here by designing it again; the page says so."""
    from halfcar_gym.control import hinf

    bad = rep.settings["appendix_c_unsolvable"]
    ch = rep.settings["choices"]
    for v in rep.speeds:
        try:
            hinf.design(float(v), noise=ch["noise"], filter_noise="appendix-c",
                        filter_preview=(ch["preview_distance"], True))
            assert float(v) not in bad
        except ValueError:
            assert float(v) in bad
    write_report(rep, tmp_path, [])
    assert "Appendix C's P1, P2 terms" in (tmp_path / "paper_choices.md").read_text()


def test_a_claim_on_currents_says_where_the_smaller_one_is_clipped_at_zero(rep):
    """Fig. 7's I(e) > I(d) is empty where (d)'s current is clipped at 0 A: the reason says so
    (here with (d)'s front current set to 0 A and clipped at every speed)."""
    from dataclasses import replace

    cur = {**rep.currents, "d": rep.currents["d"].copy()}
    clip = {**rep.clipped, "d": rep.clipped["d"].copy()}
    cur["d"][:, 0], clip["d"][:, 0] = 0.0, True
    fig7 = claims(replace(rep, currents=cur, clipped=clip))[0]
    n = len(rep.speeds)
    assert fig7.where == "Fig. 7" and f"clipped at 0 A at {n} of {n} speeds" in fig7.reason
    if not np.any(rep.clipped["d"][:, 0] & (rep.currents["d"][:, 0] <= 1e-12)):
        assert "clipped at 0 A" not in claims(rep)[0].reason


def test_the_noise_share_is_what_a_loop_without_measurement_noise_leaves_out(rep):
    """Second method: the combined force's mean square of the loop driven by the road alone
    (measurement_noise=False) is the share of the full loop's that the noise does not drive."""
    from halfcar_gym.control import hinf

    ch = rep.settings["choices"]
    i = len(rep.speeds) - 1
    ctrl = hinf.design(float(rep.speeds[i]), margin=ch["margin"], noise=ch["noise"])
    for s, pd in (("b", 0.0), ("c", ch["preview_distance"])):
        full = hinf.closed_loop_rms(ctrl, pd)
        road = hinf.closed_loop_rms(ctrl, pd, measurement_noise=False)
        for k, side in enumerate(("front", "rear")):
            left = (road.rms[f"combined_{side}"] / full.rms[f"combined_{side}"]) ** 2
            assert abs((1 - rep.noise_share[s][i, k]) - left) < 1e-9


def test_the_report_says_why_and_where_the_filter_exists(rep, tmp_path):
    """The solvability table names the speeds at which designing the filter again fails, per R;
    the report holds the reasons and the counts that the claims give."""
    from halfcar_gym.control import hinf
    from halfcar_gym.paper.report import counts_line, verdict_counts

    ch = rep.settings["choices"]
    for r, bad in rep.settings["filter_unsolvable"].items():
        for v in rep.speeds:
            try:
                hinf.design(float(v), margin=ch["margin"], noise=float(r))
                assert float(v) not in bad
            except ValueError:
                assert float(v) in bad
    write_report(rep, tmp_path, [])
    text = (tmp_path / "report.md").read_text()
    assert "## Why the verdicts differ from the paper" in text and "noise share (b) front" in text
    counts = counts_line(verdict_counts(claims(rep)))
    assert counts in text and counts in (tmp_path / "summary.md").read_text()
    page = (tmp_path / "paper_choices.md").read_text()
    assert "| R [SI] | speeds without a filter |" in page and "Appendix C's P1, P2 terms" in page
