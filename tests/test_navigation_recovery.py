"""Recovering from a heading or a position the filter got wrong: steady priors reset the
heading, and a chain of fixes that agree through VO re-seeds a filter that lags behind them."""

from __future__ import annotations

import numpy as np

from mlauvv.framework.core.types import Measurement
from mlauvv.framework.navigation.chains import CHAIN_AGREE_M, CHAIN_RESEED_SIGMA_M, FixChain
from mlauvv.framework.navigation.gating import fuse_fix
from mlauvv.framework.navigation.heading import HeadingState
from mlauvv.framework.navigation.loop_helpers import (
    STEADY_FRAMES,
    STEADY_RESET_SIGMA_DEG,
    SteadyPriors,
)


def test_steady_priors_far_from_a_confident_state_put_it_in_doubt():
    # The state turned 90 deg wrong at a strip turn and holds itself to 7.5 deg.
    h = HeadingState(mean=140.0, var=7.5**2)
    steady = SteadyPriors()
    resets = [steady.check(h, p) for p in (42.0, 52.0, 51.0)]
    # The first prior has nothing to be steady against; then STEADY_FRAMES steady ones.
    assert resets == [False] * STEADY_FRAMES + [True]
    # Widened so that this frame's fix searches every heading between state and prior ...
    assert h.mean == 140.0 and 3.0 * h.sigma > abs(140.0 - 51.0)
    # ... and when nothing measures it, the next steady prior is taken at a track's worth.
    steady.check(h, 50.0)
    assert abs(h.mean - 50.0) < 15.0 and h.sigma <= STEADY_RESET_SIGMA_DEG


def test_priors_judged_noise_a_crab_angle_or_a_gap_never_reset():
    rng = np.random.default_rng(1)
    # Priors the heading module recovers from (white noise, or none): left to its recovery.
    h = HeadingState(mean=140.0, var=7.5**2, has_priors=False)
    assert h.recovering
    steady = SteadyPriors()
    assert not any(steady.check(h, 50.0 + float(d)) for d in rng.normal(0.0, 1.0, 20))
    assert h.mean == 140.0
    h = HeadingState(mean=90.0, var=2.0**2)
    steady = SteadyPriors()
    # A GPS track off by a crab angle of 30 deg on a straight leg is no reason.
    assert not any(steady.check(h, 120.0 + d) for d in (0.0, 1.0, -1.0, 0.5, 2.0))
    assert h.mean == 90.0
    # No prior at all breaks the run.
    h = HeadingState(mean=140.0, var=7.5**2)
    steady = SteadyPriors()
    seq = [50.0, None, 50.0, None, 51.0]
    assert not any(steady.check(h, p) for p in seq)


def _fix(position) -> Measurement:
    return Measurement(position=np.asarray(position, float), covariance=np.eye(2) * 80.0**2)


def _vo(d, *, coasted=False) -> Measurement:
    return Measurement(
        position=np.asarray(d, float),
        covariance=np.eye(2),
        kind="displacement",
        source="orb:coast" if coasted else "orb",
    )


def test_three_fixes_agreeing_through_vo_far_from_the_prediction_re_seed_the_filter():
    chain = FixChain()
    prediction = np.array([0.0, 0.0])
    step = np.array([20.0, 25.0])
    truth = np.array([90.0, 0.0])
    outs = []
    for k in range(3):
        fix = _fix(truth + k * step + [1.0, -1.0][k % 2])
        outs.append(chain.check(fix, _vo(step), prediction + k * step, np.eye(2) * 25.0**2))
    assert [o.status for o in outs] == ["ok", "ok", "relocalised"]
    np.testing.assert_allclose(outs[2].covariance, np.eye(2) * CHAIN_RESEED_SIGMA_M**2)
    assert "agree through VO" in outs[2].reason
    # Fused, it re-seeds the particles around the fix, as a relocalisation does.
    from mlauvv.framework.core.registry import registries

    pf = registries().fusers.create("nextpf", n_particles=500)
    rng = np.random.default_rng(0)
    pf.initialize(prediction, np.eye(2) * 25.0**2, rng=rng)
    assert fuse_fix(pf, outs[2], rng, 5.0) == "relocalised"
    assert np.linalg.norm(pf.estimate().mean - outs[2].position) < 2.0


def test_the_chain_needs_measured_agreeing_vo_and_a_far_prediction():
    step = np.array([20.0, 25.0])
    far = np.array([90.0, 0.0])

    def run(vos, offsets, prediction_sigma=25.0, start=far):
        chain = FixChain()
        out = []
        for k, (vo, off) in enumerate(zip(vos, offsets, strict=True)):
            fix = _fix(start + k * step + off)
            cov = np.eye(2) * prediction_sigma**2
            out.append(chain.check(fix, vo, k * step, cov).status)
        return out

    agree = [np.zeros(2)] * 3
    assert run([_vo(step), _vo(step, coasted=True), _vo(step)], agree)[-1] == "ok"
    bad = [np.zeros(2), np.zeros(2), np.array([CHAIN_AGREE_M + 1.0, 0.0])]
    assert run([_vo(step)] * 3, bad)[-1] == "ok"
    # Fixes near the prediction: the filter follows them by itself.
    assert run([_vo(step)] * 3, agree, start=np.array([10.0, 0.0]))[-1] == "ok"
    # Far in metres but within two sigmas of a wide prediction: not far.
    assert run([_vo(step)] * 3, agree, prediction_sigma=60.0)[-1] == "ok"
    # Beyond the prediction's own 99.9 % region: a repeated false match, not a lag.
    assert run([_vo(step)] * 3, agree, prediction_sigma=5.0)[-1] == "ok"
    # A refused fix breaks the chain.
    chain = FixChain()
    chain.check(_fix(far), _vo(step), np.zeros(2), np.eye(2) * 625.0)
    chain.check(_fix(far + step).with_(valid=False, reason="g"), _vo(step), step, np.eye(2) * 625.0)
    out = chain.check(_fix(far + 2 * step), _vo(step), 2 * step, np.eye(2) * 625.0)
    assert out.status == "ok"
