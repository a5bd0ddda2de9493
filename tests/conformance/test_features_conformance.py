"""Every registered feature extractor, built-in or third-party: shape, dtype, bad input, purity."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from mlauvv.errors import InputError
from mlauvv.framework.core.registry import registries

FEATURES = registries().features.names()


@pytest.fixture(scope="module")
def image() -> np.ndarray:
    rng = np.random.default_rng(5)
    img = cv2.GaussianBlur((rng.random((288, 360)) * 255).astype(np.uint8), (0, 0), 1.5)
    return cv2.normalize(img, None, 0, 255, cv2.NORM_MINMAX)


def test_the_builtin_extractors_are_registered():
    assert {"stats8", "hist", "moments"} <= set(FEATURES)


@pytest.mark.parametrize("name", FEATURES)
def test_a_finite_float64_vector_with_one_value_per_name(name, image):
    ext = registries().features.create(name)
    x = ext.extract(image)
    assert x.dtype == np.float64 and x.ndim == 1
    assert len(x) == len(ext.feature_names) == len(set(ext.feature_names))
    assert np.all(np.isfinite(x))


@pytest.mark.parametrize("name", FEATURES)
def test_extraction_is_pure_and_leaves_the_image_alone(name, image):
    ext = registries().features.create(name)
    before = image.copy()
    np.testing.assert_array_equal(ext.extract(image), ext.extract(image))
    np.testing.assert_array_equal(image, before)


@pytest.mark.parametrize("name", FEATURES)
def test_a_bgr_frame_gives_the_features_of_its_gray_image(name, image):
    ext = registries().features.create(name)
    bgr = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    np.testing.assert_allclose(ext.extract(bgr), ext.extract(image))


@pytest.mark.parametrize("name", FEATURES)
@pytest.mark.parametrize(
    "bad", [np.zeros((0, 5), np.uint8), np.zeros((4, 4, 2), np.uint8), "not an image"]
)
def test_bad_images_are_refused(name, bad):
    with pytest.raises(InputError):
        registries().features.create(name).extract(bad)


@pytest.mark.parametrize("name", FEATURES)
def test_a_constant_frame_is_finite_or_a_clear_error(name):
    ext = registries().features.create(name)
    try:
        x = ext.extract(np.full((288, 360), 90, np.uint8))
    except InputError as exc:
        assert "constant" in str(exc) or "undefined" in str(exc)
    else:
        assert np.all(np.isfinite(x))


@pytest.mark.parametrize("name", FEATURES)
def test_parameters_are_json_for_the_model_file(name):
    json.dumps(registries().features.create(name).get_params())
