"""``halfcar-gym simulate``: Monte-Carlo rms of the nonlinear semi-active car at constant currents."""

from __future__ import annotations

import math

from halfcar_gym.physics.metrics import COMFORT_METRIC_NAMES, COMFORT_METRIC_UNITS, METRIC_NAMES, METRIC_UNITS

from . import _args


def register(sub) -> None:
    p = sub.add_parser("simulate", help="Monte-Carlo rms responses at constant damper currents",
                       description="Simulate independent random roads with the nonlinear MR half car "
                                   "and print the stationary rms of each response with a 95 % "
                                   "confidence interval (SI units), with the ISO 2631-1 Wk / We weighted "
                                   "heave and pitch accelerations (not part of J).  Roads whose solution blows up "
                                   "are counted and left out of the statistics.  With --env, the quarter "
                                   "or the full car (a road that blows up is an error there).")
    p.add_argument("--speed", type=float, default=10.0, help="vehicle speed [m/s] (default 10)")
    p.add_argument("--current-front", type=float, default=0.0, help="front damper current [A] (default 0)")
    p.add_argument("--current-rear", type=float, default=0.0, help="rear damper current [A] (default 0)")
    p.add_argument("--duration", type=float, default=100.0,
                   help="recorded time per realisation after the transient [s] (default 100)")
    p.add_argument("--transient", type=float, default=30.0,
                   help="discarded start-up time [s] (default 30)")
    p.add_argument("--realizations", type=_args.whole, default=20,
                   help="independent roads, >= 2 for the intervals (default 20)")
    p.add_argument("--seed", type=_args.whole, default=0, help="seed of the road realisations (default 0)")
    p.add_argument("--road-source", choices=("ou", "cosine"), default="ou",
                   help="road generator: exact AR(1) of Eq. (1) or the sum of cosines of Eq. (43) (default ou)")
    _args.add_vehicle_options(p)
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p.set_defaults(func=run)


def run(args) -> int:
    from halfcar_gym.analysis.montecarlo import simulate_rms

    _args.check(args, speed=_args.speed, current_front=_args.current, current_rear=_args.current,
                duration=_args.real(0.0, unit="s", strict_low=True), transient=_args.real(0.0, unit="s"),
                realizations=_args.integer(2), seed=_args.seed)
    _args.roads_in_memory(args.realizations, [args.speed])
    family = _args.family_vehicle(args)
    if family is not None:
        return _family(args, *family)
    res = simulate_rms(args.speed, args.current_front, args.current_rear, duration=args.duration,
                       transient=args.transient, realizations=args.realizations, seed=args.seed,
                       road_source=args.road_source, progress=not args.json, comfort=True)
    if args.json:
        print(_args.dumps({
            "speed": res.speed, "current_front": res.current_front, "current_rear": res.current_rear,
            "duration": res.duration, "transient": res.transient, "realizations": res.realizations,
            "seed": args.seed, "road_source": args.road_source, "rms": res.rms, "ci95": res.ci95, "J": res.J,
            "diverged": res.diverged,
        }))
        return 0
    mark = "*" if res.diverged else ""
    print(f"Nonlinear MR half car, V = {res.speed:g} m/s, currents {res.current_front:g} / "
          f"{res.current_rear:g} A, {res.realizations + res.diverged} roads x {res.duration:g} s, "
          f"{res.diverged} diverged{mark}")
    print(f"{'metric':<14}{'rms':>12}{'95% CI':>12}  unit")
    units = {**METRIC_UNITS, **COMFORT_METRIC_UNITS}
    for k in METRIC_NAMES + COMFORT_METRIC_NAMES:
        ci = f"{res.ci95[k]:.2g}" if math.isfinite(res.ci95[k]) else "-"
        print(f"{k:<14}{res.rms[k]:>12.5g}{mark:1}{ci:>11}  {units[k]}")
    print(f"{'J (Eq. 26)':<14}{res.J:>12.5g}{mark}")
    if res.diverged:
        print(f"* {res.diverged} of {res.realizations + res.diverged} roads diverged and are left out: "
              f"the statistics are over the {res.realizations} that ran to the end (biased towards the milder roads)")
    return 0


def _family(args, vehicle, tracks) -> int:
    """``simulate --env`` for the quarter or the full car (:func:`halfcar_gym.analysis.family.monte_carlo`)."""
    from halfcar_gym.analysis.family import monte_carlo

    if args.road_source != "ou":
        raise ValueError("--road-source applies to --env HalfCarMR-v0 only")
    currents = _args.corner_currents(vehicle, args.current_front, args.current_rear)
    res = monte_carlo(vehicle, args.speed, currents, tracks=tracks, realizations=args.realizations,
                      duration=args.duration, transient=args.transient, seed=args.seed)
    if args.json:
        print(_args.dumps({"env": args.env, "tracks": tracks, "speed": args.speed, "currents": currents,
                           "duration": args.duration, "transient": args.transient, "realizations": res.realizations,
                           "seed": args.seed, "rms": res.rms, "ci95": res.ci95}))
        return 0
    where = "one track" if vehicle.tracks == 1 else f"{tracks} tracks"
    print(f"Nonlinear {vehicle.name}, {where}, V = {args.speed:g} m/s, currents "
          f"{', '.join(f'{c:g}' for c in currents)} A, {res.realizations} roads x {args.duration:g} s")
    print(f"{'metric':<20}{'rms':>12}{'95% CI':>12}")
    for k, v in res.rms.items():
        print(f"{k:<20}{v:>12.5g}{res.ci95[k]:>12.2g}")
    return 0
