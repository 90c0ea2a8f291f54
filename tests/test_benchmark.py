"""Benchmark grid: common random numbers, resume after a kill, Dask gives the local numbers."""

import json
import subprocess
import sys
import time

import pytest

from halfcar_gym.evaluation.benchmark import run_grid
from halfcar_gym.evaluation.cells import load_cells
from halfcar_gym.evaluation.tables import write_table

SMALL = dict(realizations=3, duration=1.0, transient=0.2, seed=3, progress=False)


def test_same_seeds_same_numbers_and_finished_cells_are_not_recomputed(tmp_path):
    done = []
    a = run_grid(["soft", "skyhook"], [8.0, 16.0], tmp_path / "a", workers=1, on_done=done.append, **SMALL)
    assert len(done) == 4
    again = run_grid(["soft", "skyhook"], [8.0, 16.0], tmp_path / "a", workers=1, on_done=done.append,
                     **SMALL)
    assert len(done) == 4 and again == a                       # nothing recomputed
    b = run_grid(["soft", "skyhook"], [8.0, 16.0], tmp_path / "b", workers=2, **SMALL)
    assert [r["rms"] for r in a] == [r["rms"] for r in b]      # processes: same numbers
    csv_path, md_path = write_table(a, tmp_path / "a")
    assert len(csv_path.read_text().splitlines()) == 5 and "skyhook" in md_path.read_text()


def test_a_cell_meets_the_same_roads_whatever_else_the_grid_holds(tmp_path):
    """Common random numbers: a policy's roads depend on the seed and speed index only."""
    alone = run_grid(["soft"], [10.0], tmp_path / "alone", workers=1, **SMALL)
    crowd = run_grid(["hard", "skyhook", "soft"], [10.0], tmp_path / "crowd", workers=1, **SMALL)
    assert crowd[2]["rms"] == alone[0]["rms"]
    assert crowd[0]["rms"] != alone[0]["rms"]


