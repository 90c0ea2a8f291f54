"""The flat CSV tables beside the nested JSON results, and the records-shaped ``--json``.

Each CSV is read back with the standard library's csv module (and pandas, if installed, without
arguments) and checked against the JSON it flattens and against values computed here from the
per-road numbers (J's mean and its Student-t interval over the roads).
"""

import csv
import io
import json
import math

import numpy as np
import pytest
from scipy import stats

from halfcar_gym.cli import main
from halfcar_gym.evaluation.cells import CELL_COLUMNS, load_cells
from halfcar_gym.physics.metrics import COMFORT_METRIC_NAMES, METRIC_NAMES
from halfcar_gym.support.files import csv_text, write_csv

SMALL = ["--speeds", "10", "--realizations", "3", "--duration", "0.5", "--transient", "0.1", "--workers", "1"]


def read_rows(path) -> list[dict[str, str]]:
    """The rows of a CSV file by the stdlib reader; also parsed by pandas where it is installed."""
    text = path.read_text()
    rows = list(csv.DictReader(io.StringIO(text)))
    try:
        import pandas as pd
    except ImportError:
        return rows
    frame = pd.read_csv(path)
    assert list(frame.columns) == list(rows[0]) and len(frame) == len(rows)
    return rows


def is_flat(obj) -> bool:
    return isinstance(obj, dict) and all(not isinstance(v, (dict, list)) for v in obj.values())


def test_csv_text_round_trips_numbers_and_text_exactly(tmp_path):
    rows = [{"name": 'a, "quoted"\nname', "x": 0.1 + 0.2, "n": 3, "flag": True, "none": None},
            {"name": "b", "x": np.float64(1e-300), "n": np.int64(-7), "extra": float("inf")},
            {"name": "c", "x": float("nan")}]
    path = write_csv(tmp_path / "t.csv", rows)
    back = read_rows(path)
    assert list(back[0]) == ["name", "x", "n", "flag", "none", "extra"]      # keys in the order first met
    assert [r["name"] for r in back] == ['a, "quoted"\nname', "b", "c"]
    assert float(back[0]["x"]) == 0.1 + 0.2 and float(back[1]["x"]) == 1e-300 and math.isnan(float(back[2]["x"]))
    assert [r["n"] for r in back] == ["3", "-7", ""] and back[0]["flag"] == "True"
    assert back[0]["none"] == "" and back[0]["extra"] == "" and float(back[1]["extra"]) == math.inf
    assert csv_text([{"a": 1}], columns=["b", "a"]) == "b,a\n,1\n"


@pytest.mark.parametrize("value", [{"k": 1}, [1, 2], np.zeros(2)])
def test_csv_refuses_nested_values_naming_the_column(value):
    with pytest.raises(ValueError, match="CSV column 'rms' must hold one value per row"):
        csv_text([{"policy": "soft", "rms": value}])


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    """A small benchmark run by the CLI with --json (two policies, one speed, three roads)."""
    out = tmp_path_factory.mktemp("bench")
    capsys_out = io.StringIO()
    import contextlib

    with contextlib.redirect_stdout(capsys_out):
        assert main(["benchmark", "--policies", "soft,skyhook", *SMALL, "--out", str(out), "--json"]) == 0
    return out, json.loads(capsys_out.getvalue())


def test_cells_csv_has_one_row_per_policy_speed_scenario_and_metric(bench):
    out, _ = bench
    cells = load_cells(out)
    rows = read_rows(out / "cells.csv")
    assert tuple(rows[0]) == CELL_COLUMNS
    names = ["J", *METRIC_NAMES, *COMFORT_METRIC_NAMES]
    assert len(rows) == len(cells) * len(names) == 2 * len(names)
    by_key = {(r["policy"], float(r["speed"]), r["scenario"], r["metric"]): r for r in rows}
    assert len(by_key) == len(rows)
    for rec in cells:
        head = (rec["cell"]["policy"], rec["cell"]["speed"], "nominal")
        for k in names[1:]:
            row = by_key[(*head, k)]
            assert row["statistic"] == "rms" and float(row["value"]) == rec["rms"][k]
            assert float(row["ci95"]) == rec["ci95"][k]
        row = by_key[(*head, "J")]
        per_road = np.array(rec["J_per_road"])
        t = stats.t.ppf(0.975, per_road.size - 1)
        assert row["statistic"] == "mean" and int(row["roads"]) == int(row["valid_roads"]) == 3
        assert float(row["value"]) == pytest.approx(per_road.mean(), rel=1e-12)
        assert float(row["ci95"]) == pytest.approx(t * per_road.std(ddof=1) / math.sqrt(per_road.size), rel=1e-12)


def test_benchmark_json_is_one_flat_record_per_cell(bench):
    out, records = bench
    cells = {(c["cell"]["policy"], c["cell"]["speed"]): c for c in load_cells(out)}
    assert isinstance(records, list) and len(records) == len(cells) and all(map(is_flat, records))
    rows = read_rows(out / "cells.csv")
    for r in records:
        rec = cells[(r["policy"], r["speed"])]
        assert r["J"] == rec["J"] and r["J_ci95"] == rec["J_ci95"] and r["scenario"] == "nominal"
        for k in METRIC_NAMES + COMFORT_METRIC_NAMES:
            assert (r[k], r[f"{k}_ci95"]) == (rec["rms"][k], rec["ci95"][k])
        mine = [x for x in rows if x["policy"] == r["policy"]]
        assert {x["metric"]: float(x["value"]) for x in mine} == {x["metric"]: r[x["metric"]] for x in mine}


