"""Sampled-data pieces of the controllers against closed forms and their definitions."""

import math

import numpy as np
import pytest

from halfcar_gym.control.sampling import advance_history, interpolation_row, preview_tracks, zero_order_hold


def test_zero_order_hold_of_a_double_integrator_and_a_first_order_lag():
    dt = 0.02
    phi, gam = zero_order_hold(np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]), dt)
    assert np.allclose(phi, [[1.0, dt], [0.0, 1.0]], rtol=0, atol=1e-15)
    assert np.allclose(gam, [[dt * dt / 2], [dt]], rtol=1e-13, atol=0)
    k, b = 7.0, 3.0
    phi, gam = zero_order_hold(np.array([[-k]]), np.array([[b]]), dt)
    assert phi[0, 0] == pytest.approx(math.exp(-k * dt), rel=1e-14)
    assert gam[0, 0] == pytest.approx(b * -math.expm1(-k * dt) / k, rel=1e-13)


def test_zero_order_hold_input_matrix_is_the_integral_of_the_state_transition():
    """For an invertible a, Gamma = a^-1 (Phi - I) b."""
    rng = np.random.default_rng(0)
    a = rng.normal(size=(5, 5)) - 3.0 * np.eye(5)
    b = rng.normal(size=(5, 2))
    phi, gam = zero_order_hold(a, b, 0.05)
    assert np.allclose(gam, np.linalg.solve(a, (phi - np.eye(5)) @ b), rtol=1e-10, atol=1e-13)


def test_interpolation_row_is_exact_on_a_linear_road():
    x = np.array([-2.8, -1.0, 0.0, 0.4, 2.5, 5.0])
    road = 0.01 - 0.003 * x
    for at in (-2.8, -2.0, 0.0, 0.1, 5.0, 5.5):
        row = interpolation_row(x, at)
        assert row.sum() == pytest.approx(1.0, abs=1e-15) and np.count_nonzero(row) <= 2
        assert row @ road == pytest.approx(0.01 - 0.003 * at, abs=1e-15)


def test_history_holds_each_reading_at_its_age_and_only_for_its_rows():
    n, steps, points = 3, 4, 2
    history = np.full((n, steps, points), np.nan)
    readings = [np.arange(n * points, dtype=float).reshape(n, points) + 10.0 * k for k in range(6)]
    advance_history(history, None, readings[0], np.ones(n, dtype=bool))
    assert np.all(history == readings[0][:, None, :])          # a fresh car has its reading at every age
    for k in range(1, 6):
        flat = advance_history(history, None, readings[k], np.zeros(n, dtype=bool))
    for m in range(steps):
        assert np.array_equal(history[:, m], readings[5 - m])  # read m periods ago
    assert np.array_equal(flat, history.reshape(n, -1))
    before = history.copy()
    flat = advance_history(history, np.array([2, 0]), readings[0][[2, 0]] + 1.0, np.array([False, True]))
    assert np.array_equal(history[1], before[1])                 # other cars untouched
    assert np.array_equal(history[0], np.broadcast_to(readings[0][0] + 1.0, (steps, points)))
    assert np.array_equal(history[2, 0], readings[0][2] + 1.0)
    assert np.array_equal(history[2, 1:], before[2, :-1])
    assert np.array_equal(flat, history[[2, 0]].reshape(2, -1))


def test_preview_tracks_place_past_readings_where_the_car_has_moved_them():
    pts, step, wb = np.array([1.0, 2.0, 5.0]), 0.3, 2.8
    x, m, j = preview_tracks(pts, step, wb, 5.0)
    assert np.allclose(x, pts[j] - m * step, rtol=0, atol=1e-12)
    assert np.all(np.diff(x) > 0) and x[0] <= -wb and x[-1] == 5.0
    assert np.all(x[j > 0] > pts[j[j > 0] - 1])                 # each point from the nearest reading ahead
    with pytest.raises(ValueError, match="preview_distance"):
        preview_tracks(pts, step, wb, 6.0)
    with pytest.raises(ValueError, match="preview_points"):
        preview_tracks([2.0, 1.0], step, wb, 1.0)
