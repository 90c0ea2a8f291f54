"""H-infinity preview design (section 5): Riccati, LQ limit, preview kernel, closed-loop rms."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
import scipy.linalg as sla

from halfcar_gym.analysis.covariance import delayed_lyapunov
from halfcar_gym.analysis.linear import active_model
from halfcar_gym.analysis.montecarlo import rms_with_ci
from halfcar_gym.control import hinf
from halfcar_gym.physics.metrics import METRIC_NAMES, PAPER_WEIGHTS


@pytest.fixture(scope="module")
def design10():
    return hinf.design(10.0)


def _weighted_rows(model):
    """Eq. (26) output rows built here from the model's metric rows and the paper's rho."""
    idx = [model.output_index(k) for k in METRIC_NAMES]
    sq = np.sqrt([PAPER_WEIGHTS[k] for k in METRIC_NAMES])[:, None]
    return sq * model.C[idx], sq * model.D[idx]


def test_infinite_gamma_is_lqr():
    model = active_model(10.0)
    cz, dz = _weighted_rows(model)
    k_lqr, s_lqr, _ = control.lqr(model.F, model.G, cz.T @ cz, dz.T @ dz, cz.T @ dz)
    d = hinf.design(10.0, gamma=math.inf, with_filter=False)
    np.testing.assert_allclose(d.K, k_lqr, rtol=1e-6, atol=1e-6 * np.abs(k_lqr).max())
    np.testing.assert_allclose(d.S, s_lqr, rtol=1e-6, atol=1e-6 * np.abs(s_lqr).max())
    # a large finite bound approaches the LQ gain continuously
    big = hinf.design(10.0, gamma=1e4 * d.gamma_min, with_filter=False)
    assert np.abs(big.K - k_lqr).max() < 1e-3 * np.abs(k_lqr).max()


def test_discounted_design_is_lqr_of_the_shifted_plant_and_costs_on_the_real_one():
    """discount_rate beta: python-control's LQ gain for F - beta/2 I (the discounted index);
    the loop keeps the real F, and its undiscounted J is no lower than the undiscounted LQ's."""
    beta = 1.0
    model = active_model(10.0)
    cz, dz = _weighted_rows(model)
    k_ref, _, _ = control.lqr(model.F - 0.5 * beta * np.eye(model.n_states), model.G, cz.T @ cz, dz.T @ dz,
                              cz.T @ dz)
    d = hinf.design(10.0, gamma=math.inf, with_filter=False, discount_rate=beta)
    np.testing.assert_allclose(d.K, k_ref, rtol=1e-6, atol=1e-6 * np.abs(k_ref).max())
    np.testing.assert_allclose(d.Ac, model.F - model.G @ d.K)
    lq = hinf.design(10.0, gamma=math.inf, with_filter=False)
    j = [hinf.closed_loop_rms(c, 0.0, rear_preview=False, feedback="state").J for c in (lq, d)]
    assert j[1] > j[0]
    with pytest.raises(ValueError, match="discount_rate"):
        hinf.design(10.0, discount_rate=-1.0)


def test_riccati_residual_and_gamma_bisection(design10):
    d = design10
    m = d.model
    cz, dz = _weighted_rows(m)
    a, b, n = cz.T @ cz, dz.T @ dz, cz.T @ dz
    dd = np.column_stack([m.D1, m.D2])
    bi = np.linalg.inv(b)
    ab = m.F - m.G @ bi @ n.T
    g = d.gamma
    res = d.S @ ab + ab.T @ d.S - d.S @ (m.G @ bi @ m.G.T - dd @ dd.T / g**2) @ d.S + a - n @ bi @ n.T
    assert np.abs(res).max() < 1e-8 * np.abs(a).max()
    assert np.linalg.eigvalsh(d.S).min() > -1e-10 * np.abs(d.S).max()
    # worst-case closed loop stable; margin as documented
    assert np.linalg.eigvals(m.F - m.G @ d.K + dd @ dd.T @ d.S / g**2).real.max() < 0
    assert d.gamma == pytest.approx(1.1 * d.gamma_min)
    # bisection bracket: no admissible solution just below Gamma_min, one just above
    with pytest.raises(ValueError, match="gamma"):
        hinf.solve_control_riccati(m, 0.995 * d.gamma_min)
    hinf.solve_control_riccati(m, 1.005 * d.gamma_min)
    assert 1.0 < d.gamma_min < 100.0


