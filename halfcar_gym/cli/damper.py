"""``halfcar-gym damper``: the MR damper's hysteresis loops of the paper's Fig. 3 as PNG and CSV."""

from __future__ import annotations

import json
from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser("damper", help="MR damper hysteresis loops (paper Fig. 3) as PNG and CSV",
                       description="Drive the modified Bouc-Wen MR damper alone with a sinusoidal "
                                   "stroke (paper: +-15 mm at 1.67 Hz, six cycles, 0 / 0.5 / 1.0 / "
                                   "1.5 A) and write fig3_damper.png (force vs time, displacement, "
                                   "velocity) and fig3_damper.csv (SI units).")
    p.add_argument("--out", type=Path, default=Path("."), help="output directory (default: current)")
    p.add_argument("--amplitude", type=float, default=0.015, help="stroke amplitude [m] (default 0.015)")
    p.add_argument("--frequency", type=float, default=1.67, help="stroke frequency [Hz] (default 1.67)")
    p.add_argument("--cycles", type=int, default=6, help="recorded cycles (default 6)")
    p.add_argument("--currents", type=float, nargs="+", default=[0.0, 0.5, 1.0, 1.5],
                   help="coil currents [A] (default 0 0.5 1.0 1.5)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..damper import hysteresis_loops, plot_loops, write_csv

    res = hysteresis_loops(amplitude=args.amplitude, frequency=args.frequency, currents=args.currents,
                           cycles=args.cycles)
    args.out.mkdir(parents=True, exist_ok=True)
    png = args.out / "fig3_damper.png"
    csv_path = args.out / "fig3_damper.csv"
    plot_loops(res, png)
    write_csv(res, csv_path)
    peak = res.peak_force
    energy = res.energy_per_cycle()
    if args.json:
        print(json.dumps({
            "png": str(png), "csv": str(csv_path), "amplitude": res.amplitude, "frequency": res.frequency,
            "cycles": args.cycles, "dt": res.dt, "currents": res.currents.tolist(),
            "peak_force": peak.tolist(), "energy_per_cycle": energy.tolist(),
        }))
        return 0
    print(f"wrote {png}")
    print(f"wrote {csv_path}")
    print(f"MR damper, +-{1e3 * res.amplitude:g} mm at {res.frequency:g} Hz, {args.cycles} cycles from rest")
    print(f"{'current [A]':>12}{'peak |F| [N]':>14}{'energy, last cycle [J]':>24}")
    for c, f, w in zip(res.currents, peak, energy):
        print(f"{c:>12g}{f:>14.1f}{w:>24.2f}")
    return 0
