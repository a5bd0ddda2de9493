"""Image filters (the papers' pre-processing before edge extraction).

Role: ``apply(image) -> image``; input and output are ``(H, W)`` uint8 gray images of the same
shape (a BGR image is converted to gray first).
"""

from __future__ import annotations

import cv2
import numpy as np

from mlauvv.errors import ConfigError
from mlauvv.framework.core.base import Algorithm
from mlauvv.framework.core.hookspecs import hookimpl
from mlauvv.framework.core.types import as_gray


def _odd_size(ksize: int, who: str) -> int:
    if not isinstance(ksize, int | np.integer) or ksize < 1 or ksize % 2 == 0:
        raise ConfigError(f"{who}: ksize must be a positive odd integer, got {ksize!r}")
    return int(ksize)


class NoFilter(Algorithm):
    """No filtering: the gray image as it is."""

    def __init__(self) -> None:
        pass

    def apply(self, image: np.ndarray) -> np.ndarray:
        return as_gray(image, name="filter 'none' input")


class AverageFilter(Algorithm):
    """Box (moving-average) filter of ``ksize`` x ``ksize``."""

    def __init__(self, *, ksize: int = 3) -> None:
        self.ksize = ksize

    def apply(self, image: np.ndarray) -> np.ndarray:
        k = _odd_size(self.ksize, "filter 'average'")
        return cv2.blur(as_gray(image, name="filter 'average' input"), (k, k))


class GaussFilter(Algorithm):
    """Gaussian filter of ``ksize`` x ``ksize`` with standard deviation ``sigma`` (0: from ksize)."""

    def __init__(self, *, ksize: int = 5, sigma: float = 1.0) -> None:
        self.ksize = ksize
        self.sigma = sigma

    def apply(self, image: np.ndarray) -> np.ndarray:
        k = _odd_size(self.ksize, "filter 'gauss'")
        if not np.isfinite(self.sigma) or self.sigma < 0:
            raise ConfigError(f"filter 'gauss': sigma must be >= 0, got {self.sigma!r}")
        return cv2.GaussianBlur(as_gray(image, name="filter 'gauss' input"), (k, k), self.sigma)


class MedianFilter(Algorithm):
    """Median filter of ``ksize`` x ``ksize`` (the first paper's pre-processing)."""

    def __init__(self, *, ksize: int = 3) -> None:
        self.ksize = ksize

    def apply(self, image: np.ndarray) -> np.ndarray:
        k = _odd_size(self.ksize, "filter 'median'")
        return cv2.medianBlur(as_gray(image, name="filter 'median' input"), k)


@hookimpl
def mlauvv_register(registrar) -> None:
    registrar.add("filters", "none", NoFilter, "no filtering (gray image as is)")
    registrar.add("filters", "average", AverageFilter, "3x3 box average (ksize)")
    registrar.add("filters", "gauss", GaussFilter, "Gaussian blur (ksize, sigma)")
    registrar.add("filters", "median", MedianFilter, "median filter (ksize)")
