"""``halfcar-gym analyze``: stationary rms of the MR half car by equivalent linearization."""

from __future__ import annotations

from halfcar_gym.physics.metrics import COMFORT_METRIC_NAMES, COMFORT_METRIC_UNITS, METRIC_NAMES, METRIC_UNITS

from . import _args


def register(sub) -> None:
    p = sub.add_parser("analyze", help="equivalent-linearization rms responses at constant currents",
                       description="Stationary rms of every response of the semi-active half car on "
                                   "the random road, by equivalent linearization of the MR dampers "
                                   "(paper section 4, Eqs. 14-20) with the exact covariance of the "
                                   "delayed rear input; J is Eq. (26) with the paper's weights; "
                                   "heave_acc_wk and pitch_acc_we are the ISO 2631-1 Wk / We weighted "
                                   "accelerations, not part of J (SI units).  With --env, the quarter "
                                   "or the full car (both tracks' correlation included; ISO 2631-1 rows: Wk heave, We "
                                   "pitch and roll, and the seat-surface total with k = 0.40 / 0.63 m/rad).")
    _args.add_list(p, "--speeds", "--speed", dest="speeds", default=[10.0], metavar="V",
                   help="distinct vehicle speeds [m/s], comma-separated or the flag repeated (default 10)")
    p.add_argument("--current-front", type=float, default=0.0, help="front damper current [A] (default 0)")
    p.add_argument("--current-rear", type=float, default=0.0, help="rear damper current [A] (default 0)")
    _args.add_vehicle_options(p)
    p.add_argument("--json", action="store_true",
                   help="print a JSON list, one object per speed: speed, rms, J, iterations")
    p.set_defaults(func=run)


def run(args) -> int:
    from halfcar_gym.analysis.linearization import linearization_sweep

    _args.check(args, speeds=_args.speed, current_front=_args.current, current_rear=_args.current)
    _args.distinct_speeds("--speeds", args.speeds)
    family = _args.family_vehicle(args)
    if family is not None:
        return _family(args, *family)
    results = linearization_sweep(args.speeds, args.current_front, args.current_rear)
    if args.json:
        print(_args.dumps([{"speed": r.speed, "rms": r.rms, "J": r.J, "iterations": r.iterations}
                          for r in results]))
        return 0
    print(f"Equivalent-linear MR half car, currents {args.current_front:g} / {args.current_rear:g} A")
    head = f"{'metric':<14}{'unit':<9}" + "".join(f"{f'V={r.speed:g} m/s':>14}" for r in results)
    print(head)
    units = {**METRIC_UNITS, **COMFORT_METRIC_UNITS}
    for k in METRIC_NAMES + COMFORT_METRIC_NAMES:
        print(f"{k:<14}{units[k]:<9}" + "".join(f"{r.rms[k]:>14.5g}" for r in results))
    print(f"{'J (Eq. 26)':<14}{'':<9}" + "".join(f"{r.J:>14.5g}" for r in results))
    print(f"{'iterations':<14}{'':<9}" + "".join(f"{r.iterations:>14d}" for r in results))
    if not all(r.converged for r in results):
        print("warning: the linearization did not converge at some speed (see above)")
    return 0


def _family(args, vehicle, tracks) -> int:
    """``analyze --env`` for the quarter or the full car (:mod:`halfcar_gym.analysis.family`)."""
    from halfcar_gym.analysis.family import comfort_rms, equivalent_linearization

    currents = _args.corner_currents(vehicle, args.current_front, args.current_rear)
    results = [equivalent_linearization(vehicle, v, currents, tracks=tracks) for v in args.speeds]
    comfort = [comfort_rms(r) for r in results]
    if args.json:
        print(_args.dumps([{"env": args.env, "tracks": tracks, "speed": v, "currents": currents, "rms": r.rms,
                            "comfort": c, "J": r.J, "iterations": r.iterations}
                           for v, r, c in zip(args.speeds, results, comfort)]))
        return 0
    where = "one track" if vehicle.tracks == 1 else f"{tracks} tracks"
    print(f"Equivalent-linear {vehicle.name}, {where}, currents {', '.join(f'{c:g}' for c in currents)} A")
    print(f"{'metric':<20}" + "".join(f"{f'V={v:g} m/s':>14}" for v in args.speeds))
    for k in results[0].rms:
        print(f"{k:<20}" + "".join(f"{r.rms[k]:>14.5g}" for r in results))
    print(f"{'J (Eq. 26)':<20}" + "".join(f"{r.J:>14.5g}" for r in results))
    for k in comfort[0]:
        print(f"{k:<20}" + "".join(f"{c[k]:>14.5g}" for c in comfort))
    if not all(r.converged for r in results):
        print("warning: the linearization did not converge at some speed")
    return 0
