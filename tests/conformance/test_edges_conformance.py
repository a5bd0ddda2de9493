"""Conformance of every registered edge extractor, built-in or third-party.

Each one: runs on a textured gray image and a BGR image; returns uint8 {0,1} of the input's
(H, W); refuses a wrong dtype and an odd 3-D shape with InputError; is deterministic.
"""

from __future__ import annotations

import numpy as np
import pytest

from mlauvv.errors import InputError, PluginError
from mlauvv.framework.core.registry import registries

NAMES = registries().edges.names()


def _textured(h: int = 37, w: int = 45, seed: int = 7) -> np.ndarray:
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w]
    base = 120 + 60 * np.sin(xx / 4.0) * np.cos(yy / 5.0)
    img = base + rng.normal(0, 12, (h, w))
    img[h // 3 : 2 * h // 3, w // 4 : w // 2] += 60
    return np.clip(img, 0, 255).astype(np.uint8)


def _make(name: str):
    try:
        return registries().edges.create(name)
    except PluginError as exc:  # e.g. a simulator back end whose tool is not installed
        pytest.skip(f"edges {name!r} unavailable here: {exc}")


def _extract(ext, img):
    try:
        return ext.extract(img)
    except PluginError as exc:
        pytest.skip(f"edges {ext!r} unavailable here: {exc}")


@pytest.mark.parametrize("name", NAMES)
def test_smoke_dtype_and_shape(name):
    ext = _make(name)
    img = _textured()
    out = _extract(ext, img)
    assert out.dtype == np.uint8 and out.shape == img.shape
    assert set(np.unique(out).tolist()) <= {0, 1}
    assert out.any(), f"{name}: no edge at all on a textured image"
    bgr = np.dstack([img, img, img])
    out_bgr = _extract(ext, bgr)
    assert out_bgr.shape == img.shape and out_bgr.dtype == np.uint8


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize(
    "bad",
    [
        np.zeros((10, 10), np.float32),
        np.zeros((10, 10), np.uint16),
        np.zeros((10, 10, 2), np.uint8),
        np.zeros((10, 10, 4, 1), np.uint8),
    ],
    ids=["float32", "uint16", "3d-2ch", "4d"],
)
def test_bad_input_is_input_error(name, bad):
    ext = _make(name)
    with pytest.raises(InputError):
        ext.extract(bad)


@pytest.mark.parametrize("name", NAMES)
def test_deterministic(name):
    img = _textured(seed=11)
    a = _extract(_make(name), img)
    b = _extract(_make(name), img.copy())
    assert np.array_equal(a, b)
