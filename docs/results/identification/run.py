"""The damper identification study of docs/analysis.md (section 4.3 of the paper).

A damper whose ten fitted parameters differ from the search's reference (the paper's damper) by
up to +-40 % (drawn with seed 5) generates records (``identification.synthetic_records``, seed 1);
``identification.identify`` (NSGA-II 40 x 30, seed 0, then the least-squares polish) fits them:

* the default tests with white noise of 2 % of the rms force, and the extended tests with 0.1 %;
* noise-free records of the same damper with the exponent n = 1.001, fitted with n = 1 (a tiny
  model error), on both test sets.

For each: the relative error of every parameter, the Cramer-Rao standard errors
(``identification.standard_errors``), the fit's rms force error and its time.  Writes
``identification.json`` beside this file; ``halfcar-gym pages`` writes the paragraph from it.
Usage: ``python docs/results/identification/run.py`` (a few minutes).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from halfcar_gym.analysis import identification as idf
from halfcar_gym.physics.params import MRDamperParams
from halfcar_gym.support.files import write_atomic

HERE = Path(__file__).resolve().parent
TESTS = {"default": idf.DEFAULT_TESTS, "extended": idf.EXTENDED_TESTS}
NOISE = {"default": 0.02, "extended": 0.001}


def truth_damper() -> MRDamperParams:
    ref = MRDamperParams()
    rng = np.random.default_rng(5)
    return ref.replace(**{k: getattr(ref, k) * float(np.exp(rng.uniform(-0.4, 0.4))) for k in idf.FIT_FIELDS})


def fit(records, truth) -> dict:
    t0 = time.process_time()
    res = idf.identify(records, reference=MRDamperParams(), population=40, generations=30, truth=truth, seed=0)
    d = res.damper
    return {"relative_error": res.relative_error, "rms_error_N": res.rms_error,
            "gamma_plus_beta_error": (d.gamma + d.beta) / (truth.gamma + truth.beta) - 1.0,
            "cpu_seconds": time.process_time() - t0}


def main() -> None:
    truth = truth_damper()
    out = {"spread": 0.4, "beta_over_gamma": truth.beta / truth.gamma, "cases": {}, "model_error": {}}
    for name, tests in TESTS.items():
        records = idf.synthetic_records(truth, tests=tests, noise=NOISE[name], seed=1)
        per_current = sum(r.force.size * r.dt for r in records) / len({r.current for r in records})
        out["cases"][name] = {"noise": NOISE[name], "seconds_per_current": per_current,
                              "standard_error": idf.standard_errors(truth, records, NOISE[name]),
                              **fit(records, truth)}
        print(name, "done")
        bent = idf.synthetic_records(truth.replace(n=1.001), tests=tests, noise=0.0)
        out["model_error"][name] = {"n": 1.001, **fit(bent, truth)}
        print(name, "with n = 1.001 done")
    write_atomic(HERE / "identification.json", json.dumps(out, indent=1) + "\n")
    print(f"wrote {HERE / 'identification.json'}")


if __name__ == "__main__":
    main()
