"""Matchers ``ncc`` and ``phase``: they find a template cut from a larger edge image, say how sure
they are, and refuse or invalidate inputs where a correlation is undefined."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from mlauvv.errors import InputError
from mlauvv.framework.core.registry import registries
from mlauvv.plugins.matchers import MatchResult, NccMatcher, PhaseMatcher

MATCHERS = ["ncc", "phase"]


def textured_edges(seed: int, shape=(300, 320)) -> np.ndarray:
    """A binary Canny edge map of blurred noise: uint8 {0, 1}, many unique structures."""
    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur((rng.random(shape) * 255).astype(np.uint8), (0, 0), 2.5)
    img = cv2.normalize(img, None, 0, 255, cv2.NORM_MINMAX)
    return (cv2.Canny(img, 30, 60) > 0).astype(np.uint8)


@pytest.fixture(scope="module")
def search() -> np.ndarray:
    return textured_edges(1)


@pytest.mark.parametrize("name", MATCHERS)
@pytest.mark.parametrize(("x", "y"), [(0, 0), (37, 101), (250, 240)])
def test_finds_the_offset_of_a_template_cut_from_the_search_image(name, search, x, y):
    tmpl = search[y : y + 60, x : x + 70]
    res = registries().matchers.create(name).match(tmpl, search)
    assert res.valid and res.reason == ""
    assert res.position == pytest.approx((x, y), abs=0.5)
    assert res.confidence > 10  # a unique exact match stands far above the sidelobe


@pytest.mark.parametrize("name", MATCHERS)
def test_confidence_drops_when_the_template_is_corrupted(name, search):
    rng = np.random.default_rng(3)
    tmpl = search[50:110, 60:130].copy()
    clean = registries().matchers.create(name).match(tmpl, search)
    flip = rng.random(tmpl.shape) < 0.15  # flip 15 % of the pixels
    noisy = np.where(flip, 1 - tmpl, tmpl).astype(np.uint8)
    res = registries().matchers.create(name).match(noisy, search)
    assert res.position == pytest.approx((60, 50), abs=1.0)
    assert res.confidence < clean.confidence


def test_ncc_score_is_one_for_an_exact_match_and_margin_is_reported(search):
    res = NccMatcher().match(search[10:70, 20:90], search)
    assert res.score == pytest.approx(1.0, abs=1e-4)
    assert 0 < res.extras["margin"] <= 2


def test_ncc_refines_to_subpixel_on_a_smooth_surface():
    # A smooth blob image shifted by a known fraction of a pixel with an affine warp.
    rng = np.random.default_rng(5)
    img = cv2.GaussianBlur(rng.random((200, 200)).astype(np.float32), (0, 0), 4)
    shifted = cv2.warpAffine(img, np.float32([[1, 0, -0.3], [0, 1, -0.6]]), (200, 200))
    tmpl = shifted[60:120, 50:130]
    res = NccMatcher().match(tmpl, img)
    assert res.position == pytest.approx((50.3, 60.6), abs=0.15)


@pytest.mark.parametrize("name", MATCHERS)
def test_a_mask_keeps_the_match_when_the_template_corners_are_blank(name, search):
    tmpl = search[80:150, 100:190].copy()
    mask = np.ones(tmpl.shape, bool)
    mask[:25, :25] = mask[-25:, -25:] = False
    tmpl[~mask] = 0
    res = registries().matchers.create(name).match(tmpl, search, mask=mask)
    assert res.valid and res.position == pytest.approx((100, 80), abs=0.5)


@pytest.mark.parametrize("name", MATCHERS)
def test_constant_template_is_an_invalid_result_with_a_reason(name, search):
    res = registries().matchers.create(name).match(np.zeros((40, 40), np.uint8), search)
    assert not res.valid and "constant template" in res.reason
    assert np.isnan(res.position).all()


@pytest.mark.parametrize("name", MATCHERS)
def test_constant_search_region_is_an_invalid_result_with_a_reason(name, search):
    res = registries().matchers.create(name).match(search[:40, :40], np.ones((100, 100), np.uint8))
    assert not res.valid and "constant search region" in res.reason


def test_ncc_ignores_constant_windows_where_opencv_would_report_spurious_peaks(search):
    # Left half blank: OpenCV gives arbitrary scores (0 or 1) where a window has no variance.
    big = np.zeros((300, 640), np.uint8)
    big[:, 320:] = search
    tmpl = search[100:160, 40:110]
    res = NccMatcher().match(tmpl, big)
    assert res.position == pytest.approx((360, 100), abs=0.5)


@pytest.mark.parametrize("name", MATCHERS)
def test_template_larger_than_the_search_image_is_refused(name, search):
    with pytest.raises(InputError, match="larger than the search image"):
        registries().matchers.create(name).match(search, search[:100, :100])


@pytest.mark.parametrize(
    ("template", "message"),
    [
        (np.zeros((10, 10), np.int32), "uint8 or float32"),
        (np.zeros((10, 10, 3), np.uint8), "2-D"),
        (np.full((10, 10), np.nan, np.float32), "NaN"),
        (np.zeros((0, 10), np.uint8), "empty"),
        ([[1, 2], [3, 4]], "numpy array"),
    ],
)
def test_bad_arrays_are_refused_with_the_reason(template, message, search):
    with pytest.raises(InputError, match=message):
        NccMatcher().match(template, search)


def test_bad_mask_is_refused(search):
    with pytest.raises(InputError, match="mask"):
        PhaseMatcher().match(search[:20, :20], search, mask=np.ones((5, 5), bool))
    with pytest.raises(InputError, match="selects no template pixel"):
        PhaseMatcher().match(search[:20, :20], search, mask=np.zeros((20, 20), bool))


def test_too_small_a_sidelobe_gives_zero_confidence(search):
    # Template as large as the search: one position, no sidelobe to compare the peak with.
    res = NccMatcher().match(search[:50, :50], search[:50, :50])
    assert res.valid and res.position == (0.0, 0.0) and res.confidence == 0.0


def test_invalid_result_constructor():
    r = MatchResult.invalid("why")
    assert not r.valid and r.reason == "why" and np.isnan(r.score)
