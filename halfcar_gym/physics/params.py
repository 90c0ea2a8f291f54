"""Physical parameters of the paper's half car, MR damper and road, in SI units.

Every object is a frozen dataclass whose defaults are the paper's values (section 8 for the
vehicle and road, section 4.3 for the MR damper).  Construction validates each field and raises
:class:`ParameterError` (a ``ValueError``) naming the field and its allowed range.

Glossary of symbols (paper notation):
``M`` sprung mass, ``I`` pitch inertia, ``m_f, m_r`` unsprung masses, ``K_f, K_r`` suspension
springs, ``C_f, C_r`` passive dampers of the active model, ``K_tf, K_tr`` tyre stiffnesses,
``a, b`` distances from the centre of gravity to the front / rear axle, ``alpha_r`` road
correlation coefficient, ``sigma^2`` road variance.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "ParameterError",
    "VehicleParams",
    "MRDamperParams",
    "RoadParams",
    "ISO8608_CLASSES",
    "SPEED_LIMITS",
    "ISO8608_REFUSED",
    "check_real",
    "CONTROL_PERIOD",
    "SUB_STEP",
    "PREVIEW_DISTANCE",
    "PREVIEW_POINTS",
    "FORCE_MAX",
    "GRAVITY",
    "static_wheel_loads",
    "EndStopParams",
    "end_stop_params",
]


class ParameterError(ValueError):
    """A parameter outside its physical range; the message names the field."""


def _spec(default: float, low: float, *, strict: bool = True, doc: str = "") -> float:
    """A float field with a lower bound (``> low`` when strict, else ``>= low``)."""
    return field(default=default, metadata={"low": low, "strict": strict, "doc": doc})


def check_real(name: str, value: float, low: float = -math.inf, high: float = math.inf,
               *, strict_low: bool = False, strict_high: bool = False, unit: str = "",
               error: type[ValueError] = ParameterError) -> float:
    """Return ``value`` as float if finite and inside the range, else raise ``error`` naming ``name``.

    The one validator of real arguments of the package (parameters, environments, analysis):
    booleans and strings are refused (``True`` is no mass, ``"5"`` no speed), numpy scalars
    accepted; the message states the allowed range (and ``unit``, if given).
    """
    lb = "(" if strict_low else "["
    hb = ")" if strict_high else "]"
    bounded = math.isfinite(low) or math.isfinite(high)
    allowed = (f" in {lb}{low}, {high}{hb}" if bounded else "") + (f" {unit}" if unit else "")
    if isinstance(value, (bool, np.bool_, str, bytes)):
        raise error(f"{name} must be a real number{allowed}, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError, OverflowError):
        raise error(f"{name} must be a real number{allowed}, got {value!r}") from None
    if not math.isfinite(v):
        raise error(f"{name} must be finite{allowed}, got {v}")
    lo_bad = v <= low if strict_low else v < low
    hi_bad = v >= high if strict_high else v > high
    if lo_bad or hi_bad:
        raise error(f"{name} must lie in {lb}{low}, {high}{hb}{f' {unit}' if unit else ''}, got {v}")
    return v


class _Validated:
    """Mixin: validate every float field against its metadata bound after construction."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            if "low" not in f.metadata:
                continue
            v = check_real(f"{type(self).__name__}.{f.name}", getattr(self, f.name),
                           f.metadata["low"], strict_low=f.metadata["strict"])
            object.__setattr__(self, f.name, v)

    def replace(self, **changes):
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class VehicleParams(_Validated):
    """Half-car body, suspension and tyres (paper section 8).

    The passive dampers ``damping_front`` / ``damping_rear`` (C_f, C_r) belong to the active
    model, Eqs. (21)-(24); the semi-active model, Eqs. (4)-(7), has MR dampers instead.
    """

    sprung_mass: float = _spec(1200.0, 0.0, doc="M, body mass [kg]")
    pitch_inertia: float = _spec(1800.0, 0.0, doc="I, body pitch inertia about the c.g. [kg m^2]")
    unsprung_mass_front: float = _spec(75.0, 0.0, doc="m_f, front wheel mass [kg]")
    unsprung_mass_rear: float = _spec(80.0, 0.0, doc="m_r, rear wheel mass [kg]")
    spring_front: float = _spec(30e3, 0.0, strict=False, doc="K_f, front suspension spring [N m^-1]")
    spring_rear: float = _spec(30e3, 0.0, strict=False, doc="K_r, rear suspension spring [N m^-1]")
    damping_front: float = _spec(400.0, 0.0, strict=False, doc="C_f, front passive damper [N s m^-1]")
    damping_rear: float = _spec(450.0, 0.0, strict=False, doc="C_r, rear passive damper [N s m^-1]")
    tire_front: float = _spec(300e3, 0.0, doc="K_tf, front tyre stiffness [N m^-1]")
    tire_rear: float = _spec(300e3, 0.0, doc="K_tr, rear tyre stiffness [N m^-1]")
    a: float = _spec(1.011, 0.0, doc="distance c.g. to front axle [m]")
    b: float = _spec(1.803, 0.0, doc="distance c.g. to rear axle [m]")

    @property
    def wheelbase(self) -> float:
        """a + b [m]."""
        return self.a + self.b


