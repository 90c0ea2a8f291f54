"""The results pages are regenerated from the stored cells, never typed.

``halfcar-gym pages`` rewrites docs/results/*/ and the generated blocks of README.md and
docs/*.md from the stored cells (halfcar_gym.evaluation.pages); these tests regenerate them into a
temporary folder, without simulating, and compare with what the repository holds.
"""

import importlib.util
import json
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from halfcar_gym.cli import main
from halfcar_gym.evaluation import learning, performance, studies
from halfcar_gym.evaluation.cells import BOUND_POLICY, load_cells
from halfcar_gym.evaluation.pages import BLOCK, REPRODUCTION, STORED, VEHICLES, regenerate, unfilled_cells
from halfcar_gym.evaluation.tables import SHARE_REFERENCE

ROOT = Path(__file__).resolve().parents[1]
TOP = ROOT / "docs" / "results" / "top"
#: policies the README's results table must show (the top folder's benchmark)
HEADLINE = ("mpc-preview", BOUND_POLICY, "es-preview-memory", "skyhook-continuous", "hinf-equivalent-preview",
            SHARE_REFERENCE)


#: every stored folder under docs/results that a generated block reads
FOLDERS = (*STORED, performance.FOLDER, learning.FOLDER, REPRODUCTION, VEHICLES, *studies.BLOCKS)


def _copy_repository(dest: Path, folders=FOLDERS) -> Path:
    """README.md, docs/*.md and the stored ``folders`` of the repository, copied under ``dest``."""
    (dest / "docs" / "results").mkdir(parents=True)
    shutil.copy(ROOT / "README.md", dest / "README.md")
    for page in (ROOT / "docs").glob("*.md"):
        shutil.copy(page, dest / "docs" / page.name)
    for name in folders:
        shutil.copytree(ROOT / "docs" / "results" / name, dest / "docs" / "results" / name)
    return dest


def test_stored_pages_match_their_cells():
    """Every stored folder's tables and every generated block equal their regeneration."""
    stale = regenerate(ROOT, check=True)
    assert not stale, f"stale results pages (run `halfcar-gym pages`): {[str(p) for p in stale]}"


def test_a_changed_cell_changes_the_pages(tmp_path):
    """The check sees one stored number changed: the regenerated README block and table differ."""
    root = _copy_repository(tmp_path)
    assert regenerate(root, check=True) == []
    cell = root / "docs" / "results" / "top" / "cells" / "mpc-preview@10.json"
    rec = json.loads(cell.read_text())
    rec["J"] *= 1.05
    cell.write_text(json.dumps(rec))
    stale = {p.relative_to(root).as_posix() for p in regenerate(root, check=True)}
    assert {"README.md", "docs/results/top/benchmark.md", "docs/results/top/benchmark.csv"} <= stale
    assert main(["pages", "--root", str(root), "--check"]) == 1
    assert main(["pages", "--root", str(root), "--no-figures"]) == 0       # rewrites ...
    assert regenerate(root, check=True) == []                                # ... and then matches


def test_every_stored_cell_fills_every_column_of_its_table():
    assert unfilled_cells(ROOT) == []


def test_a_cell_without_a_metric_of_its_table_fails_the_check(tmp_path, capsys):
    """A cell written before a metric existed leaves that column blank: ``pages --check`` fails
    and names the cell and the metric, even though the regenerated text matches."""
    root = _copy_repository(tmp_path)
    cell = root / "docs" / "results" / "top" / "cells" / "soft@10.json"
    rec = json.loads(cell.read_text())
    for key in ("rms", "ci95"):
        del rec[key]["pitch_acc_we"]
    cell.write_text(json.dumps(rec))
    assert main(["pages", "--root", str(root), "--no-figures"]) == 0
    capsys.readouterr()
    assert regenerate(root, check=True) == []                   # the texts match their cells ...
    assert main(["pages", "--root", str(root), "--check"]) == 1     # ... but a column cannot be filled
    out = capsys.readouterr().out
    assert f"{cell} has no pitch_acc_we" in out


def test_a_changed_benchmark_output_changes_the_performance_pages(tmp_path):
    """The performance table and the README's sentence follow the stored benchmark outputs."""
    root = _copy_repository(tmp_path)
    path = root / "docs" / "results" / performance.FOLDER / "bench_env.json"
    stored = json.loads(path.read_text())
    stored["result"]["mr_step_over_pendulum_cpu"] += 0.5
    path.write_text(json.dumps(stored))
    stale = {p.relative_to(root).as_posix() for p in regenerate(root, check=True)}
    assert stale == {"README.md", "docs/performance.md"}
    path.unlink()
    with pytest.raises(ValueError, match="benchmarks/store.py"):
        regenerate(root, check=True)


