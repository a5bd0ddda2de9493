"""Feature extractors of Rice's feature space: a gray frame -> a float64 feature vector.

Role: ``extract(gray) -> features``; input ``(H, W)`` uint8 (a BGR image is converted to gray),
output ``(n,)`` float64 with ``n == len(feature_names)``.

``stats8`` is the MLAUVV paper's default: mean, standard deviation, entropy, max, min, max - min,
% Canny edge pixels, % Sobel edge pixels. Extractors are concatenated by name:
``make_features("stats8+hist")`` builds a :class:`FeatureSet` whose vector is the concatenation
and whose names are the union (names must not repeat).

Constant frames: every ``stats8`` feature is *defined* for a constant frame (std 0, entropy 0 --
a one-symbol source carries no information --, range 0, no edge pixels), so ``stats8`` never
returns NaN. ``moments`` (skewness, kurtosis) is truly undefined there (division by std 0) and
raises :class:`InputError` naming the feature instead of returning NaN.
"""

from __future__ import annotations

from typing import ClassVar

import cv2
import numpy as np

from mlauvv.errors import ConfigError, InputError
from mlauvv.framework.core.base import Algorithm
from mlauvv.framework.core.features import FeatureSet as FeatureSet  # re-exported (now in core)
from mlauvv.framework.core.features import extract_many as extract_many
from mlauvv.framework.core.features import make_features as make_features
from mlauvv.framework.core.hookspecs import hookimpl
from mlauvv.framework.core.types import as_gray
from mlauvv.plugins.edges import CannyEdges, SobelEdges


def _histogram(gray: np.ndarray) -> np.ndarray:
    """256-bin histogram of a uint8 image as int64 (cv2.calcHist is ~5x faster than bincount)."""
    h = cv2.calcHist([gray], [0], None, [256], [0, 256])
    return h.ravel().astype(np.int64)


def _median_from_hist(hist: np.ndarray) -> float:
    """The median exactly as ``np.median`` gives it (mean of the two middle values when even)."""
    n = int(hist.sum())
    cum = np.cumsum(hist)
    lo = int(np.searchsorted(cum, (n - 1) // 2 + 1))  # value of order statistic (n-1)//2
    hi = int(np.searchsorted(cum, n // 2 + 1))  # value of order statistic n//2
    return 0.5 * (lo + hi)


def _entropy_bits(hist: np.ndarray) -> float:
    p = hist[hist > 0].astype(np.float64)
    p /= p.sum()
    # A constant frame has p == [1]: entropy 0 (not NaN: 0 * log 0 terms are dropped above).
    return float(-(p * np.log2(p)).sum()) if p.size > 1 else 0.0


class Stats8Features(Algorithm):
    """The paper's 8 image statistics: mean, std, entropy, max, min, range, % Canny, % Sobel.

    Entropy is in bits over the 256 gray levels (0..8). The edge percentages (0..100) use the
    registered ``canny`` and ``sobel`` edge extractors with their default automatic thresholds,
    so the features see the same edges as the pipelines do.
    """

    feature_names: ClassVar[list[str]] = [
        "mean",
        "std",
        "entropy",
        "max",
        "min",
        "range",
        "canny_pct",
        "sobel_pct",
    ]

    def __init__(self, *, canny_sigma: float = 0.33, sobel_k_sigma: float = 1.0) -> None:
        self.canny_sigma = canny_sigma
        self.sobel_k_sigma = sobel_k_sigma

    def extract(self, image: np.ndarray) -> np.ndarray:
        """``(H, W)`` uint8 -> ``(8,)`` float64, always finite."""
        gray = np.ascontiguousarray(as_gray(image, name="features 'stats8' input"))
        hist = _histogram(gray)
        mean, std = cv2.meanStdDev(gray)
        lo, hi, _, _ = cv2.minMaxLoc(gray)
        n = float(gray.size)
        # The median from the histogram gives CannyEdges its own automatic thresholds without
        # a second full sort of the frame (np.median would cost as much as Canny itself).
        med = _median_from_hist(hist)
        low = max(0.0, (1.0 - self.canny_sigma) * med)
        high = max(min(255.0, (1.0 + self.canny_sigma) * med), low + 1.0)
        canny = CannyEdges(low=low, high=high).extract(gray)
        sobel = SobelEdges(k_sigma=self.sobel_k_sigma).extract(gray)
        return np.array(
            [
                float(mean[0, 0]),
                float(std[0, 0]),
                _entropy_bits(hist),
                float(hi),
                float(lo),
                float(hi - lo),
                100.0 * cv2.countNonZero(canny) / n,
                100.0 * cv2.countNonZero(sobel) / n,
            ],
            dtype=np.float64,
        )


class HistogramFeatures(Algorithm):
    """Normalised gray-level histogram in ``bins`` equal bins over 0..255 (sums to 1)."""

    def __init__(self, *, bins: int = 16) -> None:
        self.bins = bins

    @property
    def feature_names(self) -> list[str]:
        return [f"hist_{i:02d}" for i in range(self._bins())]

    def _bins(self) -> int:
        b = self.bins
        if not isinstance(b, int | np.integer) or not 1 <= b <= 256 or 256 % int(b):
            raise ConfigError(f"features 'hist': bins must divide 256 (1..256), got {b!r}")
        return int(b)

    def extract(self, image: np.ndarray) -> np.ndarray:
        """``(H, W)`` uint8 -> ``(bins,)`` float64 summing to 1."""
        b = self._bins()
        gray = np.ascontiguousarray(as_gray(image, name="features 'hist' input"))
        h = _histogram(gray).reshape(b, 256 // b).sum(axis=1).astype(np.float64)
        return h / h.sum()


class MomentFeatures(Algorithm):
    """Skewness and excess kurtosis of the gray levels.

    Both divide by the standard deviation, so they are undefined for a constant frame: that
    raises :class:`InputError` rather than returning NaN that a selector would choke on later.
    """

    feature_names: ClassVar[list[str]] = ["skewness", "kurtosis"]

    def __init__(self) -> None:
        pass

    def extract(self, image: np.ndarray) -> np.ndarray:
        """``(H, W)`` uint8 -> ``(2,)`` float64; :class:`InputError` for a constant frame."""
        gray = as_gray(image, name="features 'moments' input")
        hist = _histogram(np.ascontiguousarray(gray)).astype(np.float64)
        levels = np.arange(256, dtype=np.float64)
        p = hist / hist.sum()
        mu = float(p @ levels)
        var = float(p @ (levels - mu) ** 2)
        if var <= 0.0:
            raise InputError(
                "features 'moments': skewness and kurtosis are undefined for a constant frame "
                f"(all pixels {int(gray.flat[0])}, standard deviation 0)"
            )
        z = (levels - mu) / np.sqrt(var)
        return np.array([p @ z**3, p @ z**4 - 3.0], dtype=np.float64)


@hookimpl
def mlauvv_register(registrar) -> None:
    registrar.add(
        "features", "stats8", Stats8Features, "the paper's 8 statistics (mean..% Sobel edges)"
    )
    registrar.add("features", "hist", HistogramFeatures, "normalised gray histogram (bins)")
    registrar.add("features", "moments", MomentFeatures, "skewness and kurtosis of gray levels")