@dataclass(frozen=True)
class MRDamperParams(_Validated):
    """Modified Bouc-Wen MR damper, paper Eqs. (8)-(13), parameters of section 4.3.

    ``C1``, ``C2`` and ``alpha`` are linear in the current ``A`` [A]:
    ``C1 = c1_a + c1_b A`` etc.  The smoothness exponent ``n`` is not printed in the paper;
    the units of beta and gamma and the linearization formulas imply n = 1.
    ``current_time_constant`` > 0 adds a first-order lag between commanded and effective
    current (0, the paper's assumption, applies the current instantly).
    """

    k1: float = _spec(1206.8, 0.0, strict=False, doc="K1, accumulator spring [N m^-1]")
    k2: float = _spec(1017.7, 0.0, strict=False, doc="K2, spring across the damper [N m^-1]")
    alpha_a: float = _spec(4179.2, 0.0, strict=False, doc="alpha at 0 A [N m^-1]")
    alpha_b: float = _spec(1591.7, 0.0, strict=False, doc="d alpha / d A [N m^-1 A^-1]")
    c1_a: float = _spec(399.68, 0.0, doc="C1 at 0 A [N s m^-1]")
    c1_b: float = _spec(499.06, 0.0, strict=False, doc="d C1 / d A [N s m^-1 A^-1]")
    c2_a: float = _spec(4307.4, 0.0, doc="C2 at 0 A [N s m^-1]")
    c2_b: float = _spec(1541.4, 0.0, strict=False, doc="d C2 / d A [N s m^-1 A^-1]")
    beta: float = _spec(8.17, 0.0, strict=False, doc="Bouc-Wen beta [m^-1] (n = 1)")
    gamma: float = _spec(1183.9, 0.0, strict=False, doc="Bouc-Wen gamma [m^-1] (n = 1)")
    a_bw: float = _spec(75.676, 0.0, doc="Bouc-Wen A [-]")
    n: float = _spec(1.0, 0.0, doc="Bouc-Wen smoothness exponent [-]")
    current_max: float = _spec(1.5, 0.0, doc="largest coil current; currents lie in [0, current_max] [A]")
    current_time_constant: float = _spec(0.0, 0.0, strict=False, doc="current lag [s]; 0 = none")

    def c1(self, current: float) -> float:
        """C1 at ``current`` [N s m^-1]."""
        return self.c1_a + self.c1_b * current

    def c2(self, current: float) -> float:
        """C2 at ``current`` [N s m^-1]."""
        return self.c2_a + self.c2_b * current

    def alpha(self, current: float) -> float:
        """Bouc-Wen force coefficient alpha at ``current`` [N m^-1]."""
        return self.alpha_a + self.alpha_b * current

    def yield_force(self, current: float) -> float:
        """Saturated hysteretic force alpha * z_max, z_max = (A / (beta + gamma))^(1/n) [N]."""
        return self.alpha(current) * (self.a_bw / (self.beta + self.gamma)) ** (1.0 / self.n)


#: Standard gravity [m s^-2] (the states are deviations from the static equilibrium, so only the
#: physical limits, which act on the total forces, need it).
GRAVITY = 9.80665


def static_wheel_loads(vehicle: VehicleParams) -> tuple[float, float]:
    """Static tyre loads (front, rear) [N] of the car at rest on a level road:
    ``M g b / (a + b) + m_f g`` and ``M g a / (a + b) + m_r g``."""
    v = vehicle
    front = v.sprung_mass * GRAVITY * v.b / v.wheelbase + v.unsprung_mass_front * GRAVITY
    rear = v.sprung_mass * GRAVITY * v.a / v.wheelbase + v.unsprung_mass_rear * GRAVITY
    return front, rear


