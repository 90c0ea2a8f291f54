"""The band split and the seat row of docs/comfort.md: the equivalent-linear half car at 10 m/s.

For both dampers at 0 A and at 1.5 A (``halfcar_gym.analysis.linearization``), the mean square
of the body's vertical acceleration at the centre of gravity in frequency bands, unweighted and
ISO 2631-1 Wk-weighted (``covariance.response_psd`` times ``comfort.weighting``, integrated over
each band), and the exact Wk-weighted rms at seat points ahead of and behind the c.g.
(``comfort.seat_row``, ``comfort.stationary_weighted_rms``), and the largest error of the
weightings discretised at the simulator's sub-step (``comfort.discretization_error``).  Writes ``spectra.json`` beside
this file; ``halfcar-gym pages`` writes the tables from it.  The analysis and Monte-Carlo rows
of the page come from the commands' own outputs stored beside it:

    halfcar-gym analyze --speed 10 --current-front C --current-rear C --json > analyze_<C>A.json
    halfcar-gym simulate --speed 10 --current-front C --current-rear C --realizations 16 --duration 100 \\
        --transient 40 --seed 0 --json > simulate_<C>A.json

Usage: ``python docs/results/comfort/spectra.py``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy import integrate

from halfcar_gym.analysis import comfort, covariance
from halfcar_gym.analysis.linearization import equivalent_linearization
from halfcar_gym.physics.params import SUB_STEP
from halfcar_gym.support.files import write_atomic

HERE = Path(__file__).resolve().parent
SPEED = 10.0
CURRENTS = (0.0, 1.5)
#: band edges [Hz] (the last band reaches the grid's end, 200 Hz)
BANDS = ((0.0, 2.0, "0-2 Hz (body bounce)"), (2.0, 4.0, "2-4 Hz"), (4.0, 8.0, "4-8 Hz"),
         (8.0, 16.0, "8-16 Hz (wheel hop)"), (16.0, 200.0, "above 16 Hz"))
SEATS = (0.5, 0.0, -0.5)          # [m] ahead of the centre of gravity


def main() -> None:
    out = {"speed": SPEED, "currents": list(CURRENTS), "bands": [b[2] for b in BANDS], "seats_m": list(SEATS),
           "band_ms": {}, "band_ms_wk": {}, "seat_rms_wk": {}}
    f = np.linspace(1e-4, BANDS[-1][1], 400_001)                      # [Hz]
    for cur in CURRENTS:
        res = equivalent_linearization(SPEED, cur, cur)
        psd = covariance.response_psd(res.model, "heave_acc", 2.0 * np.pi * f) * 2.0 * np.pi   # per Hz
        wk = psd * np.abs(comfort.weighting("Wk", f)) ** 2
        key = f"{cur:g}"
        out["band_ms"][key], out["band_ms_wk"][key] = [], []
        for lo, hi, _ in BANDS:
            m = (f >= lo) & (f <= hi)
            out["band_ms"][key].append(float(integrate.trapezoid(psd[m], f[m])))
            out["band_ms_wk"][key].append(float(integrate.trapezoid(wk[m], f[m])))
        out["seat_rms_wk"][key] = [comfort.stationary_weighted_rms(res.model, comfort.seat_row(res.model, x), "Wk")
                                   for x in SEATS]
    out["discretization_error"] = {name: {f"{f_max:g}": comfort.discretization_error(name, SUB_STEP, f_max)
                                          for f_max in (20.0, 80.0)} for name in ("Wk", "We")}
    write_atomic(HERE / "spectra.json", json.dumps(out, indent=1) + "\n")
    print(f"wrote {HERE / 'spectra.json'}")


if __name__ == "__main__":
    main()
