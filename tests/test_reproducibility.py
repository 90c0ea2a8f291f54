"""Bitwise reproducibility by construction: a car's numbers do not depend on its batch.

The k-th road of a cell is seeded by its index alone (``road_seeds``), the kernel integrates
each car on its own, and J and the mean squares are summed in a fixed order
(:mod:`halfcar_gym.support.reproducible`), so the same road run alone or among 2, 3 or 6 others gives
the same bits.
"""

import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, SOURCE_LAYOUT_PRELUDE

from halfcar_gym import registry
from halfcar_gym.evaluation.benchmark import policy_env
from halfcar_gym.evaluation.evaluate import evaluate
from halfcar_gym.support.reproducible import matmul_rows, weighted_sum

SIZES = (1, 3, 4, 7)


def _car_bits(n: int, threads: int, model: str, cars: list[int]) -> list[str]:
    """A digest per car of its states, mean squares, lift-off times and applied actions over 150
    control steps of random actions, with unilateral tyres and a pothole (speeds 5-30 m/s)."""
    import hashlib

    from halfcar_gym.physics.simulator import HalfCarBatch

    b = HalfCarBatch(n, model=model, unilateral_tyres=True, max_lookahead=5.0, threads=threads,
                     events=[{"kind": "pothole", "at": 8.0}])
    b.reset(np.linspace(5.0, 30.0, 40)[cars], [np.random.default_rng(k) for k in cars])
    acts = np.random.default_rng(1).uniform(0.0, 1.5 if model == "semi-active" else 2e3, size=(150, 40, 2))[:, cars]
    digests = [hashlib.sha256() for _ in cars]
    for a in acts:
        ms = b.run(a, 10)
        for i in range(n):
            for arr in (b.state, ms, b.lift_off, b.applied):
                digests[i].update(arr[i].tobytes())
    return [d.hexdigest() for d in digests]


#: the same cars on 3 threads, in a fresh process with NUMBA_NUM_THREADS=3 (the machine may have fewer cores)
THREE_THREADS = """
import json, sys
sys.path.insert(0, {tests!r})
from test_reproducibility import _car_bits
print(json.dumps({{m: _car_bits(40, 3, m, list(range(40))) for m in ("semi-active", "active")}}))
"""


@pytest.mark.slow      # compiles the threaded kernel: 2-3 min on a new checkout, the default suite's longest test
def test_a_car_gives_the_same_bits_on_1_2_and_3_threads_and_alone():
    """The threaded kernel (40 cars split over 2 or 3 threads) and the serial one (one thread, and
    a car alone) give every car the same bits, both car models, with lift-off and a road event;
    so does the native vector env on 1 and 2 threads."""
    import json

    import gymnasium as gym
    import numba

    from halfcar_gym.physics.simulator import THREADED_MIN_CARS

    before = numba.get_num_threads()
    try:
        bits = {(m, t): _car_bits(40, t, m, list(range(40))) for m in ("semi-active", "active") for t in (1, 2)}
        alone = {m: [_car_bits(1, 1, m, [k])[0] for k in (0, 17, 39)] for m in ("semi-active", "active")}
        obs = []
        for threads in (1, 2):
            env = gym.make_vec("halfcar_gym/HalfCarMR-v0", num_envs=THREADED_MIN_CARS,
                               vectorization_mode="vector_entry_point", threads=threads)
            o, _ = env.reset(seed=3)
            for _ in range(20):
                o, *_ = env.step(np.full((THREADED_MIN_CARS, 2), 0.3))
            obs.append(o.tobytes())
    finally:
        numba.set_num_threads(before)
    env = dict(os.environ, NUMBA_NUM_THREADS="3", PYTHONPATH=str(ROOT))
    code = SOURCE_LAYOUT_PRELUDE + THREE_THREADS.format(tests=str(ROOT / "tests"))
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=900)
    assert run.returncode == 0, run.stderr[-3000:]
    three = json.loads(run.stdout.splitlines()[-1])
    for m in ("semi-active", "active"):
        assert bits[m, 1] == bits[m, 2] == three[m], m
        assert alone[m] == [bits[m, 1][k] for k in (0, 17, 39)], m
    assert obs[0] == obs[1]


@pytest.mark.parametrize("name", ["soft", "skyhook-continuous", "hinf-equivalent-preview", "hinf-active-preview"])
def test_the_same_road_gives_the_same_bits_in_batches_of_1_3_4_and_7(name):
    import gymnasium as gym

    env_id, kw = policy_env(name)
    runs = []
    for n in SIZES:
        env = gym.make(env_id, **kw)
        policy = registry.make(name, env)
        env.close()
        runs.append(evaluate(policy, 12.0, env_id=env_id, env_kwargs=kw, realizations=n, duration=0.5,
                             transient=0.1, seed=5))
    first = runs[0]
    for res in runs[1:]:
        assert res.J_per_road[0].tobytes() == first.J_per_road[0].tobytes()
        assert res.mean_squares[0].tobytes() == first.mean_squares[0].tobytes()
    for a, b in zip(runs[2].J_per_road, runs[3].J_per_road[:4]):      # roads 0-3 of 4 and of 7
        assert a.tobytes() == b.tobytes()


def test_fixed_order_products_agree_with_numpy_and_do_not_depend_on_the_rows():
    rng = np.random.default_rng(0)
    x, m = rng.standard_normal((7, 33)), rng.standard_normal((5, 33))
    full = matmul_rows(x, m)
    np.testing.assert_allclose(full, x @ m.T, rtol=1e-13, atol=1e-13)
    for n in (1, 2, 4):
        assert matmul_rows(x[:n], m).tobytes() == full[:n].tobytes()
    w = rng.random(33)
    s = weighted_sum(x, w)
    np.testing.assert_allclose(s, x @ w, rtol=1e-13, atol=1e-13)
    assert weighted_sum(x[:3], w).tobytes() == s[:3].tobytes()
    with pytest.raises(ValueError, match="matmul_rows"):
        matmul_rows(x, m.T)
