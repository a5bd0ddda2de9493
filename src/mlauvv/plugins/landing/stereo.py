"""Stereo distance to the landing area (the third paper's distance module).

FAST keypoints on the left image; ZNCC matching along the epipolar line (the same row of the
rectified right image, optionally a few rows either side) within a disparity window of
``num_disparities`` (the paper's 16-pixel box by default); parabolic sub-pixel refinement; a
left-right consistency check; ``Z = f B / d``; RANSAC on a disparity plane to reject outliers;
``Ed = mean(Z_i)`` over the inliers inside the landing box; horizontal displacement from the
distance and the attitude angle ``alpha`` (``horizontal = Ed sin(alpha)``).

The box is centred on a disparity prior (the previous frame's, or ``f B / altitude``); without
one, a wide search on the strongest keypoints places it (``bootstrap_max_disparity``).

ZNCC is vectorised: right-image window sums come from box filters, and each keypoint's patch is
correlated with all its candidates in one ``einsum``; there is no per-pixel Python loop.
"""

from __future__ import annotations

import time

import cv2
import numpy as np

from mlauvv.errors import ConfigError
from mlauvv.plugins.landing.distance import (
    Box,
    StereoDistanceBase,
    StereoEstimate,
    StereoMatches,
    check_box,
    check_pair,
    distance_from_matches,
)

__all__ = [  # the distance contract is re-exported: callers import it from here
    "Box",
    "StereoEstimate",
    "StereoMatches",
    "ZnccStereo",
    "check_box",
    "check_pair",
    "detect_fast",
    "distance_from_matches",
]


def detect_fast(
    gray: np.ndarray, region: Box, *, threshold: int, max_points: int, border: int
) -> np.ndarray:
    """FAST-9 corners inside ``region`` and ``border`` px from the image edge: int (n, 2) (x, y),
    strongest first, at most ``max_points``."""
    h, w = gray.shape
    x0, y0 = max(region[0], border), max(region[1], border)
    x1, y1 = min(region[0] + region[2], w - border), min(region[1] + region[3], h - border)
    if x1 <= x0 or y1 <= y0:
        return np.zeros((0, 2), int)
    fast = cv2.FastFeatureDetector_create(threshold=int(threshold), nonmaxSuppression=True)
    kps = fast.detect(np.ascontiguousarray(gray[y0:y1, x0:x1]), None)
    if not kps:
        return np.zeros((0, 2), int)
    pts = np.array([k.pt for k in kps], dtype=float)
    resp = np.array([k.response for k in kps])
    order = np.argsort(-resp, kind="stable")[:max_points]
    return np.rint(pts[order]).astype(int) + np.array([x0, y0])


class _WindowStats:
    """Per-pixel window sums of an image for ZNCC: ``mean`` and ``norm`` = sqrt(sum (x-mean)^2)."""

    def __init__(self, img: np.ndarray, window: int):
        f = img.astype(np.float32)
        n = window * window
        s = cv2.boxFilter(f, -1, (window, window), normalize=False, borderType=cv2.BORDER_CONSTANT)
        s2 = cv2.boxFilter(
            f * f, -1, (window, window), normalize=False, borderType=cv2.BORDER_CONSTANT
        )
        self.f = f
        self.mean = s / n
        self.norm = np.sqrt(np.maximum(s2 - s * s / n, 0.0))
        self.windows = np.lib.stride_tricks.sliding_window_view(f, (window, window))
        self.half = window // 2


def _zncc_scores(
    ref: _WindowStats, other: _WindowStats, xs: np.ndarray, ys: np.ndarray, dx: np.ndarray, dy
) -> np.ndarray:
    """ZNCC of ``ref`` patches at (xs, ys) (n,) with ``other`` patches at (xs + dx, ys + dy),
    ``dx`` int (n, D), ``dy`` an int or int (n,). Float32 (n, D); -2 where a candidate window
    leaves the image."""
    h, w = ref.f.shape
    half = ref.half
    lp = ref.windows[ys - half, xs - half].reshape(len(xs), -1)
    l0 = lp - ref.mean[ys, xs][:, None]
    lnorm = ref.norm[ys, xs]
    cx = xs[:, None] + dx
    cy = np.broadcast_to(np.asarray(ys + dy)[:, None], cx.shape)
    ok = (cx >= half) & (cx < w - half) & (cy >= half) & (cy < h - half)
    cxc = np.clip(cx, half, w - half - 1)
    cyc = np.clip(cy, half, h - half - 1)
    rp = other.windows[cyc - half, cxc - half].reshape(len(xs), dx.shape[1], -1)
    # sum(l0 * (r - mean_r)) = sum(l0 * r) since l0 sums to zero.
    num = np.einsum("nk,ndk->nd", l0, rp, optimize=False)
    den = lnorm[:, None] * other.norm[cyc, cxc]
    with np.errstate(divide="ignore", invalid="ignore"):
        score = np.where((den > 1e-6) & ok, num / den, -2.0)
    return score.astype(np.float32)


