"""Mean-square-equivalent MR damper currents (paper section 8, Figs. 7-8) and Eqs. (39)-(40).

For each speed the H-infinity closed loop of :mod:`halfcar_gym.control.hinf` gives the mean square of
the *combined* force at each corner, the actuator force plus the passive damper's force on
the body, ``CF_f = u_f - C_f (dy_c + a dtheta - dy_f)`` (the physical sign of the damper force,
as corrected in the project notes; the printed "+ C_f (...)" has the sign of the deflection
rate).  The equivalent currents are those at which the equivalent-linearized MR dampers of
the semi-active car (:func:`halfcar_gym.analysis.linearization.equivalent_linearization`) produce the
same mean-square force, front and rear, ``E[U_MR^2] = E[CF^2]``.  The two conditions are
coupled through the car; they are solved by alternating one-dimensional root searches
(Brent) on each current.  A target outside what the damper can produce, [E[U^2] at 0 A,
E[U^2] at I_max], gives the nearest bound, flagged as clipped.

"Without preview" is the paper's P_D = 0 (section 8); by default the rear's wheelbase preview
remains (Eq. 42 with tp = 0), ``rear_preview=False`` removes it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

from scipy.optimize import brentq

from halfcar_gym.analysis.linearization import LinearizationResult, equivalent_linearization
from halfcar_gym.control import hinf
from halfcar_gym.physics.params import MRDamperParams, RoadParams, VehicleParams, check_real

__all__ = ["EquivalentCurrents", "ForceConstraint", "equivalent_currents", "equivalent_current_sweep",
           "force_constraints", "MATCHED_FORCES", "MATCHED_SHARES"]

#: Which H-infinity force the currents match: the combined force CF of Eqs. (39)-(40) or u alone.
MATCHED_FORCES = ("combined", "actuator")
#: the part of the H-infinity force's mean square the MR force matches: all of it, or the road-driven
#: share only (without the filter's measurement-noise share; :class:`hinf.ClosedLoopRMS`)
MATCHED_SHARES = ("all", "road")


@dataclass(frozen=True)
class EquivalentCurrents:
    """Mean-square-equivalent currents at one speed (SI units, currents in A).

    target_rms: rms combined H-infinity force (front, rear) [N]; achieved_rms: rms MR damper
    force at the returned currents [N]; clipped: the target lay outside the damper's range
    at that corner; clip_side: "low" (below the 0 A force), "high" (above the I_max force)
    or "" per corner.
    """

    speed: float
    preview_distance: float
    rear_preview: bool
    current_front: float
    current_rear: float
    target_rms: tuple[float, float]
    achieved_rms: tuple[float, float]
    clipped: tuple[bool, bool]
    clip_side: tuple[str, str]
    hinf: hinf.ClosedLoopRMS = field(repr=False)
    linearization: LinearizationResult = field(repr=False)

    @property
    def currents(self) -> tuple[float, float]:
        """(front, rear) [A]."""
        return self.current_front, self.current_rear


@dataclass(frozen=True)
class ForceConstraint:
    """Eqs. (39)-(40) at one speed: E[U_MR,0A^2] <= E[CF^2] <= E[U_MR,Imax^2] per corner [N^2]."""

    speed: float
    preview_distance: float
    combined_ms: tuple[float, float]
    mr_low_ms: tuple[float, float]
    mr_high_ms: tuple[float, float]

    @property
    def satisfied(self) -> tuple[bool, bool]:
        """(front, rear) inside the damper's range."""
        return tuple(lo <= c <= hi for c, lo, hi in zip(self.combined_ms, self.mr_low_ms, self.mr_high_ms))

    @property
    def violation(self) -> tuple[float, float]:
        """Relative distance outside the range per corner (0 inside), for penalties."""
        out = []
        for c, lo, hi in zip(self.combined_ms, self.mr_low_ms, self.mr_high_ms):
            out.append(max(0.0, (lo - c) / lo, (c - hi) / hi))
        return tuple(out)


def _mr_rms(speed, i_f, i_r, kw, cache):
    key = (round(i_f, 12), round(i_r, 12))
    if key not in cache:
        cache[key] = equivalent_linearization(speed, i_f, i_r, **kw)
    r = cache[key]
    return r.rms["force_front"], r.rms["force_rear"], r


def force_constraints(speed: float, preview_distance: float = 0.0, *, controller=None,
                      rear_preview: bool = True, feedback: str = "filter",
                      measurement_noise: bool = True, vehicle: VehicleParams | None = None,
                      damper_front: MRDamperParams | None = None,
                      damper_rear: MRDamperParams | None = None,
                      road: RoadParams | None = None, weights=None) -> ForceConstraint:
    """Check Eqs. (39)-(40) for the H-infinity design (``controller`` or the paper's at ``speed``)."""
    ctrl = controller or hinf.design(speed, weights=weights, vehicle=vehicle, road=road)
    cl = hinf.closed_loop_rms(ctrl, preview_distance, rear_preview=rear_preview, feedback=feedback,
                              measurement_noise=measurement_noise)
    df = damper_front or MRDamperParams()
    dr = damper_rear or MRDamperParams()
    kw = dict(vehicle=vehicle, damper_front=df, damper_rear=dr, road=road)
    lo = equivalent_linearization(ctrl.speed, 0.0, 0.0, **kw)
    hi = equivalent_linearization(ctrl.speed, df.current_max, dr.current_max, **kw)
    return ForceConstraint(
        speed=ctrl.speed, preview_distance=cl.preview_distance,
        combined_ms=(cl.rms["combined_front"] ** 2, cl.rms["combined_rear"] ** 2),
        mr_low_ms=(lo.rms["force_front"] ** 2, lo.rms["force_rear"] ** 2),
        mr_high_ms=(hi.rms["force_front"] ** 2, hi.rms["force_rear"] ** 2))


