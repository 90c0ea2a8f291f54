"""How figures are written: PNG, SVG or PDF, at a given resolution, one rule for every command."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

__all__ = ["FORMATS", "DEFAULT_DPI", "FigureStyle", "PNG"]

#: the file formats a figure can be written in (matplotlib's savefig)
FORMATS = ("png", "svg", "pdf")
#: resolution of the raster figures [dots per inch] unless asked otherwise (the stored pages' figures)
DEFAULT_DPI = 110
_DPI_RANGE = (20, 1200)


@dataclass(frozen=True)
class FigureStyle:
    """``format`` one of :data:`FORMATS`; ``dpi`` the resolution of raster output [1/inch]
    (also of the raster parts of SVG and PDF).  ValueError naming the field otherwise."""

    format: str = "png"
    dpi: int = DEFAULT_DPI

    def __post_init__(self):
        if self.format not in FORMATS:
            raise ValueError(f"format must be one of {', '.join(FORMATS)}, got {self.format!r}")
        lo, hi = _DPI_RANGE
        if isinstance(self.dpi, bool) or not isinstance(self.dpi, int) or not lo <= self.dpi <= hi:
            raise ValueError(f"dpi must be an integer in [{_DPI_RANGE[0]}, {_DPI_RANGE[1]}], got {self.dpi!r}")

    def path(self, folder: str | os.PathLike, stem: str) -> Path:
        """``folder/stem.<format>``."""
        return Path(folder) / f"{stem}.{self.format}"

    def save(self, fig, folder: str | os.PathLike, stem: str) -> Path:
        """Write the matplotlib figure ``fig`` as ``folder/stem.<format>``; returns the path."""
        path = self.path(folder, stem)
        fig.savefig(path, dpi=self.dpi)
        return path


#: the default: PNG at :data:`DEFAULT_DPI` (the stored pages' figures)
PNG = FigureStyle()
