"""Road generators against closed-form statistics of Eq. (1) (fixed seeds, derived tolerances).

Facts used (independent of the code under test):
* the OU road has ``E[h(x) h(x + d)] = sigma^2 exp(-alpha_r |d|)`` and is Gaussian, so by
  Isserlis' theorem ``Cov(h_i h_{i+m}, h_j h_{j+m}) = r(i-j)^2 + r(i-j+m) r(i-j-m)``;
* its one-sided PSD per cycle m^-1 is ``G(n) = 4 sigma^2 alpha_r / (alpha_r^2 + (2 pi n)^2)``
  (Fourier transform of r), and in time at speed V, from Eq. (1) itself,
  ``G_t(f) = 2 * 2 pi * S_h(2 pi f)`` per Hz;
* a Welch estimate of a Gaussian process is ``E[P] chi2_nu / nu`` per frequency, with
  ``nu = 2 K / (1 + 2 c (K - 1) / K)`` for K segments whose overlap correlation is c.
  A random-phase sum of cosines has a smaller fourth moment than a Gaussian
  (``E|sum a_k e^(i phi_k)|^4 = 2 (sum a_k^2)^2 - sum a_k^4``), so the same tolerance is
  conservative for :class:`CosineRoad`.
"""

import math
import time

import numpy as np
import pytest
from scipy.signal import get_window, welch
from scipy.stats import chi2, t

from halfcar_gym.physics.params import ISO8608_CLASSES, RoadParams
from halfcar_gym.physics.road import ROAD_SOURCES, CosineRoad, OURoad, ou_profile, profile_at, wheel_inputs

ROAD = RoadParams()            # paper: alpha_r = 0.45 rad/m, sigma^2 = 3e-4 m^2
A, S2 = ROAD.alpha_r, ROAD.variance
Z = 4.5                        # two-sided normal quantile, p = 7e-6 per check


def g_space(f):
    """One-sided PSD of the OU road per cycle m^-1 [m^3] (transform of sigma^2 exp(-alpha |d|))."""
    return 4.0 * S2 * A / (A * A + (2.0 * math.pi * f) ** 2)


def s_eq1(omega, speed):
    """Eq. (1): two-sided temporal PSD at speed V [m^2 s rad^-1]."""
    return S2 / math.pi * A * speed / (omega ** 2 + (A * speed) ** 2)


def lagged_product_var(n, rho, m):
    """Var of ``mean_i h_i h_{i+m}`` over ``n`` products of a Gaussian AR(1) (sigma^2 = S2)."""
    lmax = min(n - 1, m + int(60.0 / -math.log(rho)) + 1)
    l = np.arange(-lmax, lmax + 1)
    r = lambda k: rho ** np.abs(k)                     # noqa: E731
    terms = (n - np.abs(l)) * (r(l) ** 2 + r(l + m) * r(l - m))
    return S2 * S2 * terms.sum() / n ** 2


def welch_setup(n, nperseg):
    """(K segments, equivalent chi-square dof, adjacent-bin correlations) for Hann, 50% overlap."""
    w = get_window("hann", nperseg)
    hop = nperseg // 2
    k = (n - nperseg) // hop + 1
    c = (np.sum(w[:hop] * w[hop:]) / np.sum(w * w)) ** 2
    nu = 2.0 * k / (1.0 + 2.0 * c * (k - 1) / k)
    m = np.arange(nperseg)
    bins = [abs(np.sum(w * w * np.exp(2j * math.pi * j * m / nperseg))) ** 2 / np.sum(w * w) ** 2
            for j in (1, 2, 3)]
    return k, nu, bins


def expected_welch(nperseg, dx, acov):
    """Exact E[Welch] (scipy 'density', one-sided) for a sequence with autocovariance acov(lag)."""
    w = get_window("hann", nperseg)
    ww = np.correlate(w, w, "full")
    lag = np.arange(-(nperseg - 1), nperseg)
    f = np.fft.rfftfreq(nperseg, dx)
    e = 2.0 * dx / np.sum(w * w) * (np.cos(2.0 * math.pi * np.outer(f, lag) * dx) @ (acov(lag) * ww))
    return f, e


def chi2_band(nu, n_bins, p_family=1e-3):
    """Per-bin ratio interval [lo, hi] for P / E[P] with a Bonferroni family-wise level."""
    q = p_family / (2 * n_bins)
    return chi2.ppf(q, nu) / nu, chi2.ppf(1 - q, nu) / nu


