"""Argument checks shared by the subcommands: each names its flag and the allowed range.

argparse reads the formats (``type=float``, :func:`whole`, :func:`float_list`, :func:`name_list`);
each subcommand's ``run`` first calls :func:`check` with a range check per flag (:func:`real`,
:func:`integer`, :data:`speed`, ...), then :func:`output_folder`, before any work.  A bad value
raises ValueError, which the dispatcher prints as one line ``halfcar-gym CMD: error: --flag ...``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

from halfcar_gym.physics.params import MRDamperParams
from halfcar_gym.support.figures import DEFAULT_DPI, FORMATS, FigureStyle

CURRENT_MAX = MRDamperParams().current_max   # largest coil current of the paper's damper [A]


def whole(text: str) -> int:
    """argparse type: an integer, also written as ``1e6``."""
    try:
        return int(text)
    except ValueError:
        f = float(text)          # ValueError: argparse reports an invalid value
        if not f.is_integer():
            raise ValueError(text) from None
        return int(f)


whole.__name__ = "int"          # argparse: "invalid int value: 'x'"


def _items(text: str) -> list[str]:
    """The comma-separated items of ``text``; argparse error for an empty one (``10,,20``, ``5,``, ``""``)."""
    items = [x.strip() for x in text.split(",")]
    if not all(items):
        raise argparse.ArgumentTypeError(f"empty item in {text!r}: give comma-separated values, each non-empty")
    return items


def float_list(text: str) -> list[float]:
    """argparse type: comma-separated numbers."""
    items = _items(text)
    try:
        return [float(x) for x in items]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} must be comma-separated numbers") from None


def name_list(text: str) -> list[str]:
    """argparse type: comma-separated names."""
    return _items(text)


class _Extend(argparse.Action):
    """A list flag: ``--flag a,b`` and ``--flag a --flag b`` both give ``[a, b]``; the default is
    replaced by the first occurrence, not extended."""

    def __call__(self, parser, namespace, values, option_string=None):
        items = getattr(namespace, self.dest, None)
        setattr(namespace, self.dest, [*(items if items is not None and items is not self.default else []), *values])


def add_list(parser, *flags: str, of: str = "numbers", **kwargs) -> None:
    """Add a list flag, the one list syntax of every command: comma-separated, the flag may be
    repeated (``--speeds 5,10`` = ``--speeds 5 --speeds 10``); ``of`` is "numbers" or "names"."""
    parser.add_argument(*flags, type=float_list if of == "numbers" else name_list, action=_Extend, **kwargs)


def _range(low: float, high: float, unit: str, strict_low: bool) -> str:
    lo = "-inf" if low == -math.inf else f"{low:g}"
    hi = "inf)" if high == math.inf else f"{high:g}]"
    return f"{'(' if strict_low else '['}{lo}, {hi}" + (f" {unit}" if unit else "")


def real(low: float = -math.inf, high: float = math.inf, unit: str = "", *, strict_low: bool = False):
    """Check: a finite number in [low, high] (``(low, ...`` if strict_low) in ``unit``."""
    allowed = _range(low, high, unit, strict_low)

    def check(v: float) -> float:
        if not (math.isfinite(v) and (v > low if strict_low else v >= low) and v <= high):
            raise ValueError(f"must lie in {allowed}, got {v:g}")
        return v
    return check


def integer(low: int, high: int | None = None):
    """Check: an integer in [low, high]."""
    allowed = f">= {low}" if high is None else f"in [{low}, {high}]"

    def check(v: int) -> int:
        if v < low or (high is not None and v > high):
            raise ValueError(f"must be an integer {allowed}, got {v}")
        return v
    return check


def speed(v: float) -> float:
    """Check: a vehicle speed in the environments' range [m/s] (imported here: the environments'
    module loads the compiled kernels, which a command's parser does not need)."""
    from halfcar_gym.physics.params import SPEED_LIMITS

    return real(*SPEED_LIMITS, "m/s")(v)


#: A seed of numpy's SeedSequence.
seed = integer(0)
#: A coil current of the paper's damper [A].
current = real(0.0, CURRENT_MAX, "A")


def check(args, **checks: Callable) -> None:
    """Apply ``checks[dest]`` to ``args.<dest>`` (to each item of a list; None is left to the
    command's default); ValueError ``--dest-name ...`` for the first value out of range."""
    for dest, fn in checks.items():
        value = getattr(args, dest)
        if value is None:
            continue
        for v in (value if isinstance(value, list) else [value]):
            try:
                fn(v)
            except ValueError as exc:
                raise ValueError(f"--{dest.replace('_', '-')} {exc}") from None


def distinct(flag: str, values: Sequence) -> None:
    """ValueError naming ``flag`` if two of ``values`` are equal."""
    if len(set(values)) < len(values):
        shown = ", ".join(f"{v:g}" if isinstance(v, float) else str(v) for v in values)
        raise ValueError(f"{flag} must be distinct, got {shown}")


def distinct_speeds(flag: str, speeds: Sequence[float]) -> list[float]:
    """``speeds`` if no two print alike with ``:g`` (they would share a benchmark cell file and
    a table column), else ValueError naming ``flag``."""
    seen: dict[str, float] = {}
    for v in speeds:
        key = f"{v:g}"
        if key in seen:
            raise ValueError(f"{flag} must be distinct to 6 significant digits, got {seen[key]!r} and {v!r} "
                             f"(both {key} m/s)")
        seen[key] = v
    return list(speeds)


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
    from halfcar_gym.analysis.montecarlo import check_batch_memory

    check_batch_memory("--realizations", realizations, min(speeds))


def _finite(obj):
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


#: the vehicles ``--env`` offers to the analysis commands (the MR models; ids without the namespace)
VEHICLE_ENVS = ("HalfCarMR-v0", "QuarterCarMR-v0", "FullCarMR-v0")


def add_vehicle_options(parser) -> None:
    """``--env`` (the vehicle) and ``--tracks`` (the full car's two-track road) of an analysis command."""
    parser.add_argument("--env", default=VEHICLE_ENVS[0], type=lambda t: t.removeprefix("halfcar_gym/"),
                        choices=VEHICLE_ENVS, help="the vehicle, as its MR environment's id (default HalfCarMR-v0)")
    parser.add_argument("--tracks", choices=("isotropic", "independent", "identical"), default=None,
                        help="FullCarMR-v0 only: how the right wheel track follows the left (default isotropic)")


def family_vehicle(args):
    """``(vehicle, tracks)`` of ``--env`` / ``--tracks`` for the quarter or full car, None for the half car
    (its own analysis); ValueError naming the flag for ``--tracks`` with a one-track vehicle."""
    from halfcar_gym.physics import vehicles

    if args.tracks is not None and args.env != "FullCarMR-v0":
        raise ValueError(f"--tracks applies to --env FullCarMR-v0 only, got --env {args.env}")
    if args.env == "HalfCarMR-v0":
        return None
    if args.env == "QuarterCarMR-v0":
        return vehicles.quarter_car(), "identical"
    return vehicles.full_car(), args.tracks or "isotropic"


def corner_currents(vehicle, front: float, rear: float) -> tuple[float, ...]:
    """Each corner's current [A]: ``front`` on the front axle (and the quarter car), ``rear`` on the rear."""
    return tuple(rear if c.x < 0 else front for c in vehicle.corners)


def add_figure_options(parser) -> None:
    """``--format`` and ``--dpi`` of a command that writes figures (:class:`FigureStyle`)."""
    parser.add_argument("--format", choices=FORMATS, default="png", help="file format of the figures (default png)")
    parser.add_argument("--dpi", type=whole, default=DEFAULT_DPI,
                        help=f"resolution of raster figures [dots per inch], 20-1200 (default {DEFAULT_DPI})")


def figure_style(args) -> FigureStyle:
    """The :class:`FigureStyle` of ``--format`` and ``--dpi``; ValueError naming the flag."""
    try:
        return FigureStyle(args.format, args.dpi)
    except ValueError as exc:
        raise ValueError(f"--{exc}") from None


def dumps(obj) -> str:
    """JSON text of ``obj`` with every non-finite float as null: NaN and inf are not JSON."""
    return json.dumps(_finite(obj), allow_nan=False)
