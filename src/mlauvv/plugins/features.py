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

from collections.abc import Sequence
from typing import ClassVar

import cv2
import numpy as np

from mlauvv.errors import ConfigError, InputError
from mlauvv.framework.core.base import Algorithm
from mlauvv.framework.core.hookspecs import hookimpl
from mlauvv.framework.core.registry import Registries, registries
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


class FeatureSet:
    """Concatenation of named extractors, e.g. ``FeatureSet(["stats8", "hist"])``.

    ``extract`` returns the concatenated ``(n,)`` float64 vector; ``feature_names`` lists the
    names in the same order (duplicates are refused at construction).
    """

    def __init__(self, names: Sequence[str], *, regs: Registries | None = None) -> None:
        if isinstance(names, str):
            names = [names]
        names = [str(n).strip() for n in names]
        if not names or not all(names):
            raise ConfigError(
                f"feature spec {'+'.join(names)!r} must name at least one extractor, "
                "e.g. 'stats8' or 'stats8+hist'"
            )
        regs = regs or registries()
        self.names = names
        self.extractors = [regs.features.create(n) for n in names]
        self.feature_names: list[str] = []
        for ex in self.extractors:
            for f in ex.feature_names:
                if f in self.feature_names:
                    raise ConfigError(f"feature spec {self.spec!r}: feature {f!r} appears twice")
                self.feature_names.append(f)

    @property
    def spec(self) -> str:
        return "+".join(self.names)

    def extract(self, image: np.ndarray) -> np.ndarray:
        """``(H, W)`` uint8 -> ``(len(feature_names),)`` float64."""
        gray = as_gray(image, name=f"features {self.spec!r} input")
        parts = [np.asarray(ex.extract(gray), dtype=np.float64).ravel() for ex in self.extractors]
        out = np.concatenate(parts)
        if out.shape != (len(self.feature_names),):
            raise InputError(
                f"features {self.spec!r}: extractors returned {out.shape[0]} values for "
                f"{len(self.feature_names)} names"
            )
        return out

    def get_params(self, deep: bool = False) -> dict[str, object]:
        return {"spec": self.spec}

    def __repr__(self) -> str:
        return f"FeatureSet({self.spec!r})"


def make_features(spec: str = "stats8", *, regs: Registries | None = None) -> FeatureSet:
    """Build the extractor for a spec such as ``"stats8"`` or ``"stats8+hist"``."""
    if not isinstance(spec, str):
        raise ConfigError(f"feature spec must be a string like 'stats8+hist', got {spec!r}")
    return FeatureSet(spec.split("+"), regs=regs)


def extract_many(
    features: FeatureSet, images: Sequence[np.ndarray], *, names: Sequence[str] | None = None
) -> np.ndarray:
    """Stack features of many images into ``(n_images, n_features)`` float64.

    An extractor's :class:`InputError` is re-raised naming the frame (``names[i]`` or its index).
    """
    rows = []
    for i, img in enumerate(images):
        try:
            rows.append(features.extract(img))
        except InputError as exc:
            who = names[i] if names is not None else f"#{i}"
            raise InputError(f"frame {who}: {exc}") from exc
    if not rows:
        return np.empty((0, len(features.feature_names)), dtype=np.float64)
    return np.vstack(rows)


@hookimpl
def mlauvv_register(registrar) -> None:
    registrar.add(
        "features", "stats8", Stats8Features, "the paper's 8 statistics (mean..% Sobel edges)"
    )
    registrar.add("features", "hist", HistogramFeatures, "normalised gray histogram (bins)")
    registrar.add("features", "moments", MomentFeatures, "skewness and kurtosis of gray levels")