def test_the_benchmark_markdown_and_its_csv_keep_their_form(bench):
    """The existing tables are unchanged: benchmark.csv keeps its header, benchmark.md its columns."""
    out, _ = bench
    header = (out / "benchmark.csv").read_text().splitlines()[0]
    assert header.startswith("policy,speed,roads,diverged,J,J_ci95,heave_acc,heave_acc_ci95")
    assert (out / "benchmark.md").read_text().startswith("| speed [m/s] | policy | J | heave_acc |")
    assert len(read_rows(out / "benchmark.csv")) == 2


def test_weights_csv_is_the_front_of_weights_json(tmp_path, capsys):
    out = tmp_path / "w"
    assert main(["weights", "--population", "4", "--generations", "1", "--preview-distance", "0",
                 "--out", str(out), "--json"]) == 0
    summary = json.loads((out / "weights.json").read_text())
    rows = read_rows(out / "weights.csv")
    assert [r["point"] for r in rows] == ["front"] * len(summary["objectives"]) + ["compromise", "paper"]
    names = summary["weight_names"]
    assert list(rows[0]) == ["point", "index", "feasible", "J1", "J3+J4", "J5+J6", *[f"rho_{n}" for n in names]]
    for i, r in enumerate(rows[:-2]):
        assert int(r["index"]) == i and r["feasible"] == str(summary["feasible"][i])
        assert [float(r[k]) for k in ("J1", "J3+J4", "J5+J6")] == summary["objectives"][i]
        assert [float(r[f"rho_{n}"]) for n in names] == summary["front_weights"][i]
    comp = rows[-2]
    assert [float(comp[f"rho_{n}"]) for n in names] == [summary["compromise_weights"][n] for n in names]
    assert [float(rows[-1][k]) for k in ("J1", "J3+J4", "J5+J6")] == summary["paper"]


@pytest.mark.slow       # a small reproduction, about 40 s
def test_reproduction_csv_has_one_row_per_claim(tmp_path, capsys, monkeypatch):
    """reproduce on a small analysis (the CLI's speeds and Monte-Carlo replaced by a short run):
    reproduction.csv holds the claims of reproduction.json, as --json prints them."""
    import halfcar_gym.paper.figures as figures
    import halfcar_gym.paper.reproduce as reproduce

    real = reproduce.run

    def small(speeds, **kw):
        return real(np.array([6.0, 20.0]), mc_speeds=np.array([14.0]), realizations=2, duration=3.0,
                    transient=1.0, psd_speed=20.0, nsga=(4, 1), progress=False)

    monkeypatch.setattr(reproduce, "run", small)
    monkeypatch.setattr(figures, "write_figures", lambda rep, out: [])
    assert main(["reproduce", "--quick", "--out", str(tmp_path), "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    claims = json.loads((tmp_path / "reproduction.json").read_text())["claims"]
    rows = read_rows(tmp_path / "reproduction.csv")
    assert len(rows) == len(claims) == len(printed) >= 25
    assert all(map(is_flat, printed))
    assert [(r["where"], r["claim"], r["verdict"], r["reason"]) for r in rows] == \
        [(c["where"], c["text"], c["verdict"], c["reason"]) for c in claims] == \
        [(p["where"], p["claim"], p["verdict"], p["reason"]) for p in printed]


@pytest.mark.slow       # the optimisation of two roads and the LQ preview limit, about 60 s
def test_bound_csv_and_json(tmp_path, capsys):
    """bound: bound.csv one row per road (the road files' numbers), cells.csv with the clairvoyant
    cell and the active car's limit, --json one flat record per cell."""
    assert main(["bound", "--speeds", "12", "--realizations", "2", "--duration", "0.5", "--transient", "0.1",
                 "--seed", "5", "--max-iter", "20", "--workers", "1", "--out", str(tmp_path), "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert [r["policy"] for r in printed] == ["clairvoyant", "lq-preview-limit"] and all(map(is_flat, printed))
    roads = [json.loads(p.read_text()) for p in sorted((tmp_path / "bound").glob("*/road_*.json"))]
    rows = read_rows(tmp_path / "bound.csv")
    assert len(rows) == len(roads) == 2
    for r, road in zip(rows, roads):
        assert int(r["road"]) == road["road"] and float(r["J"]) == road["J"]
        assert {k: float(v) for k, v in r.items() if k.startswith("start_J_")} == \
            {f"start_J_{k}": v for k, v in road["start_J"].items()}
    cells = read_rows(tmp_path / "cells.csv")
    j = {r["policy"]: float(r["value"]) for r in cells if r["metric"] == "J"}
    assert j == {"clairvoyant": printed[0]["J"], "lq-preview-limit": printed[1]["J"]}
    assert float(printed[1]["preview_distance"]) > 0
