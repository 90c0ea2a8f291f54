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
                                   "accelerations, not part of J (SI units).")
    _args.add_list(p, "--speeds", "--speed", dest="speeds", default=[10.0], metavar="V",
                   help="distinct vehicle speeds [m/s], comma-separated or the flag repeated (default 10)")
    p.add_argument("--current-front", type=float, default=0.0, help="front damper current [A] (default 0)")
    p.add_argument("--current-rear", type=float, default=0.0, help="rear damper current [A] (default 0)")
    p.add_argument("--json", action="store_true",
                   help="print a JSON list, one object per speed: speed, rms, J, iterations")
    p.set_defaults(func=run)


def run(args) -> int:
    from halfcar_gym.analysis.linearization import linearization_sweep

    _args.check(args, speeds=_args.speed, current_front=_args.current, current_rear=_args.current)
    _args.distinct_speeds("--speeds", args.speeds)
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
