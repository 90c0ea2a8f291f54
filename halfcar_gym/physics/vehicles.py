"""The vehicle family: a rigid body on suspension corners (quarter car, half car, full car).

A vehicle is a sprung body with one, two or three degrees of freedom (heave y_c; pitch theta;
roll phi) standing on corners.  A :class:`Corner` is one wheel with its suspension, defined once
for every vehicle: its position on the body, the unsprung mass, the suspension spring, the
tyre, the MR damper (semi-active model) or passive damper plus actuator (active model), and an
optional anti-roll bar to a partner corner.  The body point above corner j moves by
``y_c + x_j theta + y_j phi`` (x_j forward, y_j to the left of the centre of gravity, metres),
so that the half car's Eqs. (4)-(7) are the two-corner case with x = a, -b, and the quarter car
the one-corner case without pitch:

* body: ``M y_c'' = sum_j s_j``, ``I_theta theta'' = sum_j x_j s_j``, ``I_phi phi'' = sum_j y_j s_j``;
* wheel j: ``m_j y_j'' = F_tyre,j - s_j``, with the suspension force on the body
  ``s_j = -K_j e_j + U_j`` at the stroke ``e_j = y_c + x_j theta + y_j phi - y_j`` (U_j the MR
  damper's force of Eqs. 8-13, or ``-C_j e_j' + u_j`` in the active model), plus the anti-roll
  bar's ``-K_arb (e_j - e_partner)``.

:func:`quarter_car`, :func:`half_car` and :func:`full_car` build the three standard vehicles from
the paper's half car (:class:`~halfcar_gym.physics.params.VehicleParams`); the compiled
:mod:`halfcar_gym.physics.vehicle_kernel` integrates any of them (its :func:`~halfcar_gym.physics.vehicle_kernel.pack`
writes one as the kernel's parameter vector).  Each wheel rolls on a track
(one for the quarter and half car, left and right for the full car) and meets its road a delay
``(x_front - x_j) / V`` after the front axle.  SI units throughout.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from halfcar_gym.physics.params import (
    GRAVITY,
    MRDamperParams,
    ParameterError,
    VehicleParams,
    check_real,
)

__all__ = ["Corner", "Vehicle", "quarter_car", "half_car", "full_car", "stiffness_matrix",
           "static_state", "static_loads", "lags", "TRACK_WIDTH", "ROLL_INERTIA", "BODY_DOFS"]

#: the body's degrees of freedom by count: heave; heave and pitch; heave, pitch and roll
BODY_DOFS = {1: ("heave",), 2: ("heave", "pitch"), 3: ("heave", "pitch", "roll")}
#: Track width of the full car [m] (an assumption outside the paper: a mid-size car's 1.5 m).
TRACK_WIDTH = 1.5
#: Roll inertia of the full car [kg m^2] (outside the paper): the body of twice the half car's
#: 1200 kg with a roll radius of gyration of 0.55 m, 2400 x 0.55^2.
ROLL_INERTIA = 726.0


@dataclass(frozen=True)
class Corner:
    """One wheel and its suspension, at (x, y) [m] from the body's centre of gravity.

    ``x`` forward, ``y`` to the left.  ``track``: the road track the wheel rolls on (0 left or
    only, 1 right).  ``anti_roll`` [N/m] couples the corner's stroke to corner ``partner``'s
    (an anti-roll bar, as a spring on the strokes' difference; 0 and -1: none).
    """

    x: float
    y: float
    unsprung_mass: float
    spring: float
    damping: float
    tire: float
    damper: MRDamperParams = field(default_factory=MRDamperParams)
    track: int = 0
    anti_roll: float = 0.0
    partner: int = -1
    axle: str = ""              # "front" or "rear": whose weights of Eq. (26) score the corner

    def __post_init__(self) -> None:
        for name, low, strict in (("unsprung_mass", 0.0, True), ("spring", 0.0, False), ("damping", 0.0, False),
                                  ("tire", 0.0, True), ("anti_roll", 0.0, False)):
            check_real(f"Corner.{name}", getattr(self, name), low, strict_low=strict)
        check_real("Corner.x", self.x, -10.0, 10.0, unit="m")
        check_real("Corner.y", self.y, -5.0, 5.0, unit="m")
        if self.track not in (0, 1):
            raise ParameterError(f"Corner.track must be 0 (left or only track) or 1 (right), got {self.track!r}")
        if self.axle not in ("", "front", "rear"):
            raise ParameterError(f"Corner.axle must be 'front', 'rear' or '' (by its x), got {self.axle!r}")
        if (self.anti_roll > 0) != (self.partner >= 0):
            raise ParameterError("Corner.anti_roll > 0 needs a partner corner, and a partner needs anti_roll > 0")


@dataclass(frozen=True)
class Vehicle:
    """A body of ``body_dofs`` degrees of freedom (:data:`BODY_DOFS`) on ``corners``.

    ``sprung_mass`` M [kg]; ``pitch_inertia`` I_theta and ``roll_inertia`` I_phi [kg m^2] are read
    only where the body has that degree of freedom.
    """

    name: str
    body_dofs: int
    sprung_mass: float
    corners: tuple[Corner, ...]
    pitch_inertia: float = 0.0
    roll_inertia: float = 0.0

    def __post_init__(self) -> None:
        if self.body_dofs not in BODY_DOFS:
            raise ParameterError(f"Vehicle.body_dofs must be one of {sorted(BODY_DOFS)}, got {self.body_dofs!r}")
        check_real("Vehicle.sprung_mass", self.sprung_mass, 0.0, strict_low=True, unit="kg")
        if self.body_dofs >= 2:
            check_real("Vehicle.pitch_inertia", self.pitch_inertia, 0.0, strict_low=True, unit="kg m^2")
        if self.body_dofs == 3:
            check_real("Vehicle.roll_inertia", self.roll_inertia, 0.0, strict_low=True, unit="kg m^2")
        if not 1 <= len(self.corners) <= 4:
            raise ParameterError(f"Vehicle.corners must hold 1 to 4 corners, got {len(self.corners)}")
        for j, c in enumerate(self.corners):
            if c.partner >= len(self.corners) or c.partner == j:
                raise ParameterError(f"Vehicle.corners[{j}].partner must be -1 or another corner's index, "
                                     f"got {c.partner}")
            if c.partner >= 0:
                q = self.corners[c.partner]
                if q.partner != j or q.anti_roll != c.anti_roll:
                    raise ParameterError(f"Vehicle.corners[{j}] and [{c.partner}]: an anti-roll bar pairs two "
                                         "corners that name each other, with the same stiffness")
            if self.body_dofs < 3 and c.y != 0.0:
                raise ParameterError(f"Vehicle.corners[{j}].y must be 0 on a body without roll, got {c.y}")
            if self.body_dofs < 2 and c.x != 0.0:
                raise ParameterError(f"Vehicle.corners[{j}].x must be 0 on a body without pitch, got {c.x}")
        used = {c.track for c in self.corners}
        if used != set(range(len(used))):
            raise ParameterError(f"Vehicle.corners: the tracks used must be 0 (and 1), got {sorted(used)}")
        if len({float(d) for d in self.delays}) > 2:
            raise ParameterError("Vehicle.corners: at most two axle positions (the analysis's delayed "
                                 "Lyapunov equation has one delay)")

    @property
    def n_states(self) -> int:
        """Length of the state vector: the body's positions and rates, each wheel's, each damper's (y1, z)."""
        return 2 * self.body_dofs + 4 * len(self.corners)

    @property
    def delays(self) -> np.ndarray:
        """Distance of each wheel behind the foremost axle [m]: it meets the road that much later."""
        xs = np.array([c.x for c in self.corners])
        return xs.max() - xs

    @property
    def tracks(self) -> int:
        """Number of road tracks the wheels roll on."""
        return 1 + max(c.track for c in self.corners)


def _corner(vehicle: VehicleParams, side: str, d: MRDamperParams, **kw) -> Corner:
    """The half car's ``side`` ("front" / "rear") corner at its axle's position."""
    x = vehicle.a if side == "front" else -vehicle.b
    return Corner(x=x, y=0.0, unsprung_mass=getattr(vehicle, f"unsprung_mass_{side}"),
                  spring=getattr(vehicle, f"spring_{side}"), damping=getattr(vehicle, f"damping_{side}"),
                  tire=getattr(vehicle, f"tire_{side}"), damper=d, axle=side, **kw)


def quarter_car(vehicle: VehicleParams | None = None, side: str = "front", damper_params: MRDamperParams | None = None,
                sprung_mass: float | None = None) -> Vehicle:
    """The quarter car of the half car's ``side`` corner: heave only, one wheel.

    ``sprung_mass`` [kg] defaults to the body's static share on that axle, M b / (a + b) at the
    front and M a / (a + b) at the rear (the half car of pitch inertia M a b splits exactly into
    these two quarter cars).
    """
    v = vehicle or VehicleParams()
    if side not in ("front", "rear"):
        raise ParameterError(f"side must be 'front' or 'rear', got {side!r}")
    share = (v.b if side == "front" else v.a) / v.wheelbase
    c = _corner(v, side, damper_params or MRDamperParams())
    return Vehicle(name="quarter car", body_dofs=1, sprung_mass=v.sprung_mass * share if sprung_mass is None
                   else sprung_mass, corners=(Corner(**{**c.__dict__, "x": 0.0}),))


def half_car(vehicle: VehicleParams | None = None, damper_front: MRDamperParams | None = None,
             damper_rear: MRDamperParams | None = None) -> Vehicle:
    """The paper's half car (heave and pitch, front and rear corner): Eqs. (4)-(13)."""
    v = vehicle or VehicleParams()
    return Vehicle(name="half car", body_dofs=2, sprung_mass=v.sprung_mass, pitch_inertia=v.pitch_inertia,
                   corners=(_corner(v, "front", damper_front or MRDamperParams()),
                            _corner(v, "rear", damper_rear or MRDamperParams())))


def full_car(vehicle: VehicleParams | None = None, damper_front: MRDamperParams | None = None,
             damper_rear: MRDamperParams | None = None, *, track_width: float = TRACK_WIDTH,
             roll_inertia: float = ROLL_INERTIA, anti_roll_front: float = 0.0,
             anti_roll_rear: float = 0.0) -> Vehicle:
    """The full car (heave, pitch, roll; four corners) of two half cars side by side.

    Each corner is the half car's corner of its axle, so the body has twice the half car's mass
    and pitch inertia; ``track_width`` [m] and ``roll_inertia`` [kg m^2] (:data:`TRACK_WIDTH`,
    :data:`ROLL_INERTIA`) are outside the paper.  Corners: front left, front right, rear left,
    rear right; the left wheels roll on track 0, the right ones on track 1.
    ``anti_roll_front`` / ``_rear`` [N/m]: anti-roll bars, as springs on the difference of the
    axle's left and right strokes (0: none); a bar K adds K w^2 (w the track width) to the roll
    stiffness.
    """
    v = vehicle or VehicleParams()
    w = check_real("track_width", track_width, 0.0, 5.0, strict_low=True, unit="m")
    df, dr = damper_front or MRDamperParams(), damper_rear or MRDamperParams()
    corners = []
    for side, d, arb, first in (("front", df, anti_roll_front, 0), ("rear", dr, anti_roll_rear, 2)):
        arb = check_real(f"anti_roll_{side}", arb, 0.0, unit="N/m")
        for k, (y, track) in enumerate(((0.5 * w, 0), (-0.5 * w, 1))):
            corners.append(Corner(**{**_corner(v, side, d).__dict__, "y": y, "track": track, "anti_roll": arb,
                                     "partner": first + 1 - k if arb > 0 else -1}))
    return Vehicle(name="full car", body_dofs=3, sprung_mass=2.0 * v.sprung_mass,
                   pitch_inertia=2.0 * v.pitch_inertia, roll_inertia=roll_inertia, corners=tuple(corners))


# ---------------------------------------------------------------- statics
def _stroke_rows(veh: Vehicle) -> np.ndarray:
    """(C, D) the strokes as linear maps of the positions (body DOFs, then the wheels)."""
    nb, nc = veh.body_dofs, len(veh.corners)
    t = np.zeros((nc, nb + nc))
    for j, c in enumerate(veh.corners):
        t[j, : nb] = (1.0, c.x, c.y)[:nb]
        t[j, nb + j] = -1.0
    return t


def stiffness_matrix(veh: Vehicle, semi_active: bool = True) -> np.ndarray:
    """(D, D) stiffness of the positions (body DOFs, then the wheels) [SI]: springs (with the MR
    dampers' K2 in the semi-active model), anti-roll bars and tyres."""
    t = _stroke_rows(veh)
    nb = veh.body_dofs
    k = np.zeros((t.shape[1], t.shape[1]))
    for j, c in enumerate(veh.corners):
        k += (c.spring + (c.damper.k2 if semi_active else 0.0)) * np.outer(t[j], t[j])
        if c.partner > j:
            d = t[j] - t[c.partner]
            k += c.anti_roll * np.outer(d, d)
        k[nb + j, nb + j] += c.tire
    return k


def static_state(veh: Vehicle, heights, semi_active: bool = True) -> np.ndarray:
    """The state (``veh.n_states``) at rest on road heights ``heights`` [m] under the wheels, as a
    deviation from the level-road equilibrium: positions solved from the stiffness, rates and
    damper states z zero, the dampers' internal nodes at their wheels."""
    nb, nc = veh.body_dofs, len(veh.corners)
    f = np.zeros(nb + nc)
    f[nb:] = [c.tire * h for c, h in zip(veh.corners, heights)]
    q = np.linalg.solve(stiffness_matrix(veh, semi_active), f)
    x = np.zeros(veh.n_states)
    x[0: 2 * nb: 2] = q[:nb]
    x[2 * nb: 2 * nb + 2 * nc: 2] = q[nb:]
    x[2 * nb + 2 * nc:: 2] = q[nb:]
    return x


def static_loads(veh: Vehicle) -> np.ndarray:
    """Static tyre loads [N] of the vehicle at rest on a level road under gravity: the tyres'
    compression under the weights (lever rule where the corners determine it; for a statically
    indeterminate car, the split of the springs without the dampers' K2)."""
    nb, nc = veh.body_dofs, len(veh.corners)
    g = np.zeros(nb + nc)
    g[0] = -veh.sprung_mass * GRAVITY
    g[nb:] = [-c.unsprung_mass * GRAVITY for c in veh.corners]
    q = np.linalg.solve(stiffness_matrix(veh, semi_active=False), g)
    return np.array([-c.tire * q[nb + j] for j, c in enumerate(veh.corners)])


def lags(veh: Vehicle, speed: float, dt: float) -> np.ndarray:
    """Each wheel's delay behind the foremost axle in road grid units (spacing ``speed * dt``)."""
    v = check_real("speed", speed, 0.0, 1000.0, strict_low=True, unit="m/s")
    return veh.delays / (v * dt)

