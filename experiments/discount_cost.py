"""What a discount costs: J of the LQ regulator designed for a discounted index, on the real one.

An agent with discount gamma per decision period dt optimises ``int e^(-beta t) z'z dt`` with
``beta = -ln(gamma) / dt``, not J of Eq. (26).  For the linear active car the optimum of each
index is an LQ regulator (:func:`halfcar_gym.control.hinf.design` with ``discount_rate``); this prints
the stationary J of the discounted design relative to the undiscounted one (full-state
feedback, no preview; Lyapunov method with the wheelbase delay): what the discount alone costs
a linear controller.  The LQ design takes the rear road input as independent of the front's, so
on the delayed road it is optimal only to about 0.01 %.
Usage: ``python experiments/discount_cost.py [--rates 0.25 0.5 1 2] [--json]``.
"""

from __future__ import annotations

import argparse
import json
import math

from halfcar_gym.control import hinf

SPEEDS = (5.0, 10.0, 15.0, 20.0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rates", type=float, nargs="+", default=[0.25, 0.5, 1.0, 2.0],
                    help="discount rates beta [1/s] (default 0.25 0.5 1 2; gamma 0.98 per 20 ms is 1.01)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)

    def J(speed, beta):
        c = hinf.design(speed, gamma=math.inf, with_filter=False, discount_rate=beta)
        return hinf.closed_loop_rms(c, 0.0, rear_preview=False, feedback="state").J

    out = {}
    for v in SPEEDS:
        base = J(v, 0.0)
        out[str(v)] = {"J_lq": base, **{f"beta_{b:g}_percent": 100 * (J(v, b) / base - 1) for b in args.rates}}
        if not args.json:
            print(f"{v:4.0f} m/s  J_LQ {base:.4f}  " + "  ".join(
                f"beta={b:g}/s: {out[str(v)][f'beta_{b:g}_percent']:+.2f} %" for b in args.rates))
    if args.json:
        print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
