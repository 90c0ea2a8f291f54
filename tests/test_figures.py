"""Figures in PNG, SVG or PDF at a chosen resolution, from every command that plots."""

import json
import struct
from pathlib import Path

import pytest

from halfcar_gym.cli import main
from halfcar_gym.evaluation.cells import load_cells
from halfcar_gym.evaluation.pages import write_results
from halfcar_gym.support.figures import FigureStyle

ROOT = Path(__file__).resolve().parents[1]


def _png_size(path: Path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", head[16:24])


def test_the_damper_figure_in_each_format_and_resolution(tmp_path, capsys):
    sizes = {}
    for fmt, dpi in (("png", 50), ("png", 100), ("svg", 110), ("pdf", 110)):
        out = tmp_path / f"{fmt}{dpi}"
        assert main(["damper", "--cycles", "1", "--currents", "0,1.5", "--format", fmt, "--dpi", str(dpi),
                     "--out", str(out), "--json"]) == 0
        rec = json.loads(capsys.readouterr().out)
        path = Path(rec["figure"])
        assert path == out / f"fig3_damper.{fmt}" and path.is_file()
        if fmt == "png":
            sizes[dpi] = _png_size(path)
        elif fmt == "svg":
            assert b"<svg" in path.read_bytes()[:400]
        else:
            assert path.read_bytes()[:5] == b"%PDF-"
    assert sizes[100][0] == pytest.approx(2 * sizes[50][0], abs=2)     # pixels scale with the dpi


def test_the_benchmark_figures_of_stored_cells_as_svg(tmp_path):
    recs = load_cells(ROOT / "docs" / "results" / "top")
    written = write_results(recs, tmp_path, cells=ROOT / "docs" / "results" / "top", figure=FigureStyle("svg"))
    assert written["figures"] and all(p.suffix == ".svg" and p.is_file() for p in written["figures"])
    assert not list(tmp_path.glob("*.png"))


@pytest.mark.parametrize("fmt, dpi, field", [("jpg", 110, "format"), ("png", 5, "dpi"), ("png", 110.0, "dpi")])
def test_a_bad_figure_style_names_the_field(fmt, dpi, field):
    with pytest.raises(ValueError, match=field):
        FigureStyle(fmt, dpi)
