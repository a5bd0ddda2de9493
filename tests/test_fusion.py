"""NExt-PF and baseline fusers: resampling by definition, q < 1 support, determinism, accuracy."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mlauvv.datasets.simulate import simulate_sequence
from mlauvv.errors import ConfigError, InputError, UnknownPluginError
from mlauvv.framework.core import resampling as rs
from mlauvv.framework.core.registry import registries
from mlauvv.framework.core.types import Measurement
from mlauvv.plugins.fusion import FusionEstimate

WEIGHTS = np.array([0.05, 0.3, 0.0, 0.15, 0.1, 0.25, 0.05, 0.1])


def _counts(idx, m):
    return np.bincount(idx, minlength=m)


def _copies_by_definition(weights, u):
    """m_j = number of u_k in [C_{j-1}, C_j) (paper, step 4)."""
    c = np.concatenate([[0.0], np.cumsum(weights)])
    return np.array([np.sum((u >= c[j]) & (u < c[j + 1])) for j in range(len(weights))])


def test_systematic_matches_its_definition():
    for seed in range(20):
        u_tilde = np.random.default_rng(seed).random()
        m = WEIGHTS.size
        u = ((np.arange(1, m + 1) - 1) + u_tilde) / m
        idx = rs.systematic(WEIGHTS, np.random.default_rng(seed))
        np.testing.assert_array_equal(_counts(idx, m), _copies_by_definition(WEIGHTS, u))
        assert np.all(np.diff(idx) >= 0)


def test_stratified_matches_its_definition():
    for seed in range(20):
        m = WEIGHTS.size
        u = (np.arange(m) + np.random.default_rng(seed).random(m)) / m
        idx = rs.stratified(WEIGHTS, np.random.default_rng(seed))
        np.testing.assert_array_equal(_counts(idx, m), _copies_by_definition(WEIGHTS, u))


def test_residual_keeps_floor_copies_and_draws_the_rest_from_true_residuals():
    m = WEIGHTS.size
    floor = np.floor(m * WEIGHTS)
    rng = np.random.default_rng(3)
    total = np.zeros(m)
    reps = 4000
    for _ in range(reps):
        c = _counts(rs.residual(WEIGHTS, rng), m)
        assert np.all(c >= floor)
        assert c.sum() == m
        total += c
    # Unbiased: E[copies] = M w. filterpy's residuals (w - floor(Mw)) break this.
    np.testing.assert_allclose(total / reps, m * WEIGHTS, atol=0.06)


@pytest.mark.parametrize("name", sorted(rs.RESAMPLERS))
def test_every_scheme_is_unbiased_and_never_picks_zero_weight(name):
    fn = rs.get_resampler(name)
    rng = np.random.default_rng(7)
    m = WEIGHTS.size
    total = np.zeros(m)
    for _ in range(3000):
        c = _counts(fn(WEIGHTS, rng), m)
        assert c[2] == 0
        total += c
    np.testing.assert_allclose(total / 3000, m * WEIGHTS, atol=0.08)


def test_unknown_resampler_lists_valid_names():
    with pytest.raises(UnknownPluginError, match="systematic"):
        rs.get_resampler("bogus")


def test_ess():
    assert rs.effective_sample_size(np.full(10, 0.1)) == pytest.approx(10)
    assert rs.effective_sample_size(np.eye(1, 10)[0]) == pytest.approx(1)


def _pf(**kw):
    return registries().fusers.create("nextpf", **kw)


def test_estimate_is_the_weighted_mean_and_covariance():
    f = _pf(n_particles=50, resample_threshold=0.0)
    f.initialize([0.0, 0.0], np.eye(2) * 9, rng=np.random.default_rng(0))
    f.update(Measurement(position=[2.0, -1.0], covariance=np.eye(2) * 4))
    w = np.exp(f.logw_)
    assert w.sum() == pytest.approx(1.0)
    est = f.estimate()
    mean = (f.particles_ * w[:, None]).sum(0)
    np.testing.assert_allclose(est.mean, mean)
    np.testing.assert_allclose(est.covariance, np.cov(f.particles_.T, aweights=w, bias=True))


def test_credible_ellipse():
    est = FusionEstimate(mean=np.zeros(2), covariance=np.diag([4.0, 1.0]), ess=1, n_particles=1)
    a, b, ang = est.ellipse(0.95)
    assert a == pytest.approx(math.sqrt(5.991464547 * 4))
    assert b == pytest.approx(math.sqrt(5.991464547))
    assert abs(math.sin(math.radians(ang))) < 1e-9


def test_resample_threshold_controls_resampling():
    fix = Measurement(position=[1.0, 1.0], covariance=np.eye(2))
    never, always = _pf(resample_threshold=0.0), _pf(resample_threshold=1.0)
    for f in (never, always):
        f.initialize([0, 0], rng=np.random.default_rng(1))
    assert never.step(None, fix).resampled is False
    est = always.step(None, fix)
    assert est.resampled is True
    assert est.ess == pytest.approx(always.n_particles)


def test_every_particle_outside_the_q_below_one_support():
    f = _pf(q=0.5, n_particles=200, reinit_after=3)
    f.initialize([0.0, 0.0], np.eye(2), rng=np.random.default_rng(2))
    before = (f.particles_.copy(), f.logw_.copy())
    far = Measurement(position=[1000.0, 0.0], covariance=np.eye(2))
    # Rejected: weights and particles untouched, the fix is treated as an outlier.
    assert f.update(far) == "fix-outside-support"
    np.testing.assert_array_equal(f.particles_, before[0])
    np.testing.assert_array_equal(f.logw_, before[1])
    assert np.all(np.isfinite(f.estimate().mean))
    assert f.update(far) == "fix-outside-support"
    # The third in a row: the filter declares itself lost and re-seeds around the fix.
    assert f.update(far) == "reinitialised"
    assert np.linalg.norm(f.estimate().mean - far.position) < 1.0
    # A fix inside the support resets the count.
    assert f.update(Measurement(position=[1000.5, 0.0], covariance=np.eye(2))) == "updated"


def test_outside_support_never_reseeds_when_disabled():
    f = _pf(q=0.2, reinit_after=0)
    f.initialize([0.0, 0.0], np.eye(2), rng=np.random.default_rng(2))
    far = Measurement(position=[500.0, 0.0], covariance=np.eye(2))
    assert {f.update(far) for _ in range(5)} == {"fix-outside-support"}


def test_invalid_measurements_are_skipped_with_their_reason():
    f = _pf()
    f.initialize([0, 0], rng=np.random.default_rng(0))
    spread0 = np.trace(f.estimate().covariance)
    est = f.step(
        Measurement.invalid("blank frame", kind="displacement"), Measurement.invalid("no match")
    )
    assert est.status == "no-fix: no match"
    # An invalid displacement diffuses the particles by lost_sigma.
    assert np.trace(est.covariance) > spread0 + 2 * f.lost_sigma**2 * 0.8


def _run(name, steps, seed, **params):
    f = registries().fusers.create(name, **params)
    f.initialize(steps[0].truth, np.eye(2) * 5, rng=np.random.default_rng(seed))
    return np.array([f.step(s.displacement, s.fix).mean for s in steps[1:]])


def test_same_seed_same_estimates_other_seed_differs():
    steps = simulate_sequence(n_frames=40, seed=4)
    a, b = _run("nextpf", steps, 9), _run("nextpf", steps, 9)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, _run("nextpf", steps, 10))


def test_filter_beats_vo_alone_and_fixes_alone_on_a_synthetic_flight():
    steps = simulate_sequence(n_frames=300, seed=0)
    truth = np.array([s.truth for s in steps[1:]])
    err = {
        name: np.linalg.norm(_run(name, steps, 0) - truth, axis=1).mean()
        for name in ("nextpf", "pf-gauss", "kalman", "vo-only")
    }
    fixes = [(s.fix.position, s.truth) for s in steps[1:] if s.fix.valid]
    err["cv"] = np.mean([np.linalg.norm(p - t) for p, t in fixes])
    print({k: round(float(v), 2) for k, v in err.items()})
    assert err["nextpf"] < err["vo-only"]
    assert err["nextpf"] < err["cv"]
    # Heavy tails (q = 2.57) shrug off the simulated mismatches better than the Gaussian.
    assert err["nextpf"] < err["pf-gauss"]


def test_bad_inputs_are_refused():
    f = _pf()
    with pytest.raises(InputError, match="initialize"):
        f.estimate()
    f.initialize([0, 0], rng=np.random.default_rng(0))
    with pytest.raises(InputError, match="displacement"):
        f.predict(Measurement(position=[1, 1]))
    with pytest.raises(InputError, match="absolute"):
        f.update(Measurement(position=[1, 1], kind="displacement"))
    with pytest.raises(InputError, match="Generator"):
        _pf().initialize([0, 0], rng=0)
    with pytest.raises(ConfigError, match="q must be in"):
        _pf(q=3.0).initialize([0, 0], rng=np.random.default_rng(0))
    with pytest.raises(ConfigError, match="n_particles"):
        _pf(n_particles=1).initialize([0, 0], rng=np.random.default_rng(0))
    with pytest.raises(ConfigError, match="bad parameters"):
        registries().fusers.create("nextpf", particles=10)


def test_closed_form_cholesky_matches_numpy_and_refuses_indefinite():
    from mlauvv.plugins.fusion import _check_cov, _chol2

    rng = np.random.default_rng(7)
    for _ in range(50):
        a = rng.normal(size=(2, 2))
        c = a @ a.T + 1e-3 * np.eye(2)
        np.testing.assert_allclose(_chol2(c), np.linalg.cholesky(c), rtol=1e-12, atol=1e-14)
    for bad in ([[1.0, 2.0], [2.0, 1.0]], [[0.0, 0.0], [0.0, 1.0]], [[-1.0, 0.0], [0.0, 1.0]]):
        assert _chol2(np.array(bad)) is None
        with pytest.raises(InputError, match="positive definite"):
            _check_cov(bad, "test")


def test_predict_noise_has_the_displacement_covariance_plus_process_noise():
    f = _pf(n_particles=20000, process_noise=0.5)
    f.initialize([0, 0], np.eye(2) * 1e-6, rng=np.random.default_rng(0))
    cov = np.array([[4.0, 1.5], [1.5, 2.0]])
    f.predict(Measurement(position=[3.0, -1.0], covariance=cov, kind="displacement"))
    np.testing.assert_allclose(f.particles_.mean(axis=0), [3.0, -1.0], atol=0.05)
    np.testing.assert_allclose(np.cov(f.particles_.T), cov + 0.25 * np.eye(2), rtol=0.05)
