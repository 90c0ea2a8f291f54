"""Deterministic road events and recorded profiles, alone or on top of the random roughness.

An event is a function of the distance ``x`` [m] travelled by the front wheel since the start of
an episode (the rear wheel meets it a wheelbase, (a + b) / V seconds, later, since both wheels
read the same profile):

* :class:`SpeedHump`: a round-top hump, ``h = H/2 (1 - cos(2 pi (x - x0) / L))`` on
  ``[x0, x0 + L]``; default 75 mm high and 3.7 m long, the common round-top road hump (UK Road
  Humps Regulations: 25-100 mm high, at least 0.9 m long).
* :class:`Pothole`: the same shape downwards; default 50 mm deep and 0.6 m long (the tyre's
  enveloping smooths the pothole's edges over about the contact length, which the cosine
  shape stands for).
* :class:`Step`: up by ``height`` at ``x0`` and down again ``length`` later (a kerb-like plateau;
  the linear tyre spring of this model takes the discontinuity without a rate term).
* :class:`SineSweep`: ``h = A sin(phi(x))`` over ``length`` with the spatial frequency
  (cycles per metre) rising linearly from ``n_start`` to ``n_end``.
* :class:`RecordedProfile`: elevation samples at a given spacing (CSV or NumPy file, or an
  array), linear between samples, zero before and after.

:class:`EventRoad` adds events to a road source of :mod:`halfcar_gym.physics.road` (or to a flat
road) with the sources' interface, ``start(rng)`` and ``take(n)``, so that the simulator, the
preview and the Monte-Carlo analysis read the events exactly as they read the roughness.
All lengths in m.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from halfcar_gym.physics.params import ParameterError, check_real

__all__ = ["SpeedHump", "Pothole", "Step", "SineSweep", "RecordedProfile", "EventRoad", "EVENT_KINDS",
           "make_event", "events_extent"]


def _haversine(x: np.ndarray, x0: float, length: float, height: float) -> np.ndarray:
    s = (x - x0) / length
    inside = (s >= 0.0) & (s <= 1.0)
    return np.where(inside, 0.5 * height * (1.0 - np.cos(2.0 * math.pi * np.clip(s, 0.0, 1.0))), 0.0)


class _Span:
    """An event over [at, at + length] [m]."""

    at: float
    length: float

    @property
    def end(self) -> float:
        """Distance [m] at which the event is over."""
        return self.at + self.length

    @property
    def peak(self) -> float:
        """Largest elevation magnitude of the event [m] (on 10,001 points of its span)."""
        return float(np.max(np.abs(self(np.linspace(self.at, self.end, 10001)))))


@dataclass(frozen=True)
class SpeedHump(_Span):
    """Round-top speed hump: height [m] and length [m] along the road, starting at ``at`` [m]."""

    at: float = 20.0
    height: float = 0.075
    length: float = 3.7
    #: the name of :data:`EVENT_KINDS` (not an argument): kept by ``dataclasses.asdict``, so that an
    #: event in an ``EnvSpec`` survives its JSON round trip
    kind: str = field(default="hump", init=False, repr=False)

    def __post_init__(self):
        check_real("hump at", self.at, 0.0)
        check_real("hump height", self.height, 0.0, 0.3, strict_low=True)
        check_real("hump length", self.length, 0.0, 50.0, strict_low=True)

    def __call__(self, x) -> np.ndarray:
        """Elevation [m] at distances ``x`` [m]."""
        return _haversine(np.asarray(x, dtype=float), self.at, self.length, self.height)


@dataclass(frozen=True)
class Pothole(_Span):
    """Pothole: depth [m] and length [m], starting at ``at`` [m]; a downward hump."""

    at: float = 20.0
    depth: float = 0.05
    length: float = 0.6
    #: the name of :data:`EVENT_KINDS` (not an argument): kept by ``dataclasses.asdict``, so that an
    #: event in an ``EnvSpec`` survives its JSON round trip
    kind: str = field(default="pothole", init=False, repr=False)

    def __post_init__(self):
        check_real("pothole at", self.at, 0.0)
        check_real("pothole depth", self.depth, 0.0, 0.3, strict_low=True)
        check_real("pothole length", self.length, 0.0, 10.0, strict_low=True)

    def __call__(self, x) -> np.ndarray:
        return -_haversine(np.asarray(x, dtype=float), self.at, self.length, self.depth)


@dataclass(frozen=True)
class Step(_Span):
    """Step up by ``height`` [m] (negative: down) at ``at`` [m] and back ``length`` [m] later."""

    at: float = 20.0
    height: float = 0.02
    length: float = 5.0
    #: the name of :data:`EVENT_KINDS` (not an argument): kept by ``dataclasses.asdict``, so that an
    #: event in an ``EnvSpec`` survives its JSON round trip
    kind: str = field(default="step", init=False, repr=False)

    def __post_init__(self):
        check_real("step at", self.at, 0.0)
        check_real("step height", self.height, -0.3, 0.3)
        check_real("step length", self.length, 0.0, 1e4, strict_low=True)

    def __call__(self, x) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        return np.where((x >= self.at) & (x < self.end), self.height, 0.0)


@dataclass(frozen=True)
class SineSweep(_Span):
    """Sine sweep of amplitude [m] over ``length`` [m] from ``at``, spatial frequency rising
    linearly from ``n_start`` to ``n_end`` [cycles/m] (at speed V: V n Hz)."""

    at: float = 5.0
    amplitude: float = 0.01
    length: float = 200.0
    n_start: float = 0.05
    n_end: float = 2.0
    #: the name of :data:`EVENT_KINDS` (not an argument): kept by ``dataclasses.asdict``, so that an
    #: event in an ``EnvSpec`` survives its JSON round trip
    kind: str = field(default="sweep", init=False, repr=False)

    def __post_init__(self):
        check_real("sweep at", self.at, 0.0)
        check_real("sweep amplitude", self.amplitude, 0.0, 0.2, strict_low=True)
        check_real("sweep length", self.length, 0.0, 1e5, strict_low=True)
        check_real("sweep n_start", self.n_start, 0.0, 100.0, strict_low=True)
        check_real("sweep n_end", self.n_end, 0.0, 100.0, strict_low=True)

    def frequency(self, x) -> np.ndarray:
        """Spatial frequency [cycles/m] at distances ``x`` [m] (inside the sweep)."""
        s = np.clip((np.asarray(x, dtype=float) - self.at) / self.length, 0.0, 1.0)
        return self.n_start + (self.n_end - self.n_start) * s

    def __call__(self, x) -> np.ndarray:
        u = np.asarray(x, dtype=float) - self.at
        inside = (u >= 0.0) & (u <= self.length)
        u = np.clip(u, 0.0, self.length)
        phase = 2.0 * math.pi * (self.n_start * u + 0.5 * (self.n_end - self.n_start) * u * u / self.length)
        return np.where(inside, self.amplitude * np.sin(phase), 0.0)


class RecordedProfile:
    """A measured profile: ``elevation`` samples [m] spaced ``spacing`` [m], the first at ``at``
    [m]; linear between samples, zero outside.  :meth:`from_file` reads a CSV (one column of
    elevations, or two: distance, elevation at uniform spacing) or a ``.npy`` file."""

    def __init__(self, elevation, spacing: float, at: float = 0.0):
        h = np.asarray(elevation, dtype=float)
        if h.ndim != 1 or h.size < 2:
            raise ParameterError(f"profile elevation must be a 1-D sequence of at least 2 samples, got shape {h.shape}")
        if not np.all(np.isfinite(h)):
            bad = int(np.flatnonzero(~np.isfinite(h))[0])
            raise ParameterError(f"profile elevation must be finite, sample {bad} is {h[bad]}")
        if np.max(np.abs(h)) > 1.0:
            raise ParameterError(f"profile elevation must lie in [-1, 1] m, got up to {np.max(np.abs(h)):g} m")
        self.elevation = h
        self.spacing = check_real("profile spacing", spacing, 0.0, 10.0, strict_low=True)
        self.at = check_real("profile at", at, 0.0)

    @classmethod
    def from_file(cls, path: str | os.PathLike, spacing: float | None = None, at: float = 0.0) -> RecordedProfile:
        """Read ``path`` (``.npy``, or CSV/text with one or two columns; a header line is skipped)."""
        path = Path(path)
        if not path.is_file():
            raise ParameterError(f"profile file {str(path)!r} does not exist")
        if path.suffix == ".npy":
            data = np.load(path)
        else:
            try:
                data = np.loadtxt(path, delimiter="," if path.suffix == ".csv" else None, ndmin=2)
            except ValueError:
                data = np.loadtxt(path, delimiter="," if path.suffix == ".csv" else None, ndmin=2, skiprows=1)
        data = np.asarray(data, dtype=float)
        if data.ndim == 2 and data.shape[1] == 2:
            dist, h = data[:, 0], data[:, 1]
            steps = np.diff(dist)
            if steps.size == 0 or not np.allclose(steps, steps[0], rtol=1e-6, atol=1e-9) or steps[0] <= 0:
                raise ParameterError(f"profile file {path.name!r}: distances must rise at a uniform spacing")
            spacing = float(steps[0]) if spacing is None else spacing
        elif data.ndim == 1 or data.shape[1] == 1:
            h = data.reshape(-1)
            if spacing is None:
                raise ParameterError(f"profile file {path.name!r} holds elevations only: give the spacing [m]")
        else:
            raise ParameterError(f"profile file {path.name!r} must have one or two columns, got {data.shape[1]}")
        return cls(h, spacing, at)

    @property
    def end(self) -> float:
        return self.at + (self.elevation.size - 1) * self.spacing

    @property
    def peak(self) -> float:
        return float(np.max(np.abs(self.elevation)))

    def __call__(self, x) -> np.ndarray:
        s = (np.asarray(x, dtype=float) - self.at) / self.spacing
        inside = (s >= 0.0) & (s <= self.elevation.size - 1)
        k = np.clip(np.floor(s).astype(np.intp), 0, self.elevation.size - 2)
        frac = np.clip(s - k, 0.0, 1.0)
        return np.where(inside, self.elevation[k] + frac * (self.elevation[k + 1] - self.elevation[k]), 0.0)


#: Event constructors by name, for the environments' ``events`` option.
EVENT_KINDS: dict[str, type] = {"hump": SpeedHump, "pothole": Pothole, "step": Step, "sweep": SineSweep,
                                "profile": RecordedProfile}


def make_event(spec):
    """An event from an event object or a mapping ``{"kind": name, **parameters}`` (a profile:
    ``{"kind": "profile", "file": path, "spacing": dx}`` or ``"elevation": [...]``)."""
    if callable(spec) and hasattr(spec, "end"):
        return spec
    if not isinstance(spec, dict) or "kind" not in spec:
        raise ParameterError(f"an event must be an event object or a mapping with 'kind' in {sorted(EVENT_KINDS)}, "
                             f"got {spec!r}")
    kw = dict(spec)
    kind = kw.pop("kind")
    if kind not in EVENT_KINDS:
        raise ParameterError(f"event kind must be one of {sorted(EVENT_KINDS)}, got {kind!r}")
    if kind == "profile":
        if "file" in kw:
            return RecordedProfile.from_file(kw.pop("file"), **kw)
        return RecordedProfile(**kw)
    try:
        return EVENT_KINDS[kind](**kw)
    except TypeError as exc:
        raise ParameterError(f"event {kind!r}: {exc}") from None


def events_extent(events) -> float:
    """Distance [m] after which every event is over (0 without events)."""
    return max((e.end for e in events), default=0.0)


class EventRoad:
    """A road source with deterministic events added: ``base`` (a source of
    :mod:`halfcar_gym.physics.road`, or None for a flat road) plus ``sum(event(x))``.

    Sample ``k`` of the source lies at distance ``(k - origin) dx`` [m] from the front wheel's
    start, so ``origin`` is the index of the front wheel's first grid point in the simulator's
    buffer (samples before it are behind the car at the start: the rear wheel's history).
    """

    def __init__(self, base, events, dx: float, origin: int):
        self.base = base
        self.events = tuple(make_event(e) for e in events)
        self.dx = check_real("dx", dx, 0.0, strict_low=True)
        self.origin = int(origin)
        self._k = 0

    def start(self, rng: np.random.Generator) -> None:
        """Begin a new realisation (of the base road; the events are the same every time)."""
        if self.base is not None:
            self.base.start(rng)
        self._k = 0

    def take(self, n: int) -> np.ndarray:
        """The next ``n`` grid samples [m]: the base road's plus the events'."""
        x = (np.arange(self._k, self._k + n) - self.origin) * self.dx
        self._k += n
        h = np.zeros(n) if self.base is None else np.asarray(self.base.take(n), dtype=float)
        for e in self.events:
            if x[-1] >= e.at and x[0] <= e.end:
                h = h + e(x)
        return h