@dataclass(frozen=True)
class EndStopParams(_Validated):
    """Progressive elastomer end stops of each suspension (bump and rebound), an option outside the paper.

    A stop engages when the stroke s (positive in extension, 0 at the static equilibrium) passes
    its clearance: with the penetration d = -s - bump_clearance > 0 (bump, compression) or
    d = s - rebound_clearance > 0 (rebound) it pushes body and wheel apart (bump) or together
    (rebound) with ``F = k d + k3 d^3`` [N].  The defaults are assumed typical passenger-car
    values, not measured ones (no source in the paper): 80 mm of bump and 100 mm of rebound
    travel from the design position, a polyurethane jounce bumper of 50 kN/m initial stiffness
    stiffening to about 1.1 MN/m after 25 mm (k3 = 5.6e8 N/m^3: 10 kN at d = 25 mm), and a
    rebound stop of the same law.  The stops are elastic (no hysteresis).
    """

    bump_clearance: float = _spec(0.08, 0.0, doc="compression from static at which the bump stop engages [m]")
    bump_stiffness: float = _spec(50e3, 0.0, strict=False, doc="bump stop linear stiffness k [N m^-1]")
    bump_cubic: float = _spec(5.6e8, 0.0, strict=False, doc="bump stop cubic coefficient k3 [N m^-3]")
    rebound_clearance: float = _spec(0.10, 0.0, doc="extension from static at which the rebound stop engages [m]")
    rebound_stiffness: float = _spec(50e3, 0.0, strict=False, doc="rebound stop linear stiffness k [N m^-1]")
    rebound_cubic: float = _spec(5.6e8, 0.0, strict=False, doc="rebound stop cubic coefficient k3 [N m^-3]")

    def force(self, stroke: float) -> float:
        """The stops' force on the body [N] (positive upward; on the wheel the opposite) at a stroke [m]."""
        d = -stroke - self.bump_clearance
        if d > 0:
            return self.bump_stiffness * d + self.bump_cubic * d ** 3
        d = stroke - self.rebound_clearance
        if d > 0:
            return -(self.rebound_stiffness * d + self.rebound_cubic * d ** 3)
        return 0.0


def end_stop_params(value, name: str = "end_stops", error: type[ValueError] = ParameterError) -> EndStopParams | None:
    """The end stops an option asks for: None or False (off), True (the defaults), an
    :class:`EndStopParams`, or a mapping of its fields; anything else raises ``error`` naming ``name``."""
    if value is None or value is False:
        return None
    if value is True:
        return EndStopParams()
    if isinstance(value, EndStopParams):
        return value
    if isinstance(value, dict) or hasattr(value, "keys"):
        fields = {f.name for f in dataclasses.fields(EndStopParams)}
        bad = sorted(set(value) - fields)
        if bad:
            raise error(f"{name} has unknown fields {bad}; allowed: {sorted(fields)}")
        try:
            return EndStopParams(**value)
        except ParameterError as exc:
            raise error(f"{name}: {exc}") from None
    raise error(f"{name} must be None, False, True, an EndStopParams or a mapping of its fields, got {value!r}")


#: Speeds the package accepts [m s^-1]: the environments, the benchmark, simulation and
#: analysis; also the bounds of the speed observation.
SPEED_LIMITS = (1.0, 50.0)

# Defaults of the environments, the controllers and the evaluation: each is defined here only.
#: Time an action is held (the control period) [s]: the environments' step, 200 Hz.
CONTROL_PERIOD = 0.005
#: RK4 integration sub-step of the simulator [s] (10 per control period).
SUB_STEP = 0.0005
#: Farthest preview point ahead of the front wheel [m] (not printed in the paper).
PREVIEW_DISTANCE = 5.0
#: Number of preview points, evenly spaced up to :data:`PREVIEW_DISTANCE`.
PREVIEW_POINTS = 10
#: Force bound of the active model's actuators [N].
FORCE_MAX = 2000.0