class ZnccStereo(StereoDistanceBase):
    """FAST + ZNCC epipolar matching, sub-pixel, left-right check, RANSAC plane, Ed = mean Z."""

    label = "zncc"

    def __init__(
        self,
        *,
        num_disparities: int = 16,
        min_disparity: int = 0,
        window: int = 11,
        row_tolerance: int = 0,
        fast_threshold: int = 12,
        max_keypoints: int = 500,
        min_score: float = 0.7,
        min_patch_std: float = 2.0,
        lr_tolerance: float = 1.0,
        ransac_iterations: int = 64,
        ransac_threshold_px: float = 0.5,
        min_inliers: int = 6,
        bootstrap_max_disparity: int = 128,
        min_valid_disparity: float = 0.5,
        seed: int = 0,
    ) -> None:
        self.num_disparities = num_disparities
        self.min_disparity = min_disparity
        self.window = window
        self.row_tolerance = row_tolerance
        self.fast_threshold = fast_threshold
        self.max_keypoints = max_keypoints
        self.min_score = min_score
        self.min_patch_std = min_patch_std
        self.lr_tolerance = lr_tolerance
        self.ransac_iterations = ransac_iterations
        self.ransac_threshold_px = ransac_threshold_px
        self.min_inliers = min_inliers
        self.bootstrap_max_disparity = bootstrap_max_disparity
        self.min_valid_disparity = min_valid_disparity
        self.seed = seed

    def _check_params(self) -> None:
        if not (isinstance(self.window, int) and self.window >= 3 and self.window % 2 == 1):
            raise ConfigError(
                f"landing 'zncc': window must be an odd integer >= 3, got {self.window!r}"
            )
        if not (isinstance(self.num_disparities, int) and self.num_disparities >= 3):
            raise ConfigError(
                f"landing 'zncc': num_disparities must be an integer >= 3, got {self.num_disparities!r}"
            )
        if self.row_tolerance < 0 or self.max_keypoints < 1 or self.min_inliers < 3:
            raise ConfigError(
                "landing 'zncc': row_tolerance >= 0, max_keypoints >= 1, min_inliers >= 3"
            )

    def disparity_range(self, disparity_prior: float | None) -> tuple[int, int]:
        """``(lo, hi)``: the integer disparities searched, ``hi - lo = num_disparities - 1``."""
        if disparity_prior is None:
            lo = int(self.min_disparity)
        else:
            self._check_prior(disparity_prior)
            lo = round(disparity_prior - self.num_disparities / 2)
        return lo, lo + self.num_disparities - 1

    def match(
        self,
        left: np.ndarray,
        right: np.ndarray,
        region: Box | None = None,
        *,
        disparity_prior: float | None = None,
        timings: dict[str, float] | None = None,
    ) -> StereoMatches:
        """Sparse matches of FAST keypoints of ``region`` (default: the whole left image)."""
        self._check_params()
        t0 = time.perf_counter()
        lg, rg = check_pair(left, right)
        h, w = lg.shape
        lo, hi = self.disparity_range(disparity_prior)
        ls, rs = _WindowStats(lg, self.window), _WindowStats(rg, self.window)
        t1 = time.perf_counter()
        half = self.window // 2
        border = half + self.row_tolerance
        pts = detect_fast(
            lg,
            region or (0, 0, w, h),
            threshold=self.fast_threshold,
            max_points=self.max_keypoints,
            border=border,
        )
        n_kp = len(pts)
        empty = StereoMatches(
            np.zeros((0, 2)), np.zeros(0), np.zeros(0), n_kp, keypoints=pts, search_range=(lo, hi)
        )
        if n_kp == 0:
            self._time(timings, t0, t1)
            return empty
        xs, ys = pts[:, 0], pts[:, 1]
        textured = ls.norm[ys, xs] / self.window >= self.min_patch_std
        xs, ys = xs[textured], ys[textured]
        if disparity_prior is None and self.bootstrap_max_disparity > hi:
            lo, hi = self._bootstrap(ls, rs, xs, ys, lo)
        disp, c0, good = self._match_at(ls, rs, xs, ys, lo, hi)
        # A disparity within matching precision of zero is a point at infinity: no distance.
        nonpos = good & (disp < self.min_valid_disparity)
        good &= disp >= self.min_valid_disparity
        self._time(timings, t0, t1)
        return StereoMatches(
            uv=np.column_stack([xs[good], ys[good]]).astype(float),
            disparity=disp[good].astype(float),
            score=c0[good],
            n_keypoints=n_kp,
            n_rejected_nonpositive=int(nonpos.sum()),
            keypoints=pts,
            search_range=(int(lo), int(hi)),
        )

    def _bootstrap(self, ls, rs, xs, ys, lo: int) -> tuple[int, int]:
        """Without a prior: a wide search on the strongest keypoints centres the narrow box.

        The paper's 16-pixel box only covers one range band; its centre comes from the median
        disparity of up to 64 keypoints matched over ``min_disparity .. bootstrap_max``.
        """
        n = min(len(xs), 64)
        disp, _, good = self._match_at(
            ls, rs, xs[:n], ys[:n], lo, int(self.bootstrap_max_disparity)
        )
        if good.sum() < 5:
            return lo, lo + self.num_disparities - 1
        return self.disparity_range(float(np.median(disp[good])))

    def _match_at(self, ls, rs, xs, ys, lo: int, hi: int):
        """ZNCC over disparities lo..hi, parabolic sub-pixel peak, left-right check.

        Returns ``(disparity float (n,), peak score (n,), good bool (n,))``.
        """
        h, w = ls.f.shape
        half = self.window // 2
        # Candidates lo-1 .. hi+1: the outer two only serve the parabola of an edge peak.
        ds = np.arange(lo - 1, hi + 2)
        dx = -np.broadcast_to(ds, (len(xs), len(ds)))
        best = np.full((len(xs), len(ds)), -2.0, np.float32)
        best_dy = np.zeros(len(xs), int)
        for dy in range(-self.row_tolerance, self.row_tolerance + 1):
            sc = _zncc_scores(ls, rs, xs, ys, dx, dy)
            better = sc.max(axis=1) > best.max(axis=1)
            best[better] = sc[better]
            best_dy[better] = dy
        k = np.argmax(best[:, 1:-1], axis=1) + 1
        rows = np.arange(len(xs))
        c0 = best[rows, k].astype(float)
        cm, cp = best[rows, k - 1].astype(float), best[rows, k + 1].astype(float)
        interior = (cm > -2) & (cp > -2) & (c0 >= cm) & (c0 >= cp)
        denom = cm - 2 * c0 + cp
        with np.errstate(divide="ignore", invalid="ignore"):
            delta = np.where(denom < -1e-9, 0.5 * (cm - cp) / denom, 0.0)
        disp = ds[k] + np.clip(delta, -0.5, 0.5)
        good = interior & (c0 >= self.min_score)
        # Left-right check: the right patch must pick (nearly) the same disparity back.
        xr = xs - ds[k]
        good &= (xr >= half) & (xr < w - half)
        xr_c = np.clip(xr, half, w - half - 1)
        yr = np.clip(ys + best_dy, half, h - half - 1)
        back = _zncc_scores(
            rs, ls, xr_c, yr, np.broadcast_to(ds[1:-1], (len(xs), len(ds) - 2)), -best_dy
        )
        d_back = ds[1:-1][np.argmax(back, axis=1)]
        good &= np.abs(d_back - ds[k]) <= self.lr_tolerance
        return disp, c0, good

    @staticmethod
    def _time(timings: dict[str, float] | None, t0: float, t1: float) -> None:
        if timings is not None:
            timings["preprocess"] = (t1 - t0) * 1e3
            timings["matching"] = (time.perf_counter() - t1) * 1e3

    def _matches(self, lg, rg, box, *, disparity_prior, timings):
        return self.match(lg, rg, box, disparity_prior=disparity_prior, timings=timings)