def equivalent_currents(speed: float, preview_distance: float = 0.0, *, rear_preview: bool = True,
                        feedback: str = "filter", measurement_noise: bool = True, controller=None,
                        vehicle: VehicleParams | None = None,
                        damper_front: MRDamperParams | None = None,
                        damper_rear: MRDamperParams | None = None, road: RoadParams | None = None,
                        weights=None, xtol: float = 1e-6, max_sweeps: int = 30,
                        closed_loop: hinf.ClosedLoopRMS | None = None,
                        matched_force: str = "combined", matched_share: str = "all") -> EquivalentCurrents:
    """Front and rear currents [A] with ``E[U_MR^2] = E[CF_Hinf^2]`` at speed V [m s^-1].

    preview_distance: P_D [m] of the H-infinity design (0: "without preview"); feedback,
    measurement_noise: as in :func:`halfcar_gym.control.hinf.closed_loop_rms`; controller: a ready
    :class:`halfcar_gym.control.hinf.HinfController` (default: the paper's design at ``speed``);
    closed_loop: its ready closed-loop rms (then the preceding loop settings are not used);
    matched_force: "combined" (the paper's CF) or "actuator" (the H-infinity force u alone);
    matched_share: "all" of its mean square, or the "road"-driven share only (the measurement
    noise of the H-infinity filter drives the rest).
    """
    speed = check_real("speed", speed, 0.0, 1000.0, strict_low=True)
    xtol = check_real("xtol", xtol, 0.0, strict_low=True)
    if matched_force not in MATCHED_FORCES:
        raise ValueError(f"matched_force must be one of {MATCHED_FORCES}, got {matched_force!r}")
    if matched_share not in MATCHED_SHARES:
        raise ValueError(f"matched_share must be one of {MATCHED_SHARES}, got {matched_share!r}")
    cl = closed_loop
    if cl is None:
        ctrl = controller or hinf.design(speed, weights=weights, vehicle=vehicle, road=road)
        cl = hinf.closed_loop_rms(ctrl, preview_distance, rear_preview=rear_preview, feedback=feedback,
                                  measurement_noise=measurement_noise)
    prefix = "combined_" if matched_force == "combined" else "force_"
    if matched_share == "all":
        target = (cl.rms[prefix + "front"], cl.rms[prefix + "rear"])
    else:
        target = tuple(math.sqrt(max(float(cl.mean_square_road[hinf.OUTPUT_NAMES.index(prefix + k)]), 0.0))
                       for k in ("front", "rear"))
    df = damper_front or MRDamperParams()
    dr = damper_rear or MRDamperParams()
    imax = (df.current_max, dr.current_max)
    kw = dict(vehicle=vehicle, damper_front=df, damper_rear=dr, road=road)
    cache: dict = {}
    cur = [0.5 * imax[0], 0.5 * imax[1]]
    side = ["", ""]
    for _ in range(int(max_sweeps)):
        old = list(cur)
        for c in range(2):
            def gap(i, c=c):
                pair = (i, cur[1]) if c == 0 else (cur[0], i)
                return _mr_rms(cl.speed, *pair, kw, cache)[c] - target[c]
            g0, g1 = gap(0.0), gap(imax[c])
            if g0 >= 0:
                cur[c], side[c] = 0.0, "low"
            elif g1 <= 0:
                cur[c], side[c] = imax[c], "high"
            else:
                cur[c], side[c] = brentq(gap, 0.0, imax[c], xtol=0.1 * xtol), ""
        if max(abs(a - b) for a, b in zip(cur, old)) < xtol:
            break
    else:
        raise RuntimeError(f"equivalent currents did not settle at V = {speed} m/s")
    f, r, lin = _mr_rms(cl.speed, cur[0], cur[1], kw, cache)
    return EquivalentCurrents(speed=cl.speed, preview_distance=cl.preview_distance,
                              rear_preview=bool(rear_preview), current_front=float(cur[0]),
                              current_rear=float(cur[1]), target_rms=target, achieved_rms=(f, r),
                              clipped=(side[0] != "", side[1] != ""), clip_side=(side[0], side[1]),
                              hinf=cl, linearization=lin)


def equivalent_current_sweep(speeds: Iterable[float], preview_distance: float = 0.0,
                             **kwargs) -> list[EquivalentCurrents]:
    """:func:`equivalent_currents` at each speed [m s^-1] (keyword arguments passed on)."""
    out = []
    for v in speeds:
        if not math.isfinite(float(v)):
            raise ValueError(f"speeds must be finite, got {v!r}")
        out.append(equivalent_currents(float(v), preview_distance, **kwargs))
    return out
