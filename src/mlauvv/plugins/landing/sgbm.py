"""OpenCV's semi-global block matching as a landing distance source, for comparison.

Same contract and the same plane/Ed stage as :class:`~mlauvv.plugins.landing.stereo.ZnccStereo`;
only the disparities differ: a dense SGBM map over the box, sampled on a regular grid.
"""

from __future__ import annotations

import math
import time

import cv2
import numpy as np

from mlauvv.errors import ConfigError
from mlauvv.plugins.landing.distance import StereoDistanceBase
from mlauvv.plugins.landing.stereo import Box, StereoMatches, check_pair


class SgbmStereo(StereoDistanceBase):
    """cv2.StereoSGBM disparities in the box -> RANSAC plane -> Ed (baseline for ZNCC)."""

    label = "sgbm"

    def __init__(
        self,
        *,
        num_disparities: int = 16,
        min_disparity: int = 0,
        block_size: int = 7,
        uniqueness: int = 10,
        sample_step: int = 4,
        ransac_iterations: int = 64,
        ransac_threshold_px: float = 0.5,
        min_inliers: int = 6,
        bootstrap_max_disparity: int = 128,
        seed: int = 0,
    ) -> None:
        self.num_disparities = num_disparities
        self.min_disparity = min_disparity
        self.block_size = block_size
        self.uniqueness = uniqueness
        self.sample_step = sample_step
        self.ransac_iterations = ransac_iterations
        self.ransac_threshold_px = ransac_threshold_px
        self.min_inliers = min_inliers
        self.bootstrap_max_disparity = bootstrap_max_disparity
        self.seed = seed

    def disparity_range(self, disparity_prior: float | None) -> tuple[int, int]:
        """``(lo, n)``: first disparity and SGBM's count (a multiple of 16).

        Without a prior SGBM searches ``min_disparity .. bootstrap_max_disparity`` densely.
        """
        if disparity_prior is None:
            span = max(self.num_disparities, self.bootstrap_max_disparity - self.min_disparity)
            return int(self.min_disparity), 16 * max(1, math.ceil(span / 16))
        self._check_prior(disparity_prior)
        n = 16 * max(1, math.ceil(self.num_disparities / 16))
        return round(disparity_prior - n / 2), n

    def disparity_map(
        self, left: np.ndarray, right: np.ndarray, box: Box, *, disparity_prior: float | None = None
    ) -> np.ndarray:
        """Float32 (h, w) disparities of the pixels of ``box``; NaN where SGBM found none."""
        if not (isinstance(self.block_size, int) and self.block_size >= 3 and self.block_size % 2):
            raise ConfigError(
                f"landing 'sgbm': block_size must be an odd integer >= 3, got {self.block_size!r}"
            )
        lg, rg = check_pair(left, right)
        lo, n = self.disparity_range(disparity_prior)
        x, y, w, h = box
        pad = self.block_size
        # Crop a band: SGBM needs lo + n columns left of a pixel to search all disparities.
        c0 = max(0, x - max(lo + n, 0) - pad)
        c1 = min(lg.shape[1], x + w + pad + max(-lo, 0))
        r0, r1 = max(0, y - pad), min(lg.shape[0], y + h + pad)
        bs = self.block_size
        sgbm = cv2.StereoSGBM_create(
            minDisparity=lo,
            numDisparities=n,
            blockSize=bs,
            P1=8 * bs * bs,
            P2=32 * bs * bs,
            uniquenessRatio=int(self.uniqueness),
            disp12MaxDiff=1,
            mode=cv2.STEREO_SGBM_MODE_SGBM,
        )
        disp = sgbm.compute(
            np.ascontiguousarray(lg[r0:r1, c0:c1]), np.ascontiguousarray(rg[r0:r1, c0:c1])
        )
        d = disp.astype(np.float32) / 16.0
        d[disp < lo * 16] = np.nan  # SGBM marks failures with minDisparity - 1
        return d[y - r0 : y - r0 + h, x - c0 : x - c0 + w]

    def _matches(self, lg, rg, box, *, disparity_prior, timings):
        t0 = time.perf_counter()
        d = self.disparity_map(lg, rg, box, disparity_prior=disparity_prior)
        step = max(1, int(self.sample_step))
        sub = d[::step, ::step]
        rows, cols = np.nonzero(np.isfinite(sub))
        vals = sub[rows, cols].astype(float)
        uv = np.column_stack([box[0] + cols * step, box[1] + rows * step]).astype(float)
        # Flat regions give no texture to match: count pixels with gradient as "keypoints".
        patch = lg[box[1] : box[1] + box[3], box[0] : box[0] + box[2]]
        textured = int((cv2.Laplacian(patch, cv2.CV_16S)[::step, ::step] != 0).sum())
        pos = vals >= 0.5  # as ZNCC: within precision of zero is infinity
        timings["matching"] = (time.perf_counter() - t0) * 1e3
        return StereoMatches(
            uv[pos], vals[pos], np.ones(int(pos.sum())), textured, int((~pos).sum())
        )
