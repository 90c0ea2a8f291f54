"""Two-track roads: the isotropic coherence against its definition, its limits, and the drawn tracks."""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from halfcar_gym.physics.params import RoadParams
from halfcar_gym.physics.road import LOG_WAVENUMBER_LOWER, OURoad
from halfcar_gym.physics.tracks import TwoTrackRoad, isotropic_coherence, isotropic_cross_covariance

ROAD = RoadParams()


@pytest.mark.parametrize("kappa", [0.0, 0.3, 2.0, 8.0])
@pytest.mark.parametrize("width", [0.5, 1.5])
def test_the_coherence_is_the_fourier_transform_of_the_isotropic_correlation(kappa, width):
    """Second method: S_LR(kappa) = 1/pi int_0^inf sigma^2 exp(-alpha sqrt(d^2 + B^2)) cos(kappa d) dd by
    quadrature, over the one-track S(kappa) = sigma^2 alpha / (pi (alpha^2 + kappa^2))."""
    a, s2 = ROAD.alpha_r, ROAD.variance
    end = 100.0                                   # exp(-alpha d) < 3e-20 beyond
    cross = quad(lambda d: math.exp(-a * math.hypot(d, width)), 0.0, end, weight="cos", wvar=kappa,
                 epsabs=1e-14, epsrel=1e-11, limit=500)[0]
    cross *= s2 / math.pi
    auto = s2 * a / (math.pi * (a * a + kappa * kappa))
    assert isotropic_coherence(kappa, width, ROAD) == pytest.approx(cross / auto, rel=1e-7)


def test_the_coherence_limits_are_the_identical_and_the_independent_tracks():
    k = np.linspace(0.0, 60.0, 200)
    assert np.all(isotropic_coherence(k, 0.0, ROAD) == 1.0)
    assert np.all(np.abs(isotropic_coherence(k, 1e-9, ROAD) - 1.0) < 1e-12)
    assert np.all(isotropic_coherence(k, 200.0, ROAD) < 1e-30)
    g = isotropic_coherence(k, 1.5, ROAD)
    assert np.all((g > 0) & (g <= 1)) and np.all(np.diff(g) < 0)       # shorter waves, less alike


def test_the_identical_and_independent_tracks():
    dx = 0.01
    same = TwoTrackRoad(ROAD, dx, "identical")
    same.start(np.random.default_rng(4))
    h = same.take(500)
    assert np.array_equal(h[0], h[1])
    ind = TwoTrackRoad(ROAD, dx, "independent")
    ind.start(np.random.default_rng(4))
    one = OURoad(ROAD, dx)
    one.start(np.random.default_rng(4))
    h2 = ind.take(500)
    assert np.array_equal(h2[0], one.take(500))            # the left track is the one-track road
    assert not np.allclose(h2[0], h2[1])


def test_the_drawn_isotropic_tracks_have_the_isotropic_cross_covariance():
    """Averaged over 300 independent roads (fixed seeds), L(x) R(x + d) estimates
    sigma^2 exp(-alpha sqrt(d^2 + B^2)); the tolerance is 4 standard errors of that mean, plus the
    cosine sums' truncation above the largest wavenumber (their variance falls short of sigma^2 by
    (2 sigma^2 / pi) arctan(alpha / kappa_u))."""
    dx, width = 0.05, 1.5
    lags = np.array([0.0, 1.0, 4.0])
    shift = np.round(lags / dx).astype(int)
    estimates = []
    for seed in range(300):
        src = TwoTrackRoad(ROAD, dx, "isotropic", width)
        src.start(np.random.default_rng(seed))
        h = src.take(400)
        estimates.append([np.mean(h[0, : 200] * h[1, s: s + 200]) for s in shift])
    e = np.array(estimates)
    mean, se = e.mean(axis=0), e.std(axis=0, ddof=1) / math.sqrt(len(e))
    ku = TwoTrackRoad(ROAD, dx, "isotropic", width)._left.wavenumber_upper
    tail = 2 * ROAD.variance / math.pi * (math.atan(LOG_WAVENUMBER_LOWER / ROAD.alpha_r) + math.atan(ROAD.alpha_r / ku))
    expected = isotropic_cross_covariance(lags, width, ROAD)
    assert np.all(np.abs(mean - expected) <= 4 * se + tail), (mean, expected, se)


def test_bad_tracks_are_refused_by_name():
    with pytest.raises(ValueError, match="tracks"):
        TwoTrackRoad(ROAD, 0.01, "mirrored")
    with pytest.raises(ValueError, match="track_width"):
        TwoTrackRoad(ROAD, 0.01, "isotropic", -1.0)
