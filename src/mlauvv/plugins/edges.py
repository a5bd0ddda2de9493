"""Classical edge extractors.

Role: ``extract(image) -> edges``; input ``(H, W)`` uint8 gray, output ``(H, W)`` uint8 binary
edge map with values in {0, 1}. An extractor whose class says ``output_kind = "gray"`` returns
the ``(H, W)`` uint8 gray image instead (``none``: the identity stage, for matchers that work on
gray images such as ``gradorient`` or ``sift``, in specs like ``gauss+none+gradorient``).
"""

from __future__ import annotations

import cv2
import numpy as np

from mlauvv.errors import ConfigError
from mlauvv.framework.core.base import Algorithm
from mlauvv.framework.core.hookspecs import hookimpl
from mlauvv.framework.core.types import as_gray


class NoEdges(Algorithm):
    """No edge extraction: the (filtered) gray image itself goes to the matcher."""

    output_kind = "gray"

    def __init__(self) -> None:
        pass

    def extract(self, image: np.ndarray) -> np.ndarray:
        return as_gray(image, name="edges 'none' input")


class SobelEdges(Algorithm):
    """Sobel gradient magnitude, thresholded.

    ``threshold`` is on the L1 gradient magnitude ``|gx| + |gy|`` of 3x3 Sobel kernels (range
    0..2040 for uint8 input). ``None`` thresholds adaptively at ``mean + k_sigma * std`` of the
    magnitude, so that the share of edge pixels follows the image's own contrast.
    """

    def __init__(self, *, threshold: float | None = None, k_sigma: float = 1.0) -> None:
        self.threshold = threshold
        self.k_sigma = k_sigma

    def extract(self, image: np.ndarray) -> np.ndarray:
        gray = as_gray(image, name="edges 'sobel' input")
        gx = cv2.Sobel(gray, cv2.CV_16S, 1, 0, ksize=3)
        gy = cv2.Sobel(gray, cv2.CV_16S, 0, 1, ksize=3)
        mag = cv2.add(cv2.absdiff(gx, 0), cv2.absdiff(gy, 0), dtype=cv2.CV_16U)
        if self.threshold is None:
            mean, std = cv2.meanStdDev(mag)
            thr = float(mean[0, 0] + self.k_sigma * std[0, 0])
        else:
            thr = float(self.threshold)
            if not np.isfinite(thr):
                raise ConfigError("edges 'sobel': threshold must be finite")
        # A constant image has std 0: no pixel is strictly above the mean, so no edges.
        return (mag > thr).astype(np.uint8)


def gray_median(gray: np.ndarray) -> float:
    """``np.median`` of a uint8 image from its histogram (exact, and ~10x faster: the sort that
    ``np.median`` does was a quarter of a 288x360 Canny pipeline's cost)."""
    cum = np.cumsum(cv2.calcHist([gray], [0], None, [256], [0, 256]).ravel().astype(np.int64))
    n = int(cum[-1])
    lo = int(np.searchsorted(cum, (n - 1) // 2, side="right"))
    hi = int(np.searchsorted(cum, n // 2, side="right"))
    return (lo + hi) / 2.0


class CannyEdges(Algorithm):
    """Canny edges with hysteresis thresholds ``low``/``high``.

    ``None`` thresholds are set from the image median (``(1 -/+ 0.33) * median``), the common
    automatic rule, so that both thresholds follow illumination.
    """

    def __init__(self, *, low: float | None = None, high: float | None = None, sigma: float = 0.33):
        self.low = low
        self.high = high
        self.sigma = sigma

    def extract(self, image: np.ndarray) -> np.ndarray:
        gray = as_gray(image, name="edges 'canny' input")
        if self.low is None or self.high is None:
            med = gray_median(gray)
            low = max(0.0, (1.0 - self.sigma) * med) if self.low is None else float(self.low)
            high = min(255.0, (1.0 + self.sigma) * med) if self.high is None else float(self.high)
            high = max(high, low + 1.0)
        else:
            low, high = float(self.low), float(self.high)
        if not (np.isfinite(low) and np.isfinite(high)) or low < 0 or high < low:
            raise ConfigError(f"edges 'canny': need 0 <= low <= high, got {low}, {high}")
        return (cv2.Canny(gray, low, high) > 0).astype(np.uint8)


@hookimpl
def mlauvv_register(registrar) -> None:
    registrar.add("edges", "none", NoEdges, "identity: the gray image, for gray-input matchers")
    registrar.add("edges", "sobel", SobelEdges, "Sobel gradient magnitude, thresholded")
    registrar.add("edges", "canny", CannyEdges, "Canny with median-based hysteresis thresholds")
