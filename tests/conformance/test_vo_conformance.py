"""Every registered VO estimator, built-in or third-party: smoke, types, bad input, determinism."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from tests.test_navigator import track_flight

from mlauvv.errors import InputError
from mlauvv.framework.core.registry import registries
from mlauvv.framework.core.types import Frame, Measurement

VO = registries().vo.names()


@pytest.fixture(scope="module")
def pair() -> tuple[Frame, Frame]:
    flight = track_flight(2, step_m=2.0)
    return flight[0], flight[1]


def test_the_builtin_estimators_are_registered():
    assert {"orb", "sift", "klt"} <= set(VO)


@pytest.mark.parametrize("name", VO)
def test_smoke_returns_a_displacement_measurement(name, pair):
    m = registries().vo.create(name).estimate(*pair)
    assert isinstance(m, Measurement) and m.kind == "displacement"
    assert math.isfinite(m.runtime_ms) and m.runtime_ms >= 0
    if m.valid:
        assert np.all(np.isfinite(m.position)) and m.position.shape == (2,)
        assert m.covariance is not None and np.linalg.eigvalsh(m.covariance).min() >= 0
    else:
        assert m.reason


@pytest.mark.parametrize("name", VO)
def test_same_inputs_give_the_same_answer(name, pair):
    a = registries().vo.create(name).estimate(*pair)
    b = registries().vo.create(name).estimate(*pair)
    assert a.valid == b.valid
    np.testing.assert_array_equal(a.position, b.position)


@pytest.mark.parametrize("name", VO)
def test_a_blank_frame_is_an_invalid_measurement_not_an_exception(name, pair):
    prev, cur = pair
    blank = Frame(cur.record, np.full_like(cur.image, 128))
    m = registries().vo.create(name).estimate(prev, blank)
    assert not m.valid and m.reason


@pytest.mark.parametrize("name", VO)
def test_bad_inputs_are_refused_naming_the_estimator(name, pair):
    vo = registries().vo.create(name)
    with pytest.raises(InputError, match=name):
        vo.estimate(pair[0], np.zeros((10, 10), np.uint8))
    no_alt = Frame(dataclasses.replace(pair[1].record, altitude=float("nan")), pair[1].image)
    with pytest.raises(InputError, match=name):
        vo.estimate(pair[0], no_alt)


@pytest.mark.parametrize("name", VO)
def test_parameters_are_json_for_the_run_metadata(name):
    json.dumps(registries().vo.create(name).get_params())