def test_killed_run_resumes_without_corrupt_files(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "halfcar_gym.cli", "benchmark", "--policies", "soft,hard,skyhook",
           "--speeds", "6,12", "--realizations", "3", "--duration", "3", "--transient", "0.2",
           "--workers", "1", "--out", str(out), "--json"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and len(list((out / "cells").glob("*.json"))) < 2:
        time.sleep(0.05)
    proc.kill()
    proc.wait()
    finished = {p.name: p.read_text() for p in (out / "cells").glob("*.json")}
    assert 2 <= len(finished) < 6, "kill the run midway"
    for text in finished.values():
        json.loads(text)                                         # complete files only
    done = []
    run_grid(["soft", "hard", "skyhook"], [6.0, 12.0], out, realizations=3, duration=3.0, transient=0.2,
             seed=0, workers=1, progress=False, on_done=done.append)
    assert len(done) == 6 - len(finished)
    assert {p.name: p.read_text() for p in (out / "cells").glob("*.json") if p.name in finished} == finished
    assert len(load_cells(out)) == 6
    res = subprocess.run(cmd[:-1] + ["--paired", "skyhook"], capture_output=True, text=True, check=True)
    assert "J ratio to `skyhook`" in res.stdout and (out / "paired.md").exists()
    bad = subprocess.run(cmd[:-1] + ["--paired", "groundhook"], capture_output=True, text=True)
    assert bad.returncode != 0 and "--paired" in bad.stderr


def test_dask_local_cluster_gives_the_local_numbers(tmp_path):
    distributed = pytest.importorskip("distributed")
    local = run_grid(["soft", "skyhook"], [9.0], tmp_path / "local", workers=1, **SMALL)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        remote = run_grid(["soft", "skyhook"], [9.0], tmp_path / "dask", scheduler=client, **SMALL)
    assert [r["rms"] for r in remote] == [r["rms"] for r in local]


def test_paired_table_is_the_ratio_of_the_direct_J(tmp_path):
    """paired.md gives J_soft / J_skyhook - 1 with J from evaluate() directly (pooled rms, Eq. 26)
    and the delta-method half-width of the per-road J; a policy against its twin is 0 +- 0."""
    import gymnasium as gym
    from scipy import stats

    from halfcar_gym import registry
    from halfcar_gym.evaluation.evaluate import evaluate
    from halfcar_gym.evaluation.tables import paired_table

    kw = dict(realizations=4, duration=1.0, transient=0.2, seed=3)
    recs = run_grid(["soft", "skyhook", "hard"], [8.0, 16.0], tmp_path, workers=1, progress=False, **kw)
    text = paired_table(recs, "skyhook", tmp_path).read_text()
    env = gym.make("halfcar_gym/HalfCarMR-v0")
    for i, v in enumerate((8.0, 16.0)):
        res = {n: evaluate(registry.make(n, env), v, speed_index=i, **kw) for n in ("soft", "skyhook")}
        ratio = res["soft"].J / res["skyhook"].J
        resid = res["soft"].J_per_road - ratio * res["skyhook"].J_per_road
        h = stats.t.ppf(0.975, 3) * resid.std(ddof=1) / 2.0 / res["skyhook"].J
        assert f"{100 * (ratio - 1):+.2f} ± {100 * h:.2f} %" in text.split("`soft`")[1].splitlines()[0]
    assert "| `skyhook`" not in text and "| `hard`" in text
    same = paired_table([r for r in recs if r["cell"]["policy"] == "skyhook"] +
                        [{**r, "cell": {**r["cell"], "policy": "twin"}} for r in recs
                         if r["cell"]["policy"] == "skyhook"], "skyhook", tmp_path).read_text()
    assert same.count("+0.00 ± 0.00 %") == 2
    with pytest.raises(ValueError, match="reference"):
        paired_table(recs, "nope", tmp_path)
    old = [{k: x for k, x in r.items() if k != "J_per_road"} for r in recs]
    with pytest.raises(ValueError, match="per-road"):
        paired_table(old, "skyhook", tmp_path)


def test_a_cell_from_other_settings_is_evaluated_again(tmp_path):
    """Only a cell of the same roads and settings is reused; 3 roads on disk do not stand for 4."""
    three = run_grid(["soft"], [10.0], tmp_path, workers=1, **SMALL)[0]
    four = run_grid(["soft"], [10.0], tmp_path, workers=1, **dict(SMALL, realizations=4))[0]
    assert three["realizations"] == 3 and four["realizations"] == 4
    assert four["J_per_road"][:3] == three["J_per_road"]             # the same first three roads


@pytest.mark.rl
def test_a_retrained_agent_under_the_same_name_is_evaluated_again(tmp_path):
    """Cells of a learned agent carry a digest of its files; new files, a new evaluation."""
    pytest.importorskip("stable_baselines3")
    from halfcar_gym.agents.train import load_config
    from halfcar_gym.agents.trainers import train

    cfg = load_config("sac-preview")
    cfg.update(n_envs=2, policy_kwargs={"net_arch": [16, 16]}, checkpoint_every=0, eval={},
               hyperparams={"learning_starts": 100, "batch_size": 32, "buffer_size": 1000})
    policy = tmp_path / "agent"
    train(cfg, policy, timesteps=300, progress=False)
    first = run_grid([str(policy)], [10.0], tmp_path / "bench", workers=1, **SMALL)[0]
    assert first["policy_digest"] is not None
    assert run_grid([str(policy)], [10.0], tmp_path / "bench", workers=1, **SMALL)[0] == first
    train(cfg, policy, timesteps=300, progress=False, seed=1)
    second = run_grid([str(policy)], [10.0], tmp_path / "bench", workers=1, **SMALL)[0]
    assert second["policy_digest"] != first["policy_digest"] and second["J"] != first["J"]


def _record(policy, speed, per_road, seed=3):
    """A cell record as run_cell writes it, per-road J given (None: the car diverged on that road);
    J is the mean over the roads that ran to the end (J is linear in the mean squares)."""
    import numpy as np

    from halfcar_gym.physics.metrics import METRIC_NAMES

    ok = [j for j in per_road if j is not None]
    cell = {"policy": policy, "speed": speed, "speed_index": 0, "realizations": len(per_road),
            "duration": 1.0, "transient": 0.2, "seed": seed}
    return {"cell": cell, "policy_digest": None, "env_id": "halfcar_gym/HalfCarMR-v0",
            "rms": {k: 0.1 for k in METRIC_NAMES}, "ci95": {k: 0.01 for k in METRIC_NAMES},
            "J": float(np.mean(ok)), "J_ci95": 0.1, "realizations": len(ok),
            "diverged": len(per_road) - len(ok), "J_per_road": list(per_road)}


def test_tables_mark_a_cell_with_diverged_roads_and_count_dropped_pairs(tmp_path):
    """benchmark.md/.csv give each cell's diverged roads, the marked cell's footnote says how many
    of its roads its J leaves out; paired.md counts the dropped pairs and its ratio is that of the
    J over the pairs kept, computed here directly."""
    import numpy as np
    from scipy import stats

    from halfcar_gym.evaluation.tables import DIVERGED_MARK, paired_table

    ref = [2.0, 2.4, 1.8, 2.2]
    other = [1.5, None, 1.4, 1.9]
    recs = [_record("soft", 10.0, ref), _record("hard", 10.0, other), _record("skyhook", 10.0, [1.0, None, None, None])]
    csv_path, md_path = write_table(recs, tmp_path)
    csv = [line.split(",") for line in csv_path.read_text().splitlines()]
    col = {name: i for i, name in enumerate(csv[0])}
    rows = {r[0]: r for r in csv[1:]}
    assert [rows[p][col["diverged"]] for p in ("soft", "hard", "skyhook")] == ["0", "1", "3"]
    assert {rows[p][col["roads"]] for p in rows} == {"4"}
    md = md_path.read_text()
    table = [line for line in md.splitlines() if line.startswith("| 10 |")]
    marked = {line.split(" | ")[1]: DIVERGED_MARK in line for line in table}
    assert marked == {"soft": False, "hard": True, "skyhook": True}
    notes = [line for line in md.splitlines() if line.startswith(DIVERGED_MARK)]
    assert len(notes) == 2 and any("`hard` at 10 m/s" in n and "1 of 4 roads" in n for n in notes)

    text = paired_table(recs, "soft", tmp_path).read_text()
    kept = [i for i, j in enumerate(other) if j is not None]
    a, b = np.array([other[i] for i in kept]), np.array([ref[i] for i in kept])
    ratio = a.mean() / b.mean()
    h = stats.t.ppf(0.975, len(kept) - 1) * (a - ratio * b).std(ddof=1) / np.sqrt(len(kept)) / b.mean()
    hard = next(line for line in text.splitlines() if line.startswith("| `hard`"))
    assert f"{100 * (ratio - 1):+.2f} ± {100 * h:.2f} % {DIVERGED_MARK}" in hard
    assert "`hard` at 10 m/s: 1 of 4 road pairs dropped" in text
    sky = next(line for line in text.splitlines() if line.startswith("| `skyhook`"))
    assert "±" not in sky and DIVERGED_MARK in sky                # 1 pair kept: no ratio, never "inf"
    assert "`skyhook` at 10 m/s: only 1 of 4 road pairs" in text
    clean = paired_table([_record("soft", 10.0, ref), _record("hard", 10.0, [1.5, 2.0, 1.4, 1.9])], "soft",
                         tmp_path).read_text()
    assert DIVERGED_MARK not in clean


def test_a_corrupt_cell_is_named_and_evaluated_again(tmp_path, capsys):
    first = run_grid(["soft"], [8.0, 16.0], tmp_path, workers=1, **SMALL)
    bad = tmp_path / "cells" / "soft@16.json"
    bad.write_text('{"cell": ')                                   # cut short
    with pytest.raises(ValueError, match="soft@16.json"):
        load_cells(tmp_path)
    done = []
    again = run_grid(["soft"], [8.0, 16.0], tmp_path, workers=1, on_done=done.append, **SMALL)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(bad) in err[0] and "again" in err[0]
    assert [d["cell"]["speed"] for d in done] == [16.0]            # only the corrupt cell
    assert again == first                                          # same roads, same numbers
    bad.write_text("[1, 2]")                                       # JSON, but not a record
    run_grid(["soft"], [8.0, 16.0], tmp_path, workers=1, **SMALL)
    assert "not a cell record" in capsys.readouterr().err


@pytest.mark.parametrize("kwargs, match", [
    (dict(policies=[], speeds=[10.0]), "policies"),
    (dict(policies=["soft"], speeds=[10.0, 10.0000001]), "share the cell file"),
    (dict(policies=["soft", "soft"], speeds=[10.0]), "share the cell file"),
    (dict(policies=["soft"], speeds=[]), "speeds"),
    (dict(policies=["soft"], speeds=[60.0]), "speeds"),
    (dict(policies=["soft"], speeds=[10.0], workers=0), "workers"),
])
def test_run_grid_refuses_a_grid_it_cannot_store(kwargs, match, tmp_path):
    with pytest.raises(ValueError, match=match):
        run_grid(out=tmp_path / "g", **{**SMALL, **kwargs})
    assert not (tmp_path / "g").exists()


def _share_record(policy, per_road, speed=10.0):
    cell = dict(policy=policy, speed=speed, speed_index=0, realizations=len(per_road), duration=1.0,
                transient=0.2, seed=3)
    finite = [j for j in per_road if j is not None]
    return {"cell": cell, "J": sum(finite) / len(finite), "J_per_road": per_road, "env_id": "halfcar_gym/HalfCarMR-v0"}


def test_share_of_improvement_is_the_ratio_of_paired_mean_gains():
    """(mean J_ref - mean J) / (mean J_ref - mean J_bound) on the roads all three ran; 0 for the
    reference, 1 for the bound, by hand for a policy with a diverged road."""
    from halfcar_gym.evaluation.tables import share_of_improvement

    ref = _share_record("el-optimal", [4.0, 5.0, 6.0, 5.5])
    low = _share_record("clairvoyant", [2.0, 2.5, 3.5, 3.0])
    pol = _share_record("skyhook-continuous", [3.0, None, 4.5, 4.0])
    rows = {r["policy"]: r for r in share_of_improvement([ref, low, pol])}
    assert rows["el-optimal"]["share"] == 0.0 and rows["clairvoyant"]["share"] == pytest.approx(1.0)
    kept = [0, 2, 3]
    gain = sum(ref["J_per_road"][k] - pol["J_per_road"][k] for k in kept)
    attainable = sum(ref["J_per_road"][k] - low["J_per_road"][k] for k in kept)
    assert rows["skyhook-continuous"]["share"] == pytest.approx(gain / attainable)
    assert rows["skyhook-continuous"]["roads"] == 3 and rows["skyhook-continuous"]["dropped"] == 1
    assert rows["skyhook-continuous"]["share_ci95"] > 0


def test_benchmark_writes_the_share_table_when_the_bound_ran_on_the_same_roads(tmp_path):
    from halfcar_gym.evaluation.bound import run_bound
    from halfcar_gym.evaluation.tables import bound_cells, share_table

    tiny = dict(realizations=2, duration=0.3, transient=0.05, seed=2)
    run_bound([10.0], tmp_path, progress=False, max_iter=20, probe_iter=5, workers=1, **tiny)
    recs = run_grid(["el-optimal", "soft", "skyhook-continuous"], [10.0], tmp_path, workers=1, progress=False, **tiny)
    bounds = bound_cells(tmp_path, recs)
    assert [b["cell"]["policy"] for b in bounds] == ["clairvoyant"]
    assert bound_cells(tmp_path / "elsewhere", recs) == []
    md, csv = share_table(recs + bounds, tmp_path)
    rows = {line.split(",")[0]: line.split(",") for line in csv.read_text().splitlines()[1:]}
    assert float(rows["el-optimal"][2]) == 0.0 and float(rows["clairvoyant"][2]) == pytest.approx(1.0)
    for p in ("soft", "skyhook-continuous"):           # both start the optimiser: the bound is below them
        assert float(rows[p][2]) <= 1.0 + 1e-9
    assert "`skyhook-continuous`" in md.read_text()
