"""Safe landing areas: flat, level, clear, large enough and textured enough to track.

The paper's criteria, measured from sparse stereo: square candidate boxes the size of the UAV's
footprint plus a margin on the ground (sized from the median scene depth) slide over the left
image; in each, a RANSAC disparity plane gives the flatness (inlier residual in metres), the
share of points off the plane (obstacles), the slope against the world vertical (from the
attitude), and the keypoint density (texture). Boxes passing every threshold are ranked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mlauvv.errors import ConfigError
from mlauvv.framework.core.base import Algorithm
from mlauvv.framework.core.stereo_geometry import StereoRig, attitude_matrix
from mlauvv.plugins.landing.distance import iou
from mlauvv.plugins.landing.plane import plane_residual_m, plane_slope_deg, ransac_plane
from mlauvv.plugins.landing.stereo import Box, ZnccStereo, check_pair


@dataclass(frozen=True)
class SafeArea:
    """A ranked candidate: ``box`` (x, y, w, h) px, ``score`` in [0, 1] (higher is better)."""

    box: Box
    score: float
    residual_m: float
    slope_deg: float
    outlier_fraction: float
    match_fraction: float
    n_points: int
    depth_m: float


class SafeAreaDetector(Algorithm):
    """Ranked safe landing boxes from a rectified pair (flatness, slope, size, texture)."""

    def __init__(
        self,
        *,
        footprint_m: float = 0.5,
        margin_m: float = 0.25,
        max_residual_m: float = 0.08,
        max_slope_deg: float = 5.0,
        max_outlier_fraction: float = 0.1,
        plane_threshold_px: float = 0.25,
        min_match_fraction: float = 0.5,
        min_points: int = 12,
        stride: float = 0.5,
        max_candidates: int = 5,
        num_disparities: int = 32,
        max_keypoints: int = 3000,
        seed: int = 0,
    ) -> None:
        self.footprint_m = footprint_m
        self.margin_m = margin_m
        self.max_residual_m = max_residual_m
        self.max_slope_deg = max_slope_deg
        self.max_outlier_fraction = max_outlier_fraction
        self.plane_threshold_px = plane_threshold_px
        self.min_match_fraction = min_match_fraction
        self.min_points = min_points
        self.stride = stride
        self.max_candidates = max_candidates
        self.num_disparities = num_disparities
        self.max_keypoints = max_keypoints
        self.seed = seed

    def side_m(self) -> float:
        """Ground side of a candidate box: the footprint plus a margin on each side."""
        return float(self.footprint_m + 2 * self.margin_m)

    def detect(
        self,
        left: np.ndarray,
        right: np.ndarray,
        *,
        rig: StereoRig,
        attitude: tuple[float, float, float] = (0.0, 0.0, 0.0),
        disparity_prior: float | None = None,
    ) -> list[SafeArea]:
        """Safe boxes, best first (at most ``max_candidates``; may be empty).

        Empty when the image has no texture, no stereo points, or when the footprint does not
        fit in the image at the scene's depth (too close to the ground to choose any more).
        """
        if self.footprint_m <= 0 or self.margin_m < 0 or not 0 < self.stride <= 1:
            raise ConfigError(
                "landing 'safe-area': footprint_m > 0, margin_m >= 0, 0 < stride <= 1"
            )
        lg, rg = check_pair(left, right)
        h, w = lg.shape
        stereo = ZnccStereo(num_disparities=self.num_disparities, max_keypoints=self.max_keypoints)
        m = stereo.match(lg, rg, None, disparity_prior=disparity_prior)
        if len(m.disparity) < self.min_points:
            return []
        depth = rig.fb / float(np.median(m.disparity))
        side = round(rig.camera.fx * self.side_m() / depth)
        if side < 8 or side > min(h, w):
            return []
        step = max(1, round(side * self.stride))
        r_wc = attitude_matrix(*attitude)
        rng = np.random.default_rng(self.seed)
        kp = m.keypoints if m.keypoints is not None else np.zeros((0, 2), int)
        found: list[SafeArea] = []
        for y in range(0, h - side + 1, step):
            for x in range(0, w - side + 1, step):
                cand = self._judge((x, y, side, side), m.uv, m.disparity, kp, rig, r_wc, rng)
                if cand is not None:
                    found.append(cand)
        found.sort(key=lambda c: -c.score)
        kept: list[SafeArea] = []
        for c in found:
            if all(iou(c.box, k.box) < 0.25 for k in kept):
                kept.append(c)
            if len(kept) >= self.max_candidates:
                break
        return kept

    def _judge(self, box, uv, d, kp, rig, r_wc, rng) -> SafeArea | None:
        x, y, s, _ = box
        sel = (uv[:, 0] >= x) & (uv[:, 0] < x + s) & (uv[:, 1] >= y) & (uv[:, 1] < y + s)
        n = int(sel.sum())
        n_kp = int(
            ((kp[:, 0] >= x) & (kp[:, 0] < x + s) & (kp[:, 1] >= y) & (kp[:, 1] < y + s)).sum()
        )
        if n < self.min_points or n_kp == 0:
            return None
        match_fraction = n / n_kp
        if match_fraction < self.min_match_fraction:
            return None  # keypoints that found no partner: occlusion or repetitive clutter
        fit = ransac_plane(
            uv[sel], d[sel], rng, iterations=48, threshold_px=self.plane_threshold_px
        )
        if fit is None:
            return None
        outliers = 1.0 - float(fit.inliers.mean())
        residual = plane_residual_m(fit, d[sel], rig)
        slope = plane_slope_deg(fit.coef, rig, r_wc)
        if (
            outliers > self.max_outlier_fraction
            or residual > self.max_residual_m
            or slope > self.max_slope_deg
        ):
            return None
        # Score: every criterion's headroom, plus closeness to the image centre (less travel).
        h, w = rig.camera.height, rig.camera.width
        off = math.hypot(x + s / 2 - w / 2, y + s / 2 - h / 2) / math.hypot(w / 2, h / 2)
        score = (
            0.25 * (1 - outliers / max(self.max_outlier_fraction, 1e-9))
            + 0.25 * (1 - residual / self.max_residual_m)
            + 0.2 * (1 - slope / self.max_slope_deg)
            + 0.15 * match_fraction
            + 0.15 * (1 - off)
        )
        return SafeArea(
            box=(int(x), int(y), int(s), int(s)),
            score=float(score),
            residual_m=residual,
            slope_deg=slope,
            outlier_fraction=outliers,
            match_fraction=match_fraction,
            n_points=n,
            depth_m=float(rig.fb / np.median(d[sel][fit.inliers])),
        )
