"""Comfort in the environments (ISO 2631-1 filters carried per car) against the offline filter, the
sub-step Monte-Carlo and the stationary analysis; the robustness benchmark's scenarios."""

import json
import math
from dataclasses import asdict

import gymnasium as gym
import numpy as np
import pytest

import halfcar_gym  # noqa: F401
from halfcar_gym.analysis import comfort
from halfcar_gym.analysis.linearization import equivalent_linearization
from halfcar_gym.analysis.montecarlo import simulate_rms
from halfcar_gym.analysis.verification import ACCEPTANCE
from halfcar_gym.envs.config import COMFORT_REWARD_WEIGHTS
from halfcar_gym.envs.core import core_of
from halfcar_gym.evaluation import benchmark, cells, scenarios, tables
from halfcar_gym.evaluation.evaluate import evaluate
from halfcar_gym.physics.metrics import COMFORT_METRIC_NAMES, METRIC_NAMES, PAPER_WEIGHTS
from halfcar_gym.physics.params import CONTROL_PERIOD

MR = "halfcar_gym/HalfCarMR-v0"


class ConstantCurrents:
    """Normalised action -1: 0 A on both dampers (offset - scale of the MR environment)."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return -np.ones((np.shape(obs)[0], 2)), state


def _drive(env, steps, action):
    core = core_of(env)
    rows = []
    for _ in range(steps):
        _, reward, _, _, info = env.step(action)
        rows.append((reward, info, core.last[0].copy(), core_of(env).obs[0].copy()))
    return rows


def test_info_comfort_equals_the_offline_filter_of_the_recorded_accelerations():
    """info's squared weighted samples = comfort.filter_signal (the whole record at once) of the
    body accelerations at the end of every step; those equal the observed accelerations (the
    observer's own right-hand side, float32)."""
    env = gym.make(MR, speed=15.0)
    env.reset(seed=3)
    rows = _drive(env, 600, np.array([0.2, -0.4]))
    last = np.array([r[2] for r in rows])
    obs = np.array([r[3] for r in rows])
    np.testing.assert_allclose(obs[:, 6], last[:, 0], rtol=1e-5, atol=1e-6)     # measured heave acc.
    np.testing.assert_allclose(obs[:, 7], last[:, 1], rtol=1e-5, atol=1e-6)     # measured pitch acc.
    for q, (key, name) in enumerate(zip(COMFORT_METRIC_NAMES, ("Wk", "We"))):
        y = comfort.filter_signal(name, last[:, q], CONTROL_PERIOD)
        np.testing.assert_allclose([r[1][key] for r in rows], y ** 2, rtol=1e-9, atol=1e-15)
    env.close()


def test_comfort_filters_restart_at_reset_and_do_not_depend_on_the_batch():
    vec = [gym.make_vec(MR, num_envs=n, vectorization_mode="vector_entry_point", speed=12.0) for n in (1, 3)]
    got = []
    for env in vec:
        env.reset(seed=[5, 6, 7][:env.num_envs])
        seq = [env.step(np.zeros((env.num_envs, 2)))[4]["heave_acc_wk"][0] for _ in range(200)]
        env.reset(seed=[5, 6, 7][:env.num_envs])                        # the filters start from rest again
        seq += [env.step(np.zeros((env.num_envs, 2)))[4]["heave_acc_wk"][0] for _ in range(200)]
        got.append(np.array(seq))
        env.close()
    assert got[0].tobytes() == got[1].tobytes()
    assert got[0][:200].tobytes() == got[0][200:].tobytes()


def test_comfort_reward_charges_the_weighted_accelerations_instead_of_the_unweighted():
    env = gym.make(MR, speed=10.0, reward_weights="comfort")
    env.reset(seed=1)
    for reward, info, _, _ in _drive(env, 50, np.array([0.5, 0.5])):
        assert info["heave_acc"] == 0.0 and info["pitch_acc"] == 0.0
        for k in METRIC_NAMES[2:]:
            assert info[k] > 0.0 or k.startswith("force")
        expected = -(sum(info[k] for k in METRIC_NAMES) + 1.0 * info["heave_acc_wk"] + 0.4 ** 2 * info["pitch_acc_we"])
        assert reward == pytest.approx(expected, rel=1e-12)
    assert COMFORT_REWARD_WEIGHTS == (1.0, 0.4 ** 2)          # ISO 2631-1 r_y = 0.40 m/rad (seat, pitch)
    paper = gym.make(MR, speed=10.0)
    paper.reset(seed=1)
    for reward, info, _, _ in _drive(paper, 20, np.array([0.5, 0.5])):
        assert reward == pytest.approx(-sum(info[k] for k in METRIC_NAMES), rel=1e-12)
        assert info["heave_acc"] > 0.0
    assert PAPER_WEIGHTS["stroke_front"] == env.unwrapped.reward_weights["stroke_front"]


def test_env_comfort_agrees_with_the_sub_step_monte_carlo_on_the_same_roads():
    """evaluate (filters at the 5 ms control period) against simulate_rms(comfort=True) (filters at
    the 0.5 ms sub-step) on the same roads at constant 0 A: per road within the control-period
    filter's response error below 20 Hz (discretization_error), where the body's energy lies."""
    kw = dict(realizations=4, duration=10.0, transient=2.0, seed=4)
    env = evaluate(ConstantCurrents(), 10.0, **kw, speed_index=0)
    mc = simulate_rms(10.0, 0.0, 0.0, **kw, speed_index=0, comfort=True)
    np.testing.assert_allclose(env.rms_per_realization[:, 0], mc.per_realization[:, 0], rtol=0.01)
    env_w = np.sqrt(env.comfort_mean_squares)
    for q, name in enumerate(("Wk", "We")):
        tol = comfort.discretization_error(name, CONTROL_PERIOD, f_max=20.0)
        np.testing.assert_allclose(env_w[:, q], mc.comfort_per_realization[:, q], rtol=tol + 0.01)


@pytest.mark.slow
def test_env_comfort_agrees_with_the_stationary_analysis():
    """evaluate at 10 m/s, 0 A (16 roads x 60 s after 20 s): heave_acc_wk and pitch_acc_we within
    the linearization's acceptance band for accelerations plus the Monte-Carlo 95 % half-width."""
    res = evaluate(ConstantCurrents(), 10.0, realizations=16, duration=60.0, transient=20.0, seed=11)
    lin = equivalent_linearization(10.0, 0.0, 0.0).rms
    for k, band in (("heave_acc_wk", ACCEPTANCE["heave_acc"]), ("pitch_acc_we", ACCEPTANCE["pitch_acc"])):
        rel_ci = res.ci95[k] / res.rms[k]
        assert rel_ci < 0.75 * band
        assert abs(lin[k] / res.rms[k] - 1) < band + rel_ci, k


# ---------------------------------------------------------------- scenarios and the benchmark
def test_scenarios_are_named_and_merged_into_the_policy_options():
    assert {"nominal", "speed-hump", "pothole", "noisy-sensors", "preview-error", "heavy-payload",
            "worn-damper"} <= set(scenarios.SCENARIOS)
    kw = scenarios.scenario_env_kwargs("speed-hump", {"preview_points": 3, "events": []}, speed=15.0, transient=2.0)
    assert kw == {"preview_points": 3, "events": [{"kind": "hump", "at": 15.0 * (2.0 + scenarios.EVENT_AFTER)}]}
    assert scenarios.scenario_env_kwargs("nominal", {"a": 1}, speed=15.0, transient=2.0) == {"a": 1}
    with pytest.raises(ValueError, match="scenario must be one of"):
        scenarios.scenario("icy")
    for s in scenarios.SCENARIOS.values():
        assert s.description and "\n" not in s.description


def test_a_scenario_the_environment_refuses_is_a_one_line_error_naming_it(monkeypatch, tmp_path):
    monkeypatch.setitem(scenarios.SCENARIOS, "moon-gravity",
                        scenarios.Scenario("moon-gravity", "test", {"gravity_scale": 0.17}))
    with pytest.raises(ValueError, match="scenario 'moon-gravity'") as exc:
        benchmark.run_grid(["soft"], [10.0], tmp_path, realizations=2, duration=0.1, transient=0.0,
                           workers=1, progress=False, scenarios=["nominal", "moon-gravity"])
    assert "\n" not in str(exc.value)
    assert not list((tmp_path / "cells").glob("*.json"))         # refused before any cell ran
    for name in ("nominal", "speed-hump", "pothole"):
        scenarios.check_scenario(name, MR, {})


def test_event_scenario_cells_pair_with_the_nominal_cells(tmp_path):
    """nominal + speed-hump: the nominal cell keeps its file name and record; the hump cell drives
    the same roads (the same J before the hump is met) and raises J and the Wk-weighted heave."""
    kw = dict(realizations=3, duration=3.0, transient=1.0, seed=2, workers=1, progress=False)
    recs = benchmark.run_grid(["soft"], [10.0], tmp_path, scenarios=["nominal", "speed-hump"], **kw)
    by = {r["cell"].get("scenario", "nominal"): r for r in recs}
    assert (tmp_path / "cells" / "soft@10.json").exists() and (tmp_path / "cells" / "soft@10@speed-hump.json").exists()
    assert "scenario" not in by["nominal"]["cell"]
    assert by["nominal"]["cell"] == asdict(cells.Cell("soft", 10.0, 0, 3, 3.0, 1.0, 2))
    hump, nom = by["speed-hump"], by["nominal"]
    assert all(h > n for h, n in zip(hump["J_per_road"], nom["J_per_road"]))
    assert hump["rms"]["heave_acc_wk"] > nom["rms"]["heave_acc_wk"]
    t = hump["transient_measures"]
    assert t["peak_heave_acc_wk"] > 0 and t["peak_stroke_front"] > 0
    change, half, dropped = tables._paired_change(hump, nom, "J")
    assert change == pytest.approx(np.mean(hump["J_per_road"]) / np.mean(nom["J_per_road"]) - 1, rel=1e-12)
    assert math.isfinite(half) and dropped == 0
    md, csv, tr = tables.robustness_tables(recs, tmp_path)
    assert "speed-hump" in md.read_text() and tr is not None and "peak_heave_acc_wk" in tr.read_text()
    # a second run reuses every cell
    again = benchmark.run_grid(["soft"], [10.0], tmp_path, scenarios=["nominal", "speed-hump"], **kw)
    assert json.dumps(again, sort_keys=True) == json.dumps(recs, sort_keys=True)


@pytest.mark.parametrize("name", ["pothole", "speed-hump"])
def test_event_scenarios_put_the_whole_event_in_the_record_at_every_speed(name):
    """On a flat road (the event alone) the record after a 2 s discarded start holds the event's
    whole response at every speed: its summed mean squares equal those of the whole drive
    (nothing before the event, the response decayed by the end)."""
    for v in (5.0, 10.0, 20.0):
        kw = {**scenarios.scenario_env_kwargs(name, {}, speed=v, transient=2.0), "random_road": False}
        rec = evaluate(ConstantCurrents(), v, env_kwargs=kw, realizations=1, duration=5.0, transient=2.0)
        whole = evaluate(ConstantCurrents(), v, env_kwargs=kw, realizations=1, duration=7.0, transient=0.0)
        assert rec.J > 0.0
        assert rec.J * 5.0 == pytest.approx(whole.J * 7.0, rel=1e-3), v


def test_events_outside_the_record_are_refused_with_the_numbers():
    soft = ConstantCurrents()
    with pytest.raises(ValueError, match=r"pothole at 30 m is met 1.5 s .* 20 m/s, inside the discarded start of 2 s"):
        evaluate(soft, 20.0, env_kwargs={"events": [{"kind": "pothole", "at": 30.0}]}, realizations=1, duration=5.0)
    with pytest.raises(ValueError, match="after the record ends"):
        evaluate(soft, 10.0, env_kwargs={"events": [{"kind": "hump", "at": 30.0}]}, realizations=1, duration=1.0)
    with pytest.raises(ValueError, match="scenario 'speed-hump'.*record at least") as exc:
        benchmark.run_grid(["soft"], [5.0], "unused", realizations=2, duration=1.5, transient=1.0, workers=1,
                           progress=False, scenarios=["nominal", "speed-hump"])
    assert "\n" not in str(exc.value)


def test_benchmark_cli_names_a_bad_scenario(tmp_path, capsys):
    from halfcar_gym.cli import main

    rc = main(["benchmark", "--policies", "soft", "--speeds", "10", "--realizations", "2", "--duration", "0.1",
               "--transient", "0", "--scenario", "speed-hump,icy", "--out", str(tmp_path / "b")])
    assert rc != 0
    err = capsys.readouterr().err
    assert "--scenario" in err and "icy" in err and len(err.strip().splitlines()) == 1