# ISO 8608 displacement PSD G_d(n0) at n0 = 0.1 cycle/m, geometric mean of each class [m^3]:
# the classes offered, A (very good) to F (very poor); G_d(n0) grows by 4 from one to the next.
ISO8608_CLASSES = {c: 16e-6 * 4.0**k for k, c in enumerate("ABCDEF")}
ISO8608_N0 = 0.1  # reference spatial frequency [cycle m^-1]
# ISO 8608's two roughest classes, refused: this model (linear tyres that never leave the road,
# no bump stops) is not physical on them at any offered speed, 1-50 m/s.  Numbers from
# benchmarks/bench_integrator.py --sections classes.
_REFUSED_WHY = ("even at 1 m/s with the stiffest damper (1.5 A) the rear tyre's dynamic force exceeds "
                "the static wheel load {beyond} of the time (its rms is {ratio} times that load: the "
                "wheel would leave the ground, which the linear tyre model cannot) and the strokes reach "
                "{stroke} m, beyond any suspension's travel")
ISO8608_REFUSED = {
    "G": _REFUSED_WHY.format(beyond="half", ratio="1.5", stroke="0.34"),
    "H": _REFUSED_WHY.format(beyond="three quarters", ratio="3.1", stroke="0.70"),
}


@dataclass(frozen=True)
class RoadParams(_Validated):
    """Exponentially correlated random road, paper Eq. (1).

    In space the profile is a stationary Ornstein-Uhlenbeck process with
    ``E[h(x) h(x + d)] = variance * exp(-alpha_r |d|)``; at speed V its two-sided temporal
    PSD is Eq. (1), ``S_h(w) = variance/pi * alpha_r V / (w^2 + (alpha_r V)^2)``.
    """

    alpha_r: float = _spec(0.45, 0.0, doc="spatial correlation coefficient [rad m^-1]")
    variance: float = _spec(3e-4, 0.0, strict=False, doc="sigma^2, profile variance [m^2]")

    @classmethod
    def iso8608(cls, road_class: str, alpha_r: float = 0.45) -> RoadParams:
        """The road of an ISO 8608 class 'A' (very good) to 'F' (very poor).

        ISO 8608 gives the one-sided displacement PSD ``G_d(n) = G_d(n0) (n / n0)^-2``.  The
        OU road's one-sided PSD in cycles per metre is
        ``G(n) = 4 sigma^2 alpha_r / (alpha_r^2 + (2 pi n)^2)``; keeping ``alpha_r`` we choose
        ``sigma^2`` so that ``G(n0) = G_d(n0)`` (the class's geometric mean) at n0 = 0.1 cycle/m:
        ``sigma^2 = G_d(n0) (alpha_r^2 + (2 pi n0)^2) / (4 alpha_r)``.  Class D gives
        3.40e-4 m^2, bracketing the paper's 3e-4 m^2 (class D spans a factor 2 either way).

        Classes G and H are refused (:data:`ISO8608_REFUSED` says why).  On the rough offered
        classes the model is physical at low speeds only: the rms dynamic tyre force of the rear
        wheel reaches the static load at about 15-35 m/s on class D, 3-8 m/s on E and 2 m/s or
        less on F (0 A - 1.5 A); beyond it the wheels would leave the ground part of the time.
        """
        key = str(road_class).upper()
        if key in ISO8608_REFUSED:
            raise ParameterError(f"road_class {key!r} is refused: {ISO8608_REFUSED[key]}; "
                                 f"road_class must be one of {', '.join(ISO8608_CLASSES)}")
        if key not in ISO8608_CLASSES:
            raise ParameterError(f"road_class must be one of {', '.join(ISO8608_CLASSES)}, got {road_class!r}")
        alpha_r = check_real("alpha_r", alpha_r, 0.0, strict_low=True)
        g0 = ISO8608_CLASSES[key]
        var = g0 * (alpha_r**2 + (2.0 * math.pi * ISO8608_N0) ** 2) / (4.0 * alpha_r)
        return cls(alpha_r=alpha_r, variance=var)

    def pole_rate(self, speed: float) -> float:
        """alpha_r V, the rate of the road filter's pole in time, Eq. (2) [s^-1]."""
        return self.alpha_r * speed

    def white_noise_intensity(self, speed: float) -> float:
        """Q = 2 sigma^2 alpha_r V, intensity of w(t) in Eqs. (2)-(3) [m^2 s^-1]."""
        return 2.0 * self.variance * self.alpha_r * speed
