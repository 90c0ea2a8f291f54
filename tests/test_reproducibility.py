"""Bitwise reproducibility by construction: a car's numbers do not depend on its batch.

The k-th road of a cell is seeded by its index alone (``road_seeds``), the kernel integrates
each car on its own, and J and the mean squares are summed in a fixed order
(:mod:`halfcar_gym.support.reproducible`), so the same road run alone or among 2, 3 or 6 others gives
the same bits.
"""

import numpy as np
import pytest

from halfcar_gym import baselines
from halfcar_gym.evaluation.benchmark import policy_env
from halfcar_gym.evaluation.evaluate import evaluate
from halfcar_gym.support.reproducible import matmul_rows, weighted_sum

SIZES = (1, 3, 4, 7)


@pytest.mark.parametrize("name", ["soft", "skyhook-continuous", "hinf-equivalent-preview", "hinf-active-preview"])
def test_the_same_road_gives_the_same_bits_in_batches_of_1_3_4_and_7(name):
    import gymnasium as gym

    env_id, kw = policy_env(name)
    runs = []
    for n in SIZES:
        env = gym.make(env_id, **kw)
        policy = baselines.make(name, env)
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
