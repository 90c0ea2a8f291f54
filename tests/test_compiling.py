"""The compile notice: one line on stderr when a first kernel call runs long, once per process."""

import time

from halfcar_gym.support import compiling


def test_a_long_first_call_says_so_once_and_a_short_one_says_nothing(monkeypatch, capsys):
    monkeypatch.setattr(compiling, "NOTICE_AFTER", 0.05)
    monkeypatch.setattr(compiling, "_said", type(compiling._said)())
    monkeypatch.setattr(compiling, "_ready", set())

    def quick(x):
        return x + 1

    def slow(x):
        time.sleep(0.3)
        return 2 * x

    assert compiling.first_call(quick, 1) == 2
    time.sleep(0.1)
    assert capsys.readouterr().err == ""                   # fast: no notice
    assert compiling.first_call(slow, 2) == 4
    assert compiling.first_call(lambda: time.sleep(0.3)) is None
    assert capsys.readouterr().err == compiling.NOTICE + "\n"     # once, however many compile
    assert compiling.ready(quick) and compiling.ready(slow)


def test_the_environments_call_their_kernels_through_the_notice(monkeypatch):
    """A fresh process's first step goes through first_call (every kernel), later steps do not."""
    import gymnasium as gym
    import numpy as np

    import halfcar_gym  # noqa: F401

    calls = []
    first = compiling.first_call
    monkeypatch.setattr(compiling, "_ready", set())
    monkeypatch.setattr(compiling, "first_call", lambda k, *a: calls.append(k) or first(k, *a))
    env = gym.make("halfcar_gym/HalfCarMR-v0")
    env.reset(seed=0)
    env.step(np.zeros(2))
    n = len(calls)
    assert n >= 2                                          # the observer and the integrator
    env.step(np.zeros(2))
    assert len(calls) == n
