"""The computed facts of docs/model_notes.md: the damper's Fig. 3 test and the linearization's cost.

* The modified Bouc-Wen damper with the printed parameters in the test of Fig. 3 (+-15 mm at
  1.67 Hz, six cycles, 0 / 0.5 / 1.0 / 1.5 A; ``damper_rig.hysteresis_loops``, as ``halfcar-gym
  damper``): the peak force and the energy dissipated in the last cycle.
* The equivalent linearization (Anderson-accelerated) over speeds 0.5-30 m/s and currents
  {0, 0.5, 1.0, 1.5} A at both dampers: the covariance evaluations each solve needs.

Writes ``notes.json`` beside this file; ``halfcar-gym pages`` writes the notes' sentences from it.
Usage: ``python docs/results/notes/run.py``.
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path

from halfcar_gym.analysis.damper_rig import hysteresis_loops
from halfcar_gym.analysis.linearization import equivalent_linearization
from halfcar_gym.support.files import write_atomic

HERE = Path(__file__).resolve().parent
SPEEDS = (0.5, 1.0, 2.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0)
CURRENTS = (0.0, 0.5, 1.0, 1.5)


def main() -> None:
    rig = hysteresis_loops(amplitude=0.015, frequency=1.67, currents=CURRENTS, cycles=6)
    iterations, converged = [], []
    for v, cf, cr in itertools.product(SPEEDS, CURRENTS, CURRENTS):
        res = equivalent_linearization(v, cf, cr)
        iterations.append(res.iterations)
        converged.append(bool(res.converged))
    out = {"damper": {"amplitude": 0.015, "frequency": 1.67, "cycles": 6, "currents": list(CURRENTS),
                      "peak_force": rig.peak_force.tolist(), "energy_per_cycle": rig.energy_per_cycle().tolist()},
           "linearization": {"speeds": list(SPEEDS), "currents": list(CURRENTS), "iterations": iterations,
                             "converged": converged}}
    write_atomic(HERE / "notes.json", json.dumps(out, indent=1) + "\n")
    print(f"wrote {HERE / 'notes.json'}")


if __name__ == "__main__":
    main()
