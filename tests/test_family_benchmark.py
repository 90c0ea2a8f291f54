"""The family benchmark: J of the passive car against its linearization, resumable cells, the table."""

import json

import pytest

from halfcar_gym import QUARTER_MR_ENV
from halfcar_gym.analysis import family as fa
from halfcar_gym.analysis.verification import acceptance
from halfcar_gym.evaluation import family as fb
from halfcar_gym.physics import vehicles


def test_the_passive_quarter_car_scores_its_linearized_j():
    """Second method: J of `soft` (0 A) on 8 roads of 30 s against the equivalent linearization's J
    at 0 A, within the force band (J's largest terms are forces and accelerations) plus the interval."""
    import gymnasium as gym

    from halfcar_gym import registry

    env = gym.make(QUARTER_MR_ENV, speed=10.0)
    res = fb.evaluate_family(registry.make("soft", env), 10.0, QUARTER_MR_ENV, realizations=8, duration=30.0,
                             transient=5.0, seed=2)
    lin = fa.equivalent_linearization(vehicles.quarter_car(), 10.0, (0.0,))
    assert abs(res["J"] / lin.J - 1) < acceptance("force") + res["J_ci95"] / res["J"]
    for k, v in lin.rms.items():
        assert res["rms"][k] == pytest.approx(v, rel=acceptance(k) + 0.1)


def test_the_grid_resumes_from_its_cells_and_the_table_orders_by_j(tmp_path, monkeypatch):
    kw = dict(realizations=3, duration=2.0, transient=0.5)
    recs = fb.family_grid(["soft", "skyhook-continuous"], [10.0, 20.0], QUARTER_MR_ENV, tmp_path, **kw)
    assert len(recs) == 4 and len(list((tmp_path / "cells").glob("*.json"))) == 4

    def no_run(*args, **kwargs):
        raise AssertionError("a stored cell was run again")

    monkeypatch.setattr(fb, "evaluate_family", no_run)
    again = fb.family_grid(["soft", "skyhook-continuous"], [10.0, 20.0], QUARTER_MR_ENV, tmp_path, **kw)
    assert again == recs
    table = fb.family_table(fb.load_family_cells(tmp_path))
    rows = [line for line in table.splitlines() if line.startswith("| `")]
    mean = {r["cell"]["policy"]: 0.0 for r in recs}
    for r in recs:
        mean[r["cell"]["policy"]] += r["J"]
    assert [row.split("`")[1] for row in rows] == sorted(mean, key=mean.get)
    cell = json.loads((tmp_path / "cells" / "soft@10.json").read_text())
    assert cell["cell"]["env_id"] == QUARTER_MR_ENV and len(cell["J_per_road"]) == 3


def test_a_scenario_meets_the_nominal_roads_with_its_condition(tmp_path):
    """The pothole scenario on the full car: its own cell file and table, the same roads as the
    nominal cell, and a larger J on every road (the same controller meets the pothole on top)."""
    from halfcar_gym import FULL_MR_ENV

    kw = dict(realizations=3, duration=3.0, transient=0.5)
    recs = fb.family_grid(["skyhook-continuous"], [10.0], FULL_MR_ENV, tmp_path, scenarios=("nominal", "pothole"),
                          **kw)
    nominal, pothole = recs
    assert pothole["cell"]["scenario"] == "pothole" and "scenario" not in nominal["cell"]
    assert (tmp_path / "cells" / "skyhook-continuous@10@pothole.json").is_file()
    assert all(p > n for p, n in zip(pothole["J_per_road"], nominal["J_per_road"]))
    table = fb.family_table(recs)
    assert table.startswith("Scenario `nominal`") and "Scenario `pothole`" in table
    with pytest.raises(ValueError, match="pothole"):     # the rear wheels leave it after the record
        fb.family_grid(["soft"], [20.0], FULL_MR_ENV, tmp_path, scenarios=("pothole",), realizations=2,
                       duration=0.2, transient=0.5)


@pytest.mark.rl
def test_the_package_trainer_trains_on_the_quarter_car_and_the_benchmark_runs_its_folder(tmp_path):
    """A SAC run on QuarterCarMR-v0 (held-out J on the family's evaluation), loaded by the registry
    from its folder and benchmarked with `benchmark --env`."""
    pytest.importorskip("stable_baselines3")
    from halfcar_gym.agents.trainers import train

    from halfcar_gym.cli import main

    out = tmp_path / "sac-quarter"
    res = train({"name": "sac-quarter", "algo": "sac", "env_id": QUARTER_MR_ENV, "timesteps": 400, "n_envs": 2,
                 "seed": 0, "hyperparams": {"learning_starts": 100, "batch_size": 32},
                 "eval": {"speeds": [10.0], "realizations": 2, "duration": 1.0, "transient": 0.5, "seed": 12345,
                          "every": 200}}, out, progress=False)
    assert len(res.curve) >= 2 and all(c["J"] > 0 for c in res.curve)
    assert main(["benchmark", "--env", "QuarterCarMR-v0", "--policies", f"{out},soft", "--speeds", "10",
                 "--realizations", "2", "--duration", "1", "--out", str(tmp_path / "bench"), "--json"]) == 0
    cells = fb.load_family_cells(tmp_path / "bench")
    assert {c["cell"]["policy"] for c in cells} == {str(out), "soft"}
