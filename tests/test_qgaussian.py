"""The Tsallis q-Gaussian of eqs. 6-8: normalised, Gaussian at q = 1, Student-t for 1 < q < 3."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate, stats

from mlauvv.errors import ConfigError, InputError
from mlauvv.framework.core import qgaussian as qg


@pytest.mark.parametrize("q", [0.0, 0.3, 0.9, 0.999, 1.0, 1.001, 1.5, 2.0, 2.57, 2.9])
@pytest.mark.parametrize("sigma", [0.5, 3.0])
def test_density_integrates_to_one(q, sigma):
    half = qg.support_halfwidth(q, sigma)
    if math.isfinite(half):
        total, _ = integrate.quad(lambda x: float(qg.pdf(x, q, sigma)), -half, half, limit=200)
    else:
        total, _ = integrate.quad(lambda x: float(qg.pdf(x, q, sigma)), -np.inf, np.inf, limit=400)
    assert total == pytest.approx(1.0, abs=2e-6)


def test_q_one_is_the_gaussian_of_eq7():
    x = np.linspace(-8, 8, 101)
    np.testing.assert_allclose(qg.pdf(x, 1.0, 2.0), stats.norm.pdf(x, scale=2.0), rtol=1e-12)


def test_continuous_through_q_one():
    x = np.linspace(-4, 4, 41)
    g = qg.pdf(x, 1.0)
    # The first-order difference is ~ (q - 1) x^4 / 4: 6e-4 at |x| = 4 for |q - 1| = 1e-5.
    np.testing.assert_allclose(qg.pdf(x, 1.0 + 1e-5), g, rtol=1e-3)
    np.testing.assert_allclose(qg.pdf(x, 1.0 - 1e-5), g, rtol=1e-3)


@pytest.mark.parametrize("q", [1.1, 1.5, 2.0, 2.57, 2.95])
def test_heavy_tailed_branch_is_student_t(q):
    nu = (3.0 - q) / (q - 1.0)
    x = np.linspace(-30, 30, 121)
    np.testing.assert_allclose(
        qg.logpdf(x, q, 1.7), stats.t.logpdf(x, df=nu, scale=1.7), rtol=1e-10, atol=1e-10
    )


@pytest.mark.parametrize("q", [0.0, 0.5, 0.95])
def test_compact_support_below_one(q):
    half = qg.support_halfwidth(q, 2.0)
    assert half == pytest.approx(2.0 * math.sqrt((3 - q) / (1 - q)))
    assert qg.pdf(half * 0.999, q, 2.0) > 0
    assert qg.pdf(half * 1.000001, q, 2.0) == 0.0
    assert qg.pdf(half * 1.5, q, 2.0) == 0.0
    assert np.all(np.isneginf(qg.logpdf(np.array([-10 * half, 2 * half]), q, 2.0)))


def test_heavier_tails_as_q_grows():
    far = 10.0
    vals = [float(qg.pdf(far, q)) for q in (1.0, 1.5, 2.0, 2.57)]
    assert vals == sorted(vals)


@pytest.mark.parametrize("q", [0.5, 1.0, 1.4])
def test_2d_density_integrates_to_one_with_correlated_covariance(q):
    cov = np.array([[4.0, 1.5], [1.5, 2.0]])
    h = 0.1
    g = np.arange(-60, 60, h)
    xx, yy = np.meshgrid(g, g)
    pts = np.column_stack([xx.ravel(), yy.ravel()])
    total = np.exp(qg.logpdf_2d(pts, cov, q)).sum() * h * h
    # q = 1.4 (nu = 4) has polynomial tails: the 120 m box misses a little mass.
    assert total == pytest.approx(1.0, abs=1e-3)


def test_2d_heavy_tailed_is_product_of_student_t_on_whitened_axes():
    cov = np.array([[4.0, 1.5], [1.5, 2.0]])
    q, nu = 2.57, (3 - 2.57) / 1.57
    pts = np.random.default_rng(1).normal(size=(40, 2)) * 20
    chol = np.linalg.cholesky(cov)
    z = np.linalg.solve(chol, pts.T).T
    ref = stats.t.logpdf(z, df=nu).sum(axis=1) - np.log(np.linalg.det(chol))
    np.testing.assert_allclose(qg.logpdf_2d(pts, cov, q), ref, rtol=1e-10)


def test_2d_at_q_one_is_the_bivariate_normal():
    cov = np.array([[4.0, 1.5], [1.5, 2.0]])
    pts = np.random.default_rng(0).normal(size=(50, 2)) * 3
    ref = stats.multivariate_normal(mean=[0, 0], cov=cov).logpdf(pts)
    np.testing.assert_allclose(qg.logpdf_2d(pts, cov, 1.0), ref, rtol=1e-10)


@pytest.mark.parametrize("q", [-0.1, 3.0, 3.5, float("nan")])
def test_q_outside_range_is_refused(q):
    with pytest.raises(ConfigError, match="q must be in"):
        qg.logpdf(0.0, q)


def test_bad_sigma_and_covariance_are_refused():
    with pytest.raises(InputError, match="sigma"):
        qg.logpdf(0.0, 1.0, sigma=0.0)
    with pytest.raises(InputError, match="positive definite"):
        qg.logpdf_2d(np.zeros((3, 2)), np.array([[1.0, 2.0], [2.0, 1.0]]), 1.0)
    with pytest.raises(InputError, match=r"\(N, 2\)"):
        qg.logpdf_2d(np.zeros(3), np.eye(2), 1.0)


@pytest.mark.parametrize("q", [0.3, 0.8, 1.0, 1.5, 2.57])
def test_sigma_is_the_escort_standard_deviation_of_the_papers_definition(q):
    """sigma^2 = int x^2 p^q / int p^q (the paper's definition below eq. 8)."""
    sigma = 2.0
    half = qg.support_halfwidth(q, sigma)
    lo, hi = (-half, half) if math.isfinite(half) else (-np.inf, np.inf)

    def escort(k):
        return integrate.quad(lambda x: x**k * float(qg.pdf(x, q, sigma)) ** q, lo, hi, limit=400)[
            0
        ]

    assert escort(2) / escort(0) == pytest.approx(sigma**2, rel=1e-5)
