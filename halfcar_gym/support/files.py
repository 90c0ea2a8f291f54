"""Files written whole or not at all: a reader never sees a half-written result.

:func:`write_csv` writes the flat tables next to the nested JSON results: plain CSV with one
header line that ``pandas.read_csv(path)`` and :class:`csv.DictReader` read without arguments.
"""

from __future__ import annotations

import csv
import io
import os
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path

__all__ = ["write_atomic", "write_csv", "csv_text"]


def write_atomic(path: str | os.PathLike, data: str | bytes) -> Path:
    """Write ``data`` (text as UTF-8, or bytes) to ``path`` through a temporary file in the same
    folder and :func:`os.replace`, so that ``path`` holds the old contents or the new ones, never a
    part; concurrent writers (processes of a pool) each use their own temporary file."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data.encode() if isinstance(data, str) else data)
        os.chmod(tmp, path.stat().st_mode & 0o777 if path.exists() else 0o666 & ~_umask())   # not mkstemp's 0600
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def csv_text(rows: Sequence[Mapping], columns: Sequence[str] | None = None) -> str:
    """CSV text of flat ``rows`` (mappings of column -> number, string, bool or None).

    The columns are ``columns`` or, by default, every key in the order first met; a key missing
    from a row and None give an empty field (NaN in pandas), floats are written exactly (shortest
    repr, ``nan``/``inf`` as pandas reads them).  A nested value (mapping, list) raises
    ``ValueError`` naming its column: flatten first.
    """
    if columns is None:
        columns = list(dict.fromkeys(k for row in rows for k in row))
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        writer.writerow([_cell(k, row.get(k)) for k in columns])
    return buf.getvalue()


def _cell(column: str, value) -> str:
    if value is None:
        return ""
    if isinstance(value, (Mapping, list, tuple, set)) or (hasattr(value, "ndim") and value.ndim > 0):
        raise ValueError(f"CSV column {column!r} must hold one value per row, got {type(value).__name__}")
    if hasattr(value, "item"):           # numpy scalars
        value = value.item()
    return str(value)


def write_csv(path: str | os.PathLike, rows: Sequence[Mapping], columns: Sequence[str] | None = None) -> Path:
    """:func:`csv_text` of ``rows`` written to ``path`` by :func:`write_atomic`."""
    return write_atomic(path, csv_text(rows, columns))
