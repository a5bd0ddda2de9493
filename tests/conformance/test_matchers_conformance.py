"""Every registered matcher, built-in or third-party: smoke, dtype/shape, bad input, determinism."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from mlauvv.errors import InputError
from mlauvv.framework.core.registry import registries

MATCHERS = registries().matchers.names()


@pytest.fixture(scope="module")
def search() -> np.ndarray:
    rng = np.random.default_rng(11)
    img = cv2.GaussianBlur((rng.random((160, 180)) * 255).astype(np.uint8), (0, 0), 2.0)
    img = cv2.normalize(img, None, 0, 255, cv2.NORM_MINMAX)
    return (cv2.Canny(img, 30, 60) > 0).astype(np.uint8)


def test_the_builtin_matchers_are_registered():
    assert {"ncc", "phase"} <= set(MATCHERS)


@pytest.mark.parametrize("name", MATCHERS)
def test_smoke_finds_an_exact_cut(name, search):
    res = registries().matchers.create(name).match(search[40:90, 70:130], search)
    assert res.valid
    assert res.position == pytest.approx((70, 40), abs=1.0)


@pytest.mark.parametrize("name", MATCHERS)
@pytest.mark.parametrize("dtype", [np.uint8, np.float32, np.float64])
def test_result_types_for_each_input_dtype(name, dtype, search):
    s = search.astype(dtype)
    res = registries().matchers.create(name).match(s[40:90, 70:130], s)
    x, y = res.position
    assert isinstance(x, float) and isinstance(y, float)
    assert 0 <= x <= s.shape[1] - 60 and 0 <= y <= s.shape[0] - 50
    assert math.isfinite(res.score) and res.confidence >= 0 and res.runtime_ms >= 0


@pytest.mark.parametrize("name", MATCHERS)
def test_mixed_dtypes_are_accepted(name, search):
    res = registries().matchers.create(name).match(search[40:90, 70:130].astype(np.float32), search)
    assert res.position == pytest.approx((70, 40), abs=1.0)


@pytest.mark.parametrize("name", MATCHERS)
@pytest.mark.parametrize(
    "bad",
    [np.zeros((5, 5), np.int16), np.zeros((5, 5, 2), np.uint8), np.full((5, 5), np.inf)],
)
def test_bad_template_is_refused(name, bad, search):
    with pytest.raises(InputError, match=f"matcher '{name}'"):
        registries().matchers.create(name).match(bad, search)


@pytest.mark.parametrize("name", MATCHERS)
def test_template_larger_than_search_is_refused(name, search):
    with pytest.raises(InputError, match="larger than the search image"):
        registries().matchers.create(name).match(search, search[:20, :20])


@pytest.mark.parametrize("name", MATCHERS)
def test_undefined_correlation_is_invalid_not_nan(name, search):
    res = registries().matchers.create(name).match(np.zeros((20, 20), np.uint8), search)
    assert not res.valid and res.reason


@pytest.mark.parametrize("name", MATCHERS)
def test_deterministic_and_inputs_untouched(name, search):
    m = registries().matchers.create(name)
    t = search[10:60, 20:90].copy()
    before_s, before_t = search.copy(), t.copy()
    a, b = m.match(t, search), m.match(t, search)
    assert a.position == b.position and a.confidence == b.confidence and a.score == b.score
    np.testing.assert_array_equal(search, before_s)
    np.testing.assert_array_equal(t, before_t)


@pytest.mark.parametrize("name", MATCHERS)
def test_params_round_trip(name):
    m = registries().matchers.create(name)
    params = m.get_params()
    assert registries().matchers.create(name, **params).get_params() == params
