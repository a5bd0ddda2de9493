"""Canny's automatic thresholds follow the image median, computed exactly from the histogram."""

from __future__ import annotations

import numpy as np
import pytest

from mlauvv.plugins.edges import gray_median


@pytest.mark.parametrize("shape", [(1, 1), (1, 2), (3, 5), (4, 4), (288, 360), (7, 1000)])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_histogram_median_equals_numpy_median(shape, seed):
    rng = np.random.default_rng(seed)
    # Few distinct values make ties at the middle, the case a histogram median gets wrong first.
    levels = rng.integers(0, 256, size=rng.integers(1, 6))
    img = rng.choice(levels, size=shape).astype(np.uint8)
    assert gray_median(img) == float(np.median(img))
    view = np.asarray(img.T)  # a non-contiguous view
    assert gray_median(view) == float(np.median(view))


def test_median_of_extremes():
    assert gray_median(np.array([[0, 255]], np.uint8)) == 127.5
    assert gray_median(np.full((5, 5), 255, np.uint8)) == 255.0
