"""Lock-on features: cues that predict whether a matching pipeline will lock on to the map.

Plugin ``lock`` of space ``features`` (registered like ``stats8``): a gray frame ->
7 float64 values, computed on the frame halved in each direction (cheap: well under a
millisecond at 288x360, so selection stays within its per-frame budget):

* ``edge_density``: share of Canny edge pixels (median-relative thresholds) -- matchers on edge
  maps need edges;
* ``grad_coherence``: the structure tensor's global coherence ``(l1 - l2) / (l1 + l2)`` over
  the frame -- near 1 when all gradients point one way (roads, field rows: the match slides
  along them), near 0 for isotropic texture;
* ``orient_entropy``: entropy (bits, 8 bins over 0..180 degrees) of magnitude-weighted
  gradient orientations of the pixels with above-mean gradient -- the same question from the distribution side;
* ``texture_entropy``: entropy (bits, 16 bins) of the gradient magnitudes relative to their
  mean + 2 standard deviations (about the 95th percentile) -- how much texture at how many strengths;
* ``grad_energy``: mean gradient magnitude (gray levels per pixel) -- contrast that survives
  blur;
* ``selfmatch_x`` / ``selfmatch_y``: normalised cross-correlation of the frame with itself
  shifted 2 quarter-resolution pixels along x / y -- a cheap pre-match: a sharp correlation peak
  (low value) localises precisely, a broad one (near 1: smooth or repetitive along that axis)
  lets a template match drift.

Every feature is defined for a constant frame (no gradients: coherence 0, entropies 0,
self-match 1), so the extractor never returns NaN.
"""

from __future__ import annotations

from typing import ClassVar

import cv2
import numpy as np

from mlauvv.framework.core.base import Algorithm
from mlauvv.framework.core.hookspecs import hookimpl
from mlauvv.framework.core.types import as_gray

SHIFT = 4


def _entropy(counts: np.ndarray) -> float:
    p = counts[counts > 0].astype(np.float64)
    if p.size <= 1:
        return 0.0
    p /= p.sum()
    return float(-(p * np.log2(p)).sum())


def _median(gray: np.ndarray) -> float:
    """Median gray level from the histogram (no sort of the frame)."""
    cum = np.cumsum(cv2.calcHist([gray], [0], None, [256], [0, 256]).ravel())
    return float(np.searchsorted(cum, 0.5 * cum[-1]))


def _self_match(small: np.ndarray) -> tuple[float, float]:
    """NCC of the frame (quarter resolution) with itself shifted 2 px along x and along y."""
    q = cv2.resize(small, (max(1, small.shape[1] // 2), max(1, small.shape[0] // 2)),
                   interpolation=cv2.INTER_AREA).astype(np.float32)  # fmt: skip
    h, w = q.shape
    s = SHIFT // 2
    if h <= 2 * s + 2 or w <= 2 * s + 2 or float(q.std()) < 1e-6:
        return 1.0, 1.0  # a flat frame correlates with itself anywhere: nothing to lock on to
    # One matchTemplate call gives the correlation at every shift in -s..s on both axes.
    res = cv2.matchTemplate(q, q[s : h - s, s : w - s], cv2.TM_CCOEFF_NORMED)
    res = np.nan_to_num(res, nan=1.0)
    return float(0.5 * (res[s, 0] + res[s, 2 * s])), float(0.5 * (res[0, s] + res[2 * s, s]))


class LockFeatures(Algorithm):
    """Seven lock-on cues of a frame (see the module docstring), at half resolution."""

    feature_names: ClassVar[list[str]] = [
        "edge_density",
        "grad_coherence",
        "orient_entropy",
        "texture_entropy",
        "grad_energy",
        "selfmatch_x",
        "selfmatch_y",
    ]

    def __init__(self, *, canny_sigma: float = 0.33) -> None:
        self.canny_sigma = canny_sigma

    def extract(self, image: np.ndarray) -> np.ndarray:
        """``(H, W)`` uint8 (or BGR) -> ``(7,)`` float64, always finite."""
        gray = np.ascontiguousarray(as_gray(image, name="features 'lock' input"))
        small = cv2.resize(gray, (max(1, gray.shape[1] // 2), max(1, gray.shape[0] // 2)),
                           interpolation=cv2.INTER_AREA)  # fmt: skip
        med = _median(small)
        low = max(0.0, (1.0 - self.canny_sigma) * med)
        high = max(min(255.0, (1.0 + self.canny_sigma) * med), low + 1.0)
        edges = cv2.Canny(small, low, high)
        f = small.astype(np.float32)
        gx = cv2.Sobel(f, cv2.CV_32F, 1, 0, ksize=3).ravel()
        gy = cv2.Sobel(f, cv2.CV_32F, 0, 1, ksize=3).ravel()
        jxx, jyy, jxy = float(gx @ gx), float(gy @ gy), float(gx @ gy)
        tr = jxx + jyy
        coherence = float(np.sqrt((jxx - jyy) ** 2 + 4 * jxy * jxy) / tr) if tr > 1e-9 else 0.0
        mag, ang = cv2.cartToPolar(gx, gy, angleInDegrees=True)
        m, sd = cv2.meanStdDev(mag)
        mean, scale = float(m[0, 0]), float(m[0, 0] + 2.0 * sd[0, 0])  # scale ~ 95th percentile
        # Orientation mod 180 in 8 bins: angle in [0, 360) * 8/180 in [0, 16), & 7 folds it.
        obin = ((ang * (8 / 180.0)).astype(np.uint8) & 7).reshape(1, -1)
        strong = (mag > mean).astype(np.uint8).reshape(1, -1)
        orient = (
            cv2.calcHist([obin], [0], strong, [8], [0, 8]).ravel() if tr > 1e-9 else np.zeros(1)
        )
        tbin = (np.minimum(mag * (16.0 / scale), 15.0).astype(np.uint8).reshape(1, -1)
                if scale > 1e-9 else None)  # fmt: skip
        tex = (
            cv2.calcHist([tbin], [0], None, [16], [0, 16]).ravel()
            if tbin is not None
            else np.zeros(1)
        )
        sx, sy = _self_match(small)
        return np.array(
            [
                cv2.countNonZero(edges) / float(edges.size),
                min(max(coherence, 0.0), 1.0),
                _entropy(np.asarray(orient)),
                _entropy(np.asarray(tex)),
                mean / 8.0,  # Sobel 3x3 gain is 8 per gray level
                sx,
                sy,
            ],
            dtype=np.float64,
        )


@hookimpl
def mlauvv_register(registrar) -> None:
    registrar.add(
        "features", "lock", LockFeatures,
        "lock-on cues: edge density, gradient coherence, texture entropy, self-match",
    )  # fmt: skip
