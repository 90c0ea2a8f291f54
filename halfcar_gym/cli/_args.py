"""Argument checks shared by the subcommands: each names its flag and the allowed range.

The ``type=`` factories (:func:`real`, :func:`integer`, :func:`speed_list`, :func:`names`) make
argparse refuse a bad value while parsing, before any work; the checks that need several
arguments (:func:`distinct_speeds`, :func:`output_folder`, :func:`roads_in_memory`) run at the
top of a subcommand and raise ValueError, which the dispatcher prints as one line.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

from ..envs.base import SPEED_LIMITS
from ..params import MRDamperParams

CURRENT_MAX = MRDamperParams().current_max   # largest coil current of the paper's damper [A]


def _range(low: float, high: float, unit: str, strict_low: bool) -> str:
    lo = "-inf" if low == -math.inf else f"{low:g}"
    hi = "inf" if high == math.inf else f"{high:g}"
    return f"{'(' if strict_low else '['}{lo}, {hi}{')' if high == math.inf else ']'}" + (f" {unit}" if unit else "")


def real(low: float = -math.inf, high: float = math.inf, unit: str = "", *, strict_low: bool = False):
    """argparse type: a finite float in [low, high] (``(low, ...`` if strict_low) in ``unit``."""
    allowed = _range(low, high, unit, strict_low)

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a real number in {allowed}, got {text!r}") from None
        if not (math.isfinite(v) and (v > low if strict_low else v >= low) and v <= high):
            raise argparse.ArgumentTypeError(f"must lie in {allowed}, got {text}")
        return v
    return parse


def integer(low: int, high: int | None = None):
    """argparse type: an integer in [low, high]; ``1e6`` is read as 1000000."""
    allowed = f">= {low}" if high is None else f"in [{low}, {high}]"

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            try:
                f = float(text)
            except ValueError:
                f = math.nan
            if not f.is_integer():
                raise argparse.ArgumentTypeError(f"must be an integer {allowed}, got {text!r}") from None
            v = int(f)
        if v < low or (high is not None and v > high):
            raise argparse.ArgumentTypeError(f"must be an integer {allowed}, got {text}")
        return v
    return parse


#: A vehicle speed in the environments' range [m/s].
speed = real(*SPEED_LIMITS, "m/s")
#: A seed of numpy's SeedSequence.
seed = integer(0)
#: A coil current of the paper's damper [A].
current = real(0.0, CURRENT_MAX, "A")


def _cell_key(v: float) -> str:
    return f"{v:g}"          # how a speed names its benchmark cell file


def distinct_speeds(flag: str, speeds: Sequence[float]) -> list[float]:
    """``speeds`` if no two print alike with ``:g`` (they would share a cell file and a table
    column), else ValueError naming ``flag``."""
    seen: dict[str, float] = {}
    for v in speeds:
        key = _cell_key(v)
        if key in seen:
            raise ValueError(f"{flag} must be distinct speeds (to 6 significant digits), got {seen[key]!r} "
                             f"and {v!r}, both {key} m/s")
        seen[key] = v
    return list(speeds)


def speed_list(text: str) -> list[float]:
    """argparse type: comma- or space-separated distinct speeds in the environments' range."""
    items = text.replace(",", " ").split()
    if not items:
        raise argparse.ArgumentTypeError(f"must list at least one speed in {_range(*SPEED_LIMITS, 'm/s', False)}")
    values = [speed(x) for x in items]
    try:
        return distinct_speeds("speeds", values)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("speeds ")) from None


def names(text: str) -> list[str]:
    """argparse type: comma- or space-separated names, at least one."""
    out = [x for x in text.replace(",", " ").split() if x]
    if not out:
        raise argparse.ArgumentTypeError("must name at least one policy, got an empty list")
    return out


def output_folder(flag: str, path: str | os.PathLike) -> Path:
    """Create the folder ``path`` (and its parents) and check that files can be written in it,
    else ValueError naming ``flag``: found out before the work, not after it."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ValueError(f"{flag} {str(path)!r} is a file; it must be a folder (created if missing)")
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=path, prefix=".write-test-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ValueError(f"{flag} {str(path)!r} must be a writable folder: {exc.strerror or exc}") from None
    return path


def roads_in_memory(realizations: int, speeds: Sequence[float]) -> None:
    """ValueError naming ``--realizations`` if a batch of that many roads does not fit in memory
    at the slowest of ``speeds`` (whose road buffers are longest)."""
    from ..montecarlo import check_batch_memory

    check_batch_memory("--realizations", realizations, min(speeds))


def _finite(obj):
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def dumps(obj) -> str:
    """JSON text of ``obj`` with every non-finite float as null: NaN and inf are not JSON."""
    return json.dumps(_finite(obj), allow_nan=False)
