"""Every registered filter, built-in or third-party: shape, dtype, bad input, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from mlauvv.errors import InputError
from mlauvv.framework.core.registry import registries

FILTERS = registries().filters.names()


@pytest.fixture(scope="module")
def image() -> np.ndarray:
    return (np.random.default_rng(7).random((48, 64)) * 255).astype(np.uint8)


@pytest.mark.parametrize("name", FILTERS)
def test_filter_keeps_shape_and_uint8(name, image):
    out = registries().filters.create(name).apply(image)
    assert out.shape == image.shape and out.dtype == np.uint8


@pytest.mark.parametrize("name", FILTERS)
def test_filter_accepts_bgr(name, image):
    out = registries().filters.create(name).apply(np.dstack([image] * 3))
    assert out.shape == image.shape


@pytest.mark.parametrize("name", FILTERS)
@pytest.mark.parametrize("bad", [np.zeros((8, 8), np.float64), np.zeros((8,), np.uint8)])
def test_filter_refuses_bad_input(name, bad):
    with pytest.raises(InputError, match=f"filter '{name}'"):
        registries().filters.create(name).apply(bad)


@pytest.mark.parametrize("name", FILTERS)
def test_filter_is_deterministic_and_does_not_modify_input(name, image):
    f = registries().filters.create(name)
    before = image.copy()
    np.testing.assert_array_equal(f.apply(image), f.apply(image))
    np.testing.assert_array_equal(image, before)


@pytest.mark.parametrize("name", FILTERS)
def test_filter_params_round_trip(name):
    f = registries().filters.create(name)
    params = f.get_params()
    assert registries().filters.create(name, **params).get_params() == params