def test_bad_arguments(design10):
    with pytest.raises(ValueError, match="adjoint"):
        hinf.design(10.0, adjoint="other")
    with pytest.raises(ValueError, match="margin"):
        hinf.design(10.0, margin=0.5)
    with pytest.raises(ValueError, match="preview_distance"):
        hinf.closed_loop_rms(design10, -1.0)
    with pytest.raises(ValueError, match="feedback"):
        hinf.closed_loop_rms(design10, 0.0, feedback="x")


def _kernel_exact(d, c, lo, hi, off, road_slope, road_offset):
    """-B^-1 G' int exp(Ac'(x/V + off)) S D_c (h'(x) + alpha h(x)) dx for h = offset + slope x,
    by closed forms of int exp(M x) dx and int x exp(M x) dx (block matrix exponential)."""
    m = d.model
    v = d.speed
    alpha = m.F[8, 8] / -v
    mm = d.Ac.T / v
    n = mm.shape[0]
    big = np.zeros((3 * n, 3 * n))
    big[:n, :n] = mm
    big[:n, n:2 * n] = np.eye(n)
    big[n:2 * n, 2 * n:] = np.eye(n)
    # expm of [[M, I, 0], [0, 0, I], [0, 0, 0]] * L gives int_0^L exp(M t) dt and int_0^L exp(M t)(L - t) dt
    length = hi - lo
    e = sla.expm(big * length)
    i0 = e[:n, n:2 * n]                      # int_0^L exp(M t) dt
    i1 = length * i0 - e[:n, 2 * n:]         # int_0^L t exp(M t) dt
    pre = sla.expm(mm * lo + d.Ac.T * off)
    sd = d.S @ (m.D1 if c == 0 else m.D2)
    # integrand with x = lo + t: h' + alpha h = slope + alpha (offset + slope lo) + alpha slope t
    c0 = road_slope + alpha * (road_offset + road_slope * lo)
    r = pre @ (c0 * i0 + alpha * road_slope * i1) @ sd
    _, dz = _weighted_rows(m)
    return -np.linalg.solve(dz.T @ dz, m.G.T @ r)


@pytest.mark.parametrize("rear_preview", [True, False])
def test_preview_kernel_exact_on_linear_roads(design10, rear_preview):
    d = design10
    pd = 4.0
    ff = d.feedforward(pd, rear_preview=rear_preview, spacing=0.3)
    x = ff.distances
    wb = d.wheelbase
    t2 = pd / d.speed + (d.model.delay if rear_preview else 0.0)
    for slope, offset in ((0.0, 0.01), (0.003, -0.002)):
        u = ff(offset + slope * x)
        exact = (_kernel_exact(d, 0, 0.0, pd, 0.0, slope, offset)
                 + _kernel_exact(d, 1, -wb, d.speed * t2 - wb, d.model.delay, slope, offset))
        np.testing.assert_allclose(u, exact, rtol=1e-5, atol=1e-7 * np.abs(exact).max())


@pytest.mark.parametrize("feedback", ["state", "filter"])
def test_frequency_domain_without_preview_matches_delay_lyapunov(design10, feedback):
    """tp = 0 and no wheelbase preview: the loop is rational plus the delay, exactly solvable."""
    r = hinf.closed_loop_rms(design10, 0.0, rear_preview=False, feedback=feedback,
                             measurement_noise=False, method="frequency")
    acl, bw1, bw2, _, _, cc, _ = hinf.loop_matrices(design10, feedback)
    p = delayed_lyapunov(acl, bw1, bw2, design10.model.noise_intensity, design10.model.delay)
    ms = np.einsum("ij,jk,ik->i", cc, p, cc)
    np.testing.assert_allclose(r.mean_square_road, ms, rtol=1e-6)


def test_measurement_noise_share_is_lyapunov(design10):
    with_n = hinf.closed_loop_rms(design10, 2.0)
    without = hinf.closed_loop_rms(design10, 2.0, measurement_noise=False)
    np.testing.assert_allclose(with_n.mean_square_road, without.mean_square_road)
    assert np.all(with_n.mean_square_noise > 0)
    assert with_n.J > without.J


