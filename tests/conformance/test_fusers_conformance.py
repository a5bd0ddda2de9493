"""Every registered fuser, built-in or third-party: the navigator's contract, bad input, seeds."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mlauvv.errors import InputError
from mlauvv.framework.core.registry import registries
from mlauvv.framework.core.types import Measurement

FUSERS = registries().fusers.names()
START = np.array([500_000.0, 4_600_000.0])


def disp(d, sd=0.3) -> Measurement:
    return Measurement(np.asarray(d, float), np.eye(2) * sd**2, kind="displacement", source="t")


def fix(p, sd=2.0) -> Measurement:
    return Measurement(np.asarray(p, float), np.eye(2) * sd**2, confidence=5.0, source="t")


def run(name: str, seed: int) -> np.ndarray:
    f = registries().fusers.create(name)
    f.initialize(START, np.eye(2) * 25.0, rng=np.random.default_rng(seed))
    out = []
    truth = START.copy()
    for k in range(12):
        truth = truth + np.array([3.0, 0.5])
        f.predict(disp([3.0, 0.5]))
        f.update(fix(truth + np.array([1.0, -1.0]) * (k % 3 - 1)))
        out.append(f.estimate().mean)
    return np.array(out)


def test_the_builtin_fusers_are_registered():
    assert {"nextpf", "pf-gauss", "kalman", "vo-only"} <= set(FUSERS)


@pytest.mark.parametrize("name", FUSERS)
def test_an_estimate_is_a_finite_mean_and_a_covariance(name):
    f = registries().fusers.create(name)
    f.initialize(START, np.eye(2) * 25.0, rng=np.random.default_rng(0))
    f.predict(disp([3.0, 0.0]))
    status = f.update(fix(START + np.array([3.0, 0.0])))
    est = f.estimate()
    assert isinstance(status, str) and status
    assert est.mean.shape == (2,) and np.all(np.isfinite(est.mean))
    assert est.covariance.shape == (2, 2) and np.linalg.eigvalsh(est.covariance).min() >= 0
    assert np.linalg.norm(est.mean - (START + np.array([3.0, 0.0]))) < 5.0
    json.dumps(f.summary())


@pytest.mark.parametrize("name", FUSERS)
def test_it_tracks_a_straight_track_and_the_seed_decides_everything(name):
    a, b = run(name, 4), run(name, 4)
    np.testing.assert_array_equal(a, b)
    truth_end = START + 12 * np.array([3.0, 0.5])
    assert np.linalg.norm(a[-1] - truth_end) < 5.0


@pytest.mark.parametrize("name", FUSERS)
def test_an_invalid_fix_or_displacement_is_taken_without_error(name):
    f = registries().fusers.create(name)
    f.initialize(START, None, rng=np.random.default_rng(0))
    f.predict(Measurement.invalid("no texture", kind="displacement", source="t"))
    status = f.update(Measurement.invalid("no match", source="t"))
    assert status.startswith("no-fix")
    assert np.all(np.isfinite(f.estimate().mean))


@pytest.mark.parametrize("name", FUSERS)
def test_misuse_is_refused_naming_the_fuser(name):
    f = registries().fusers.create(name)
    with pytest.raises(InputError, match=name):
        f.predict(disp([1.0, 0.0]))  # before initialize
    f.initialize(START, None, rng=np.random.default_rng(0))
    with pytest.raises(InputError, match=name):
        f.update(disp([1.0, 0.0]))  # a displacement is not a fix
    with pytest.raises(InputError, match=name):
        f.predict(fix(START))
    with pytest.raises(InputError, match=name):
        f.initialize([np.nan, 0.0], None, rng=np.random.default_rng(0))


@pytest.mark.parametrize("name", FUSERS)
def test_parameters_are_json_for_the_run_metadata(name):
    json.dumps(registries().fusers.create(name).get_params())
