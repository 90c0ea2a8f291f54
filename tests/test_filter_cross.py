"""The filter of Eq. (35) with the wheelbase-delay cross terms (and Appendix C's P1, P2)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.integrate import quad_vec
from test_hinf import _check_agreement, _simulate

from halfcar_gym.analysis.covariance import delayed_lyapunov
from halfcar_gym.control import hinf
from halfcar_gym.control.hinf.synthesis import _integral_exp_sandwich


@pytest.fixture(scope="module")
def design12():
    return hinf.design(12.0)


def test_sandwich_integral_matches_quadrature(design12):
    """int_0^T exp(A s) M exp(B s) ds by the Kronecker sum against adaptive quadrature."""
    m = design12.model
    a, b = m.F - m.G @ design12.K, design12.Ac.T
    mm = -m.G @ np.linalg.solve(design12.index.B, m.G.T)
    t = 0.4
    ref, err = quad_vec(lambda s: sla.expm(a * s) @ mm @ sla.expm(b * s), 0.0, t, epsabs=1e-12, epsrel=1e-10)
    got = _integral_exp_sandwich(a, mm, b, t)
    assert np.allclose(got, ref, rtol=1e-7, atol=1e-9 * np.abs(ref).max())


@pytest.mark.parametrize("speed", [4.0, 12.0, 24.0])
def test_delayed_noise_term_gives_the_exact_covariance_without_preview(speed):
    """Lyapunov equation with the delayed term = exact delayed covariance (covariance.py) = the
    frequency-domain rms of the state-feedback loop (three methods)."""
    c = hinf.design(speed, with_filter=False)
    m = c.model
    acl = m.F - m.G @ c.K
    q = hinf.delayed_noise_term(m, c.K, c.S, c.Ac, c.index.B, 0.0, False)
    p = sla.solve_continuous_lyapunov(acl, -q)
    exact = delayed_lyapunov(acl, m.D1, m.D2, m.noise_intensity, m.delay)
    assert np.allclose(p, exact, rtol=1e-8, atol=1e-10 * np.abs(exact).max())
    cl = hinf.closed_loop_rms(c, 0.0, rear_preview=False, feedback="state", method="frequency")
    for name in ("stroke_front", "stroke_rear", "tire_front", "tire_rear"):
        row = m.C[m.output_index(name)]
        assert np.sqrt(row @ p @ row) == pytest.approx(cl.rms[name], rel=1e-4)


def test_delayed_filter_differs_from_the_independent_one_and_stabilises(design12):
    ind = hinf.design(12.0, filter_noise="independent")
    f, g = design12.filter, ind.filter
    assert f.noise_model == "delayed" and g.noise_model == "independent"
    assert not np.allclose(f.L, g.L, rtol=1e-3)
    m = design12.model
    assert np.linalg.eigvals(m.F - f.L @ f.Cm).real.max() < 0
    # the filter without the cross terms is the old design, P >= 0
    assert np.linalg.eigvalsh(g.P).min() > -1e-10 * np.abs(g.P).max()


def test_appendix_c_terms_leave_eq35_without_solution():
    """With Appendix C's P1, P2 the noise term is indefinite and the design says so, naming
    the option; they also miss the preview's coloured input (the state covariance differs)."""
    with pytest.raises(ValueError, match="filter_noise='appendix-c'"):
        hinf.design(10.0, filter_noise="appendix-c", filter_preview=(5.0, True))
    c = hinf.design(10.0, with_filter=False)
    m = c.model
    q = hinf.delayed_noise_term(m, c.K, c.S, c.Ac, c.index.B, 5.0, True)
    p = sla.solve_continuous_lyapunov(m.F - m.G @ c.K, -q)
    cl = hinf.closed_loop_rms(c, 5.0, rear_preview=True, feedback="state")
    row = m.C[m.output_index("stroke_front")]
    assert abs(np.sqrt(row @ p @ row) / cl.rms["stroke_front"] - 1) > 0.05


def test_bad_filter_noise_is_named():
    with pytest.raises(ValueError, match="filter_noise must be one of"):
        hinf.design(10.0, filter_noise="correlated")


@pytest.mark.parametrize("filter_noise", ["delayed", "independent"])
def test_closed_loop_rms_matches_monte_carlo_fast(filter_noise):
    """The loop with each filter on the delayed road: 8 cars x 25 s at 5 ms, the analysis inside the
    Monte-Carlo interval (Student t on the cars) plus 3 % for the sampled controller."""
    rms, half, ana = _simulate(20.0, 5.0, 0.005, 25.0, 8, 21, noise=False, filter_noise=filter_noise)
    _check_agreement(rms, half, ana)


@pytest.mark.slow
@pytest.mark.parametrize("speed", [10.0, 20.0])
def test_closed_loop_rms_matches_monte_carlo_with_noise(speed):
    for pd in (0.0, 5.0):
        rms, half, ana = _simulate(speed, pd, 0.001, 100.0, 12, 5, noise=True)
        _check_agreement(rms, half, ana)


def test_an_unsolvable_filter_names_its_cause():
    """At R = 1e-4 and 20 m/s the delayed cross terms leave Eq. (35) without a solution at any
    bound: the error says so (the Hamiltonian on the imaginary axis) and names the way out, which
    works."""
    from halfcar_gym.control.hinf import synthesis

    with pytest.raises(ValueError, match=r"R = 0\.0001.*20 m/s.*not even Gamma = inf.*imaginary axis.*independent"):
        synthesis.design(20.0, noise=1e-4)
    assert synthesis.design(20.0, noise=1e-4, filter_noise="independent").filter is not None