# ---------------------------------------------------------------- OU road
def test_ou_sample_variance_matches_sigma2():
    n, dx = 2 ** 20, 0.1
    rho = math.exp(-A * dx)
    src = OURoad(ROAD, dx)
    src.start(np.random.default_rng(11))
    h = src.take(n)
    sd = math.sqrt(lagged_product_var(n, rho, 0))
    assert sd / S2 < 0.01                              # the test resolves 1 % of sigma^2
    assert abs(np.mean(h * h) - S2) < Z * sd


@pytest.mark.parametrize("d", [0.5, 1.0, 2.0, 4.0])
def test_ou_autocorrelation_matches_exponential(d):
    n, dx = 2 ** 20, 0.1
    m = int(round(d / dx))
    rho = math.exp(-A * dx)
    src = OURoad(ROAD, dx)
    src.start(np.random.default_rng(12))
    h = src.take(n)
    est = np.mean(h[:-m] * h[m:])
    sd = math.sqrt(lagged_product_var(n - m, rho, m))
    assert abs(est - S2 * math.exp(-A * d)) < Z * sd


def test_ou_welch_psd_matches_eq1_space_and_time():
    n, dx, nper, speed = 2 ** 18, 0.05, 1024, 10.0
    rho = math.exp(-A * dx)
    src = OURoad(ROAD, dx)
    src.start(np.random.default_rng(13))
    h = src.take(n)
    k, nu, bin_corr = welch_setup(n, nper)
    f, p = welch(h, fs=1.0 / dx, window="hann", nperseg=nper, noverlap=nper // 2, detrend=False)
    f_e, e = expected_welch(nper, dx, lambda l: S2 * rho ** np.abs(l))
    assert np.allclose(f, f_e)

    # 1) every bin but DC and Nyquist against the exact expectation (window and aliasing included)
    sel = slice(1, -1)
    ratio = p[sel] / e[sel]
    lo, hi = chi2_band(nu, ratio.size)
    assert np.all((ratio > lo) & (ratio < hi))
    se_mean = math.sqrt(2.0 / nu * (1.0 + 2.0 * sum(bin_corr)) / ratio.size)
    assert abs(ratio.mean() - 1.0) < Z * se_mean

    # 2) directly against Eq. (1) where the grid resolves it: from 5 bins (leakage) to fs / 16
    #    (aliasing); there the window-and-grid bias |E[P] / G - 1| is below 2 %, checked here
    band = (f >= 5.0 / (nper * dx)) & (f <= 1.0 / (16.0 * dx))
    bias = 0.02
    assert band.sum() > 50 and np.all(np.abs(e[band] / g_space(f[band]) - 1.0) < bias)
    lo, hi = chi2_band(nu, band.sum())
    r_space = p[band] / g_space(f[band])
    assert np.all((r_space > lo * (1 - bias)) & (r_space < hi * (1 + bias)))

    # 3) the same samples read in time at speed V (grid spacing dx / V seconds) against Eq. (1)
    ft, pt = welch(h, fs=speed / dx, window="hann", nperseg=nper, noverlap=nper // 2, detrend=False)
    g_time = 2.0 * 2.0 * math.pi * s_eq1(2.0 * math.pi * ft[band], speed)
    r_time = pt[band] / g_time
    assert np.all((r_time > lo * (1 - bias)) & (r_time < hi * (1 + bias)))


def test_ou_chunks_continue_one_long_take():
    dx, n = 0.2, 5000
    long = OURoad(ROAD, dx)
    long.start(np.random.default_rng(14))
    whole = long.take(n)
    chunked = OURoad(ROAD, dx)
    chunked.start(np.random.default_rng(14))
    sizes = [1, 2, 5, 100, 1000]
    parts = [chunked.take(s) for s in sizes] + [chunked.take(n - sum(sizes))]
    np.testing.assert_allclose(np.concatenate(parts), whole, rtol=0, atol=1e-14)


def test_ou_single_sample_chunks_are_an_exact_ar1():
    """take(1) repeatedly: every step crosses a chunk boundary; lag-0 and lag-1 moments exact."""
    dx = math.log(2.0) / A             # rho = 1/2, so the lag-1 moment is sensitive
    n = 20000
    src = OURoad(ROAD, dx)
    src.start(np.random.default_rng(15))
    h = np.array([src.take(1)[0] for _ in range(n)])
    rho = 0.5
    assert abs(np.mean(h * h) - S2) < Z * math.sqrt(lagged_product_var(n, rho, 0))
    lag1 = np.mean(h[:-1] * h[1:])
    assert abs(lag1 - S2 * rho) < Z * math.sqrt(lagged_product_var(n - 1, rho, 1))
    # innovations h[k+1] - rho h[k] are uncorrelated with h[k] (variance S2^2 (1 - rho^2) / n)
    innov = h[1:] - rho * h[:-1]
    assert abs(np.mean(innov * h[:-1])) < Z * S2 * math.sqrt((1 - rho ** 2) / (n - 1))


# ---------------------------------------------------------------- cosine road
def test_cosine_variance_matches_band_limited_integral():
    """Ensemble variance = int_0^kappa_u G(kappa) dkappa = (2 sigma^2 / pi) arctan(kappa_u / alpha)."""
    src = CosineRoad(ROAD, 0.02)
    target = 2.0 * S2 / math.pi * math.atan(src.wavenumber_upper / A)
    assert 0.99 * S2 < target < S2                     # 99.5 % of sigma^2 below 20 pi rad/m
    msq = []
    for seed in range(8):
        src.start(np.random.default_rng(100 + seed))
        h = src.take(100_000)
        msq.append(np.mean(h * h))
    msq = np.array(msq)
    se = msq.std(ddof=1) / math.sqrt(msq.size)
    assert abs(msq.mean() - target) < t.ppf(1 - 1e-4, msq.size - 1) * se
    assert abs(msq.mean() - target) < 0.005 * target


def test_cosine_welch_psd_matches_eq1_in_space():
    n, dx, nper = 2 ** 18, 0.02, 1024
    src = CosineRoad(ROAD, dx)
    src.start(np.random.default_rng(21))
    h = src.take(n)
    _, nu, _ = welch_setup(n, nper)
    f, p = welch(h, fs=1.0 / dx, window="hann", nperseg=nper, noverlap=nper // 2, detrend=False)
    # from 5 bins up to half the cut-off kappa_u / (2 pi) = 10 cycle/m
    band = (f >= 5.0 / (nper * dx)) & (f <= src.wavenumber_upper / (4.0 * math.pi))
    lo, hi = chi2_band(nu, band.sum())
    ratio = p[band] / g_space(f[band])
    bias = 0.02                                        # window leakage, as for the OU road
    assert band.sum() > 50 and np.all((ratio > lo * (1 - bias)) & (ratio < hi * (1 + bias)))


def test_cosine_paper_settings_at_speed_match_eq1_in_time():
    """``at_speed``: omega_u = 2 pi 100 rad/s, N = 1000, read in time at V = 10 m/s."""
    speed, dt, n, nper = 10.0, 2e-3, 2 ** 18, 1024
    src = CosineRoad.at_speed(ROAD, speed * dt, speed)
    assert src.wavenumber_upper == pytest.approx(2 * math.pi * 100 / speed)
    assert src.n_terms == 1000
    src.start(np.random.default_rng(22))
    h = src.take(n)
    _, nu, _ = welch_setup(n, nper)
    f, p = welch(h, fs=1.0 / dt, window="hann", nperseg=nper, noverlap=nper // 2, detrend=False)
    band = (f >= 5.0 / (nper * dt)) & (f <= 50.0)       # 5 bins to half of 100 Hz
    lo, hi = chi2_band(nu, band.sum())
    ratio = p[band] / (4.0 * math.pi * s_eq1(2.0 * math.pi * f[band], speed))
    assert band.sum() > 50 and np.all((ratio > lo * 0.98) & (ratio < hi * 1.02))


def test_cosine_chunks_continue_one_long_take_and_is_fast():
    dx, n = 0.01, 200_000
    src = CosineRoad(ROAD, dx)
    src.start(np.random.default_rng(23))
    src.take(10)                                       # compile outside the timing
    src.start(np.random.default_rng(23))
    t0 = time.perf_counter()
    whole = src.take(n)
    elapsed = time.perf_counter() - t0
    assert elapsed < 1.0
    src.start(np.random.default_rng(23))
    sizes = [1, 3, 255, 257, 4096]
    parts = [src.take(s) for s in sizes] + [src.take(n - sum(sizes))]
    np.testing.assert_allclose(np.concatenate(parts), whole, rtol=0, atol=1e-11 * math.sqrt(S2))
    # a few samples against the direct sum of Eq. (43)'s terms
    x = np.array([0.0, 0.37, 1234.56, 1999.99])
    idx = np.round(x / dx).astype(int)
    direct = np.cos(np.outer(idx * dx, src._k) + src._phi) @ src.amplitudes
    np.testing.assert_allclose(whole[idx], direct, rtol=0, atol=1e-11 * math.sqrt(S2))


def test_sources_registered():
    assert ROAD_SOURCES["ou"] is OURoad and ROAD_SOURCES["cosine"] is CosineRoad
    for cls in ROAD_SOURCES.values():
        src = cls(ROAD, 0.005)                         # the simulator's call: (road, V dt)
        src.start(np.random.default_rng(0))
        assert src.take(300).shape == (300,)


# ---------------------------------------------------------------- profile read-out, wheels
def test_profile_at_is_linear_interpolation():
    rng = np.random.default_rng(3)
    dx = 0.07
    prof = rng.standard_normal(400)
    x = rng.uniform(0.0, 399 * dx, 1000)
    x[:2] = [0.0, 399 * dx]
    np.testing.assert_allclose(profile_at(prof, dx, x), np.interp(x, np.arange(400) * dx, prof),
                               rtol=0, atol=1e-12)
    line = 0.3 - 0.02 * np.arange(400) * dx            # a linear profile is reproduced exactly
    np.testing.assert_allclose(profile_at(line, dx, x), 0.3 - 0.02 * x, rtol=0, atol=1e-14)


def test_rear_wheel_lags_front_by_wheelbase():
    dx, speed, wb = 0.005, 12.0, 1.011 + 1.803
    src = OURoad(ROAD, dx)
    src.start(np.random.default_rng(4))
    prof = src.take(4000)
    t = np.arange(0.0, 1.0, 1e-3)                      # front wheel from 5 m, at 12 m/s
    front, rear = wheel_inputs(prof, dx, 5.0 + speed * t, wb)
    delay = wb / speed
    # rear(t) = front(t - t_w): read the front at positions 5 + V (t - t_w)
    front_delayed, _ = wheel_inputs(prof, dx, 5.0 + speed * (t - delay), 0.0)
    np.testing.assert_allclose(rear, front_delayed, rtol=0, atol=1e-12 * math.sqrt(S2))
    assert not np.allclose(rear, front)


# ---------------------------------------------------------------- ISO 8608
def test_iso8608_classes_step_by_four_and_class_d_holds_paper_road():
    classes = "ABCDEF"                                 # G and H are refused (ISO8608_REFUSED)
    v = np.array([RoadParams.iso8608(c).variance for c in classes])
    np.testing.assert_allclose(v[1:] / v[:-1], 4.0, rtol=1e-12)
    n0 = 0.1
    for c in classes:                                  # the class's geometric mean at n0
        assert g_space(n0) * RoadParams.iso8608(c).variance / S2 == pytest.approx(ISO8608_CLASSES[c])
    gd = ISO8608_CLASSES["D"]
    # class D spans G_d(n0) in [gd / 2, 2 gd] = [512e-6, 2048e-6] m^3; the paper's road lies inside
    assert gd == pytest.approx(1024e-6)
    assert gd / 2 < g_space(n0) < 2 * gd
    assert RoadParams.iso8608("c").variance < S2 < RoadParams.iso8608("E").variance


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize("dx", [0.0, -0.1, float("nan")])
def test_bad_dx_raises_naming_it(dx):
    for make in (lambda: OURoad(ROAD, dx), lambda: CosineRoad(ROAD, dx),
                 lambda: ou_profile(np.random.default_rng(0), 10, dx, ROAD),
                 lambda: profile_at(np.zeros(5), dx, [0.0])):
        with pytest.raises(ValueError, match="dx"):
            make()


def test_bad_inputs_raise_naming_argument():
    with pytest.raises(ValueError, match="road_class"):
        RoadParams.iso8608("Z")
    with pytest.raises(ValueError, match="n_terms"):
        CosineRoad(ROAD, 0.01, n_terms=0)
    with pytest.raises(ValueError, match="wavenumber_upper"):
        CosineRoad(ROAD, 0.01, wavenumber_upper=-1.0)
    with pytest.raises(ValueError, match="speed"):
        CosineRoad.at_speed(ROAD, 0.01, 0.0)
    with pytest.raises(ValueError, match="positions"):
        profile_at(np.zeros(5), 0.1, [0.5])
    with pytest.raises(ValueError, match="wheelbase"):
        wheel_inputs(np.zeros(5), 0.1, [0.3], -1.0)