def test_a_changed_study_output_changes_its_page_only(tmp_path):
    """The comfort page's table follows the stored Monte-Carlo output; a missing output is named."""
    root = _copy_repository(tmp_path)
    path = root / "docs" / "results" / "comfort" / "simulate_1.5A.json"
    stored = json.loads(path.read_text())
    stored["rms"]["heave_acc_wk"] *= 1.1
    path.write_text(json.dumps(stored))
    stale = {p.relative_to(root).as_posix() for p in regenerate(root, check=True)}
    assert stale == {"docs/comfort.md"}
    table = studies.hard_damping_table(root / "docs" / "results" / "comfort")
    assert f"{stored['rms']['heave_acc_wk']:.3f} ± " in table
    path.unlink()
    with pytest.raises(ValueError, match="simulate_1.5A.json is missing"):
        regenerate(root, check=True)


def test_the_paper_pages_are_the_stored_reproduction(tmp_path):
    """docs/paper.md quotes the stored run's summary.md, whose counts are those of the verdicts in
    its reproduction.csv; a changed summary makes the check fail."""
    import csv

    folder = ROOT / "docs" / "results" / REPRODUCTION
    with open(folder / "reproduction.csv", newline="") as fh:
        verdicts = [r["verdict"] for r in csv.DictReader(fh)]
    counts = (f"{verdicts.count('reproduced')} reproduced, {verdicts.count('partly')} partly, "
              f"{verdicts.count('not reproduced')} not reproduced of {len(verdicts)} claims")
    assert counts in (ROOT / "docs" / "paper.md").read_text()
    root = _copy_repository(tmp_path)
    summary = root / "docs" / "results" / REPRODUCTION / "summary.md"
    summary.write_text(summary.read_text().replace("reproduced of", "reproduced (changed) of"))
    stale = {p.relative_to(root).as_posix() for p in regenerate(root, check=True)}
    assert stale == {"docs/paper.md"}


def test_a_family_vehicle_table_is_its_cells_mean_over_roads(tmp_path):
    """Each row of the stored family tables is the mean of the cell's per-road J (a second
    computation); a changed cell makes docs/vehicles.md stale."""
    from halfcar_gym.evaluation.family import load_family_cells

    for env in ("QuarterCarMR-v0", "FullCarMR-v0"):
        for rec in load_family_cells(ROOT / "docs" / "results" / VEHICLES / env):
            assert rec["J"] == pytest.approx(np.nanmean(rec["J_per_road"]), rel=1e-12)
            assert f"{rec['J']:.3f} ± {rec['J_ci95']:.3f}" in (ROOT / "docs" / "vehicles.md").read_text()
    root = _copy_repository(tmp_path)
    cell = root / "docs" / "results" / VEHICLES / "FullCarMR-v0" / "cells" / "soft@10.json"
    rec = json.loads(cell.read_text())
    rec["J"] *= 1.05
    cell.write_text(json.dumps(rec))
    assert {p.relative_to(root).as_posix() for p in regenerate(root, check=True)} == {"docs/vehicles.md"}


def test_headline_table_is_the_cells_mean_over_roads():
    """The README's J are the mean of each cell's per-road J (a second computation of the cells'
    J), for at least the policies the guide discusses."""
    text = (ROOT / "README.md").read_text()
    block = next(m.group("body") for m in BLOCK.finditer(text) if m.group("name") == "top/headline")
    rows = {r.split("|")[1].strip().strip("`"): r for r in block.splitlines() if r.startswith("| `")}
    assert set(HEADLINE) <= set(rows)
    speeds = [float(v) for v in re.findall(r"J at (\S+) m/s", block)]
    for rec in load_cells(TOP):
        c = rec["cell"]
        if c["policy"] not in rows or c.get("scenario", "nominal") != "nominal":
            continue
        per_road = np.array([j for j in rec["J_per_road"] if j is not None], dtype=float)
        shown = re.findall(r"(\d+\.\d+) ± (\d+\.\d+)", rows[c["policy"]])[speeds.index(c["speed"])]
        assert float(shown[0]) == pytest.approx(per_road.mean(), abs=0.005 + 1e-9), (c["policy"], c["speed"])
        half = stats.t.ppf(0.975, per_road.size - 1) * per_road.std(ddof=1) / math.sqrt(per_road.size)
        assert float(shown[1]) == pytest.approx(half, abs=0.005 + 1e-9), (c["policy"], c["speed"])   # 2 decimals


def test_nsga_page_is_its_stored_comparison():
    """compare.json is what docs/results/nsga/compare.py computes from the two stored fronts (the
    page's table is written from it by pages, which test_stored_pages_match_their_cells checks)."""
    path = ROOT / "docs" / "results" / "nsga" / "compare.py"
    spec = importlib.util.spec_from_file_location("nsga_compare", path)
    compare = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(compare)
    result = compare.compare()
    stored = json.loads((path.parent / "compare.json").read_text())
    assert _close(json.loads(json.dumps(result)), stored)


def _close(a, b) -> bool:
    """Equal structures, numbers within 1e-9 relative."""
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_close(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return isinstance(b, list) and len(a) == len(b) and all(_close(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, (int, float)):
        return a == pytest.approx(b, rel=1e-9) or (math.isnan(a) and math.isnan(b))
    return a == b


def test_pages_needs_a_repository(tmp_path, capsys):
    assert main(["pages", "--root", str(tmp_path), "--check"]) == 2
    err = capsys.readouterr().err.strip()
    assert "--root" in err and len(err.splitlines()) == 1
