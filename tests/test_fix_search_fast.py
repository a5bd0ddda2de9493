"""The fast paths of the robust fix give what the slow ones give.

* ``locate``'s coarse-to-fine heading search (coarse pyramid level, halving refinement, one
  full-resolution match) finds the heading and position that an exhaustive search finds: every
  heading of a 0.5 deg grid over the same +-3 sigma, each matched at full resolution over the
  whole window, best score kept.
* ``gradorient``'s DFT correlation equals ``cv2.matchTemplate`` (``TM_CCORR``) of the two field
  parts, and its peak statistics equal :func:`mlauvv.plugins.matchers._peak_stats`.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from matching_helpers import make_record, map_of_pixel, render_frame_image, textured_reference
from mlauvv.framework.core.types import Frame, ReferenceMap
from mlauvv.framework.evaluation.pipeline import Pipeline
from mlauvv.plugins import matchers, orientation_corr

GRADORIENT = "gauss+none+gradorient"


@pytest.fixture(scope="module")
def ref() -> ReferenceMap:
    return textured_reference(7)


def heading_err(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


# (col, row, true heading, prior heading, sigma, altitude, window m, coarse level): altitudes
# that put the coarse search on pyramid levels 2, 1 and 0 (template sides 180, 120 and 72 px).
CASES = [
    (280.0, 250.0, 70.0, 63.0, 4.0, 150.0, 150.0, 2),
    (300.0, 260.0, 200.0, 213.0, 6.0, 100.0, 110.0, 1),
    (260.0, 240.0, 10.0, 356.0, 8.0, 60.0, 90.0, 0),
]


@pytest.mark.parametrize("case", CASES, ids=["level2", "level1", "level0"])
def test_the_coarse_to_fine_search_finds_the_exhaustive_searchs_heading_and_position(ref, case):
    col, row, heading, prior, sigma, altitude, window, level = case
    pos = map_of_pixel(ref, col, row)
    img = render_frame_image(ref, pos, heading, altitude=altitude)
    frame = Frame(make_record(0, pos, prior, altitude=altitude), img)
    pipe = Pipeline.from_spec(GRADORIENT)

    fast = pipe.locate(frame, ref, pos, window_m=window, heading_sigma_deg=sigma)
    assert fast.valid, fast.reason
    assert fast.extras["search_evals"] > 1 and fast.extras["search_level"] == level

    best = None
    for h in prior + np.arange(-3.0 * sigma, 3.0 * sigma + 1e-9, 0.5):
        m = pipe.locate(frame, ref, pos, window_m=window, heading_deg=float(h))
        if m.valid and (best is None or m.extras["score"] > best.extras["score"]):
            best = m
    assert best is not None
    # The refinement stops at a 1.25 deg step (``fine_step_deg`` 1): within one of those.
    assert heading_err(fast.extras["heading_deg"], best.extras["heading_deg"]) <= 1.25
    assert np.hypot(*(fast.position - best.position)) <= ref.gsd
    # ... and both found the truth (the scene is unambiguous).
    assert heading_err(fast.extras["heading_deg"], heading) <= 1.25
    assert np.hypot(*(fast.position - np.asarray(pos))) <= ref.gsd


@pytest.mark.parametrize(
    ("search", "template"),
    [((400, 400), (288, 360)), ((101, 133), (40, 57)), ((97, 61), (97, 61)), ((520, 300), (7, 9))],
)
def test_the_dft_correlation_equals_match_template(search, template):
    rng = np.random.default_rng(sum(search) + sum(template))
    big = rng.standard_normal((search[0] + 6, search[1] + 5, 2)).astype(np.float32)
    # A crop (a strided view), as the search windows of a prepared reference are.
    re_s, im_s = big[3 : 3 + search[0], 2 : 2 + search[1], 0], big[3:-3, 2:-3, 1]
    re_t = rng.standard_normal(template).astype(np.float32)
    im_t = rng.standard_normal(template).astype(np.float32)
    prepared = {"re": re_s, "im": im_s}
    got = orientation_corr._correlate(prepared, re_t, im_t)
    want = cv2.matchTemplate(np.ascontiguousarray(re_s), re_t, cv2.TM_CCORR)
    want += cv2.matchTemplate(np.ascontiguousarray(im_s), im_t, cv2.TM_CCORR)
    assert got.shape == want.shape
    np.testing.assert_allclose(got, want, atol=2e-5 * np.abs(want).max())
    # The search's spectra are kept and reused for the next template.
    assert "spectra" in prepared
    again = orientation_corr._correlate(prepared, re_t[::-1].copy(), im_t)
    want2 = cv2.matchTemplate(np.ascontiguousarray(re_s), re_t[::-1].copy(), cv2.TM_CCORR)
    want2 += cv2.matchTemplate(np.ascontiguousarray(im_s), im_t, cv2.TM_CCORR)
    np.testing.assert_allclose(again, want2, atol=2e-5 * np.abs(want2).max())


@pytest.mark.parametrize("n", [1, 2, 3, 63, 100, 101, 400, 521, 612, 2000])
def test_dft_sizes_are_even_fast_and_large_enough(n):
    size = orientation_corr._dft_size(n)
    assert size >= n and size % 2 == 0
    odd = size
    while odd % 2 == 0:
        odd //= 2
    assert odd in orientation_corr._FAST_ODD_PARTS
    assert size <= 2 * max(n, 2)


@pytest.mark.parametrize("shape", [(435, 452), (25, 7), (12, 12), (3, 3), (1, 40)])
def test_peak_statistics_equal_the_shared_ones(shape):
    rng = np.random.default_rng(shape[0])
    surface = cv2.GaussianBlur(rng.standard_normal(shape).astype(np.float32), (0, 0), 2.0)
    want = matchers._peak_stats(surface, None, 5)
    got = orientation_corr._peak_stats(surface.copy(), 5)
    for key in ("x", "y", "peak"):
        assert got[key] == want[key]
    np.testing.assert_allclose(got["psr"], want["psr"], rtol=1e-5)
    np.testing.assert_allclose(got["margin"], want["margin"], rtol=1e-6, equal_nan=True)