def test_preview_lowers_J_and_longer_preview_never_raises_it():
    for speed in (5.0, 10.0, 15.0, 20.0):
        d = hinf.design(speed)
        none = hinf.closed_loop_rms(d, 0.0, rear_preview=False).J
        js = [hinf.closed_loop_rms(d, pd).J for pd in (0.0, 1.0, 2.0, 5.0, 10.0)]
        assert js[0] < none                                   # wheelbase preview alone helps
        assert js[-1] < js[0]                                 # look-ahead helps
        assert np.all(np.diff(js) <= 1e-9 * js[0]), (speed, js)


def _simulate(speed, preview_distance, control_period, seconds, cars, seed, noise, **design_kw):
    """Monte-Carlo of the sampled H-infinity loop (design ``hinf.design(speed, **design_kw)``) and its analysis."""
    from halfcar_gym.envs.vector import HalfCarActiveVectorEnv

    ones = {k: 1.0 for k in METRIC_NAMES}
    env = HalfCarActiveVectorEnv(num_envs=cars, max_episode_steps=None, speed=speed,
                                 control_period=control_period, force_max=1e5, preview_distance=5.0,
                                 preview_points=10, reward_weights=ones)
    d = hinf.design(speed, **design_kw)
    cfg = env.config
    ctl = hinf.SampledController(d, control_period, cars, preview_points=cfg.preview,
                                 preview_distance=preview_distance,
                                 noise_rng=np.random.default_rng(seed) if noise else None)
    obs, _ = env.reset(seed=seed)
    p = len(cfg.preview)
    transient = int(round(5.0 / control_period))
    steps = int(round(seconds / control_period))
    ms = np.zeros((cars, len(METRIC_NAMES)))
    for k in range(transient + steps):
        u = ctl(obs[:, :4], obs[:, -p:])
        obs, _, _, _, info = env.step(u / cfg.force_max)
        if k >= transient:
            ms += np.stack([info[name] for name in METRIC_NAMES], axis=1)
    rms, half = rms_with_ci(ms / steps)
    return rms, half, hinf.closed_loop_rms(d, preview_distance, measurement_noise=noise)


def _check_agreement(rms, half, ana):
    for i, name in enumerate(METRIC_NAMES):
        ref = ana.rms[name]
        assert abs(rms[i] - ref) <= 0.03 * ref + half[i], (name, rms[i], ref, half[i])


@pytest.mark.parametrize("speed", [10.0, 20.0])
def test_analytic_rms_matches_simulation_fast(speed):
    """Reduced variant: 8 cars x 25 s at the env's default 5 ms control period."""
    rms, half, ana = _simulate(speed, 5.0, 0.005, 25.0, 8, 11, noise=False)
    _check_agreement(rms, half, ana)


@pytest.mark.slow
@pytest.mark.parametrize("speed", [10.0, 20.0])
@pytest.mark.parametrize("noise", [False, True])
def test_analytic_rms_matches_simulation(speed, noise):
    rms, half, ana = _simulate(speed, 5.0, 0.001, 100.0, 12, 3, noise=noise)
    _check_agreement(rms, half, ana)
    rms, half, ana = _simulate(speed, 0.0, 0.001, 100.0, 12, 4, noise=noise)
    _check_agreement(rms, half, ana)


@pytest.mark.parametrize("pd, rear", [(0.0, False), (5.0, True)])
def test_closed_loop_psd_integrates_to_the_closed_loop_mean_square(pd, rear):
    """Figs. 18-19: the one-sided PSD over [0, inf) is the variance of closed_loop_rms."""
    ctrl = hinf.design(15.0)
    cl = hinf.closed_loop_rms(ctrl, pd, rear_preview=rear)
    w = np.concatenate([[0.0], np.logspace(-3, 4.7, 20_000)])      # dense: resolves every mode
    for name in ("heave_acc", "stroke_front"):
        psd = hinf.closed_loop_psd(ctrl, name, w, preview_distance=pd, rear_preview=rear)
        assert np.trapezoid(psd, w) == pytest.approx(cl.rms[name] ** 2, rel=2e-3)
