"""``halfcar-gym damper``: the MR damper's hysteresis loops of the paper's Fig. 3 as PNG and CSV."""

from __future__ import annotations

from pathlib import Path

from . import _args

MAX_CYCLES = 1000          # the CSV holds every sample: 2000 per cycle and current


def _amplitude(v: float) -> float:
    """Check: a stroke amplitude [m] the test can integrate (see halfcar_gym.analysis.damper_rig.max_amplitude)."""
    from halfcar_gym.analysis.damper_rig import PAPER_AMPLITUDE, RK4_STABILITY, max_amplitude
    from halfcar_gym.physics.params import MRDamperParams

    d = MRDamperParams()
    try:
        return _args.real(0.0, max_amplitude(), "m", strict_low=True)(v)
    except ValueError as exc:
        raise ValueError(
            f"{exc}: each RK4 step (1/2000 cycle) may advance the stroke by at most {RK4_STABILITY} / "
            f"(beta + gamma) = {1e3 * RK4_STABILITY / (d.beta + d.gamma):.2f} mm, RK4's stability bound times the "
            f"Bouc-Wen relaxation length, else the force turns to NaN (the paper's test: {PAPER_AMPLITUDE:g} m)"
        ) from None


def register(sub) -> None:
    p = sub.add_parser("damper", help="MR damper hysteresis loops (paper Fig. 3) as PNG and CSV",
                       description="Drive the modified Bouc-Wen MR damper alone with a sinusoidal "
                                   "stroke (paper: +-15 mm at 1.67 Hz, six cycles, 0 / 0.5 / 1.0 / "
                                   "1.5 A) and write fig3_damper.png (force vs time, displacement, "
                                   "velocity) and fig3_damper.csv (SI units).")
    p.add_argument("--out", type=Path, default=Path("."), help="output directory (default: current)")
    p.add_argument("--amplitude", type=float, default=0.015,
                   help="stroke amplitude [m], at most 0.74 (default 0.015)")
    p.add_argument("--frequency", type=float, default=1.67,
                   help="stroke frequency [Hz] (default 1.67)")
    p.add_argument("--cycles", type=_args.whole, default=6,
                   help=f"recorded cycles, at most {MAX_CYCLES} (default 6)")
    _args.add_list(p, "--currents", default=[0.0, 0.5, 1.0, 1.5],
                   help=f"coil currents in [0, {_args.CURRENT_MAX:g}] A (default 0,0.5,1.0,1.5)")
    _args.add_figure_options(p)
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p.set_defaults(func=run)


def run(args) -> int:
    from halfcar_gym.analysis.damper_rig import hysteresis_loops, plot_loops, write_csv

    _args.check(args, amplitude=_amplitude, frequency=_args.real(0.0, unit="Hz", strict_low=True),
                cycles=_args.integer(1, MAX_CYCLES), currents=_args.current)
    style = _args.figure_style(args)
    out = _args.output_folder("--out", args.out)
    res = hysteresis_loops(amplitude=args.amplitude, frequency=args.frequency, currents=args.currents,
                           cycles=args.cycles)
    png = style.path(out, "fig3_damper")
    csv_path = out / "fig3_damper.csv"
    plot_loops(res, png, dpi=style.dpi)
    write_csv(res, csv_path)
    peak = res.peak_force
    energy = res.energy_per_cycle()
    if args.json:
        print(_args.dumps({
            "figure": str(png), "csv": str(csv_path), "amplitude": res.amplitude, "frequency": res.frequency,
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
