"""The contract every landing distance source shares, and the stage after the disparities.

``StereoMatches`` (sparse disparities of the left image) go through
:func:`distance_from_matches`: RANSAC on a disparity plane ``d = a u + b v + c``, least-squares
refinement on its inliers, the paper's ``Ed = mean(Z_i)`` with ``Z = f B / d``, the range to the
box centre on the plane and the trigonometry ``height = range cos(alpha)``,
``horizontal = range sin(alpha)`` (alpha from the pixel ray and the attitude).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from mlauvv.errors import InputError
from mlauvv.framework.core.base import Algorithm
from mlauvv.framework.core.stereo_geometry import (
    StereoRig,
    attitude_matrix,
    horizontal_displacement,
    pixel_rays,
)
from mlauvv.framework.core.types import Measurement, as_gray
from mlauvv.plugins.landing.plane import PlaneFit, plane_slope_deg, ransac_inliers, refine_plane

Box = tuple[int, int, int, int]
"""A box ``(x, y, w, h)`` in pixels: left column, top row, width, height."""


def check_pair(left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gray uint8 views of a stereo pair; :class:`InputError` when the sizes differ."""
    lg = as_gray(left, name="stereo left image")
    rg = as_gray(right, name="stereo right image")
    if lg.shape != rg.shape:
        raise InputError(
            f"stereo pair: left image is {lg.shape[1]}x{lg.shape[0]} but right image is "
            f"{rg.shape[1]}x{rg.shape[0]}; a rectified pair has one size"
        )
    return lg, rg


def iou(a: Box, b: Box) -> float:
    """Intersection over union of two boxes (x, y, w, h)."""
    x0, y0 = max(a[0], b[0]), max(a[1], b[1])
    x1, y1 = min(a[0] + a[2], b[0] + b[2]), min(a[1] + a[3], b[1] + b[3])
    inter = max(0, x1 - x0) * max(0, y1 - y0)
    union = a[2] * a[3] + b[2] * b[3] - inter
    return inter / union if union > 0 else 0.0


def check_box(box, shape: tuple[int, int]) -> tuple[Box, bool]:
    """``(box as ints, inside)``; :class:`InputError` for a malformed or empty box."""
    try:
        x, y, w, h = (float(v) for v in box)
    except (TypeError, ValueError):
        raise InputError(f"landing box must be (x, y, w, h), got {box!r}") from None
    if not all(math.isfinite(v) for v in (x, y, w, h)) or w < 1 or h < 1:
        raise InputError(f"landing box must be finite with w, h >= 1, got {box!r}")
    b = (round(x), round(y), round(w), round(h))
    inside = b[0] >= 0 and b[1] >= 0 and b[0] + b[2] <= shape[1] and b[1] + b[3] <= shape[0]
    return b, inside


@dataclass(frozen=True, eq=False)
class StereoMatches:
    """Sparse matches: ``uv`` float64 (n, 2) left pixels, ``disparity`` float64 (n,) sub-pixel,
    ``score`` float64 (n,) ZNCC peak; ``n_keypoints`` detected before matching."""

    uv: np.ndarray
    disparity: np.ndarray
    score: np.ndarray
    n_keypoints: int
    n_rejected_nonpositive: int = 0
    keypoints: np.ndarray | None = None
    """All detected keypoints, int (m, 2) (x, y), matched or not (None for dense sources)."""
    search_range: tuple[int, int] | None = None
    """Integer disparities searched, ``(lo, hi)``."""


@dataclass(frozen=True, eq=False)
class StereoEstimate:
    """Distance to the landing box. Lengths in metres, angles in degrees.

    ``ed_m`` is the paper's Ed (mean depth Z of the inlier disparities); ``range_m`` the
    Euclidean distance to the box centre on the fitted plane; ``height_m`` and
    ``horizontal_m`` follow from ``range_m`` and ``alpha_deg``; ``offset_m`` (d_east, d_north).
    Invalid estimates carry NaNs and a ``reason``.
    """

    valid: bool
    reason: str
    ed_m: float = math.nan
    range_m: float = math.nan
    height_m: float = math.nan
    horizontal_m: float = math.nan
    alpha_deg: float = math.nan
    offset_m: tuple[float, float] = (math.nan, math.nan)
    slope_deg: float = math.nan
    plane: PlaneFit | None = None
    matches: StereoMatches | None = None
    n_inliers: int = 0
    timings_ms: dict[str, float] = field(default_factory=dict)
    source: str = ""

    def to_measurement(self) -> Measurement:
        """As a horizontal ``displacement`` measurement (east, north) towards the target."""
        if not self.valid:
            return Measurement.invalid(self.reason, source=self.source)
        return Measurement(
            position=np.array(self.offset_m, dtype=float),
            covariance=None,
            confidence=float(self.n_inliers)
            / max(1, self.matches.n_keypoints if self.matches is not None else 0),
            valid=True,
            reason="",
            source=self.source,
            runtime_ms=float(sum(self.timings_ms.values())),
            kind="displacement",
            extras={"range_m": self.range_m, "height_m": self.height_m, "ed_m": self.ed_m},
        )


def distance_from_matches(
    m: StereoMatches,
    *,
    rig: StereoRig,
    box: Box,
    attitude: tuple[float, float, float],
    timings: dict[str, float],
    source: str,
    rng: np.random.Generator,
    iterations: int,
    threshold_px: float,
    min_inliers: int,
) -> StereoEstimate:
    """RANSAC plane, Ed and the paper's trigonometry, shared by every disparity source."""
    if m.n_keypoints == 0:
        return StereoEstimate(
            False,
            "no texture: no keypoints in the landing box",
            matches=m,
            timings_ms=timings,
            source=source,
        )
    if len(m.disparity) == 0:
        why = (
            f"no positive disparities ({m.n_rejected_nonpositive} matches had d near or below 0)"
            if m.n_rejected_nonpositive
            else f"no reliable match among {m.n_keypoints} keypoints"
        )
        return StereoEstimate(False, why, matches=m, timings_ms=timings, source=source)
    t2 = time.perf_counter()
    inl = ransac_inliers(m.uv, m.disparity, rng, iterations=iterations, threshold_px=threshold_px)
    t3 = time.perf_counter()
    timings["ransac"] = (t3 - t2) * 1e3
    # Refinement: least-squares plane on the inliers, Ed, range and the trigonometry.
    fit = None if inl is None else refine_plane(m.uv, m.disparity, inl, threshold_px=threshold_px)
    if fit is None or int(fit.inliers.sum()) < min_inliers:
        n_in = 0 if fit is None else int(fit.inliers.sum())
        return StereoEstimate(
            False,
            f"too few plane inliers ({n_in} < {min_inliers})",
            matches=m,
            n_inliers=n_in,
            timings_ms=timings,
            source=source,
        )
    z = rig.fb / m.disparity[fit.inliers]
    ed = float(np.mean(z))
    cam = rig.camera
    uc, vc = box[0] + (box[2] - 1) / 2.0, box[1] + (box[3] - 1) / 2.0
    d_c = fit.disparity_at(uc, vc)
    r_wc = attitude_matrix(*attitude)
    if not d_c > 0:
        timings["refinement"] = (time.perf_counter() - t3) * 1e3
        return StereoEstimate(
            False,
            f"plane disparity at the box centre is {d_c:.3f} <= 0",
            matches=m,
            timings_ms=timings,
            source=source,
        )
    ray = pixel_rays(uc, vc, cam.fx, cam.fy, cam.cx, cam.cy)
    rng_m = rig.fb / d_c * float(np.linalg.norm(ray))
    height, horizontal, offset = horizontal_displacement(rng_m, ray, r_wc)
    slope = plane_slope_deg(fit.coef, rig, r_wc)
    timings["refinement"] = (time.perf_counter() - t3) * 1e3
    return StereoEstimate(
        valid=True,
        reason="",
        ed_m=ed,
        range_m=float(rng_m),
        height_m=float(height),
        horizontal_m=float(horizontal),
        alpha_deg=math.degrees(math.atan2(horizontal, height)),
        offset_m=(float(offset[0]), float(offset[1])),
        slope_deg=slope,
        plane=fit,
        matches=m,
        n_inliers=int(fit.inliers.sum()),
        timings_ms=timings,
        source=source,
    )


class StereoDistanceBase(Algorithm):
    """The stages every disparity source shares: checks of the pair, the box and the prior,
    then :func:`distance_from_matches` (RANSAC plane, Ed). A subclass gives ``label`` and
    ``_matches`` and keeps ``seed``, ``ransac_iterations``, ``ransac_threshold_px`` and
    ``min_inliers`` among its parameters."""

    label = "stereo"
    """The name in messages when the object was not made through the registry."""

    seed: int
    ransac_iterations: int
    ransac_threshold_px: float
    min_inliers: int

    def _matches(
        self,
        lg: np.ndarray,
        rg: np.ndarray,
        box: Box,
        *,
        disparity_prior: float | None,
        timings: dict[str, float],
    ) -> StereoMatches:
        raise NotImplementedError

    def _check_prior(self, disparity_prior: float | None) -> None:
        if disparity_prior is not None and not math.isfinite(disparity_prior):
            raise InputError(
                f"landing '{self.label}': disparity prior must be finite, got {disparity_prior!r}"
            )

    def estimate(
        self,
        left: np.ndarray,
        right: np.ndarray,
        *,
        rig: StereoRig,
        box: Box | None = None,
        attitude: tuple[float, float, float] = (0.0, 0.0, 0.0),
        disparity_prior: float | None = None,
    ) -> StereoEstimate:
        """Distance to ``box`` (default: the whole image) from a rectified pair.

        ``left``/``right`` uint8 (H, W) or BGR of one size; ``attitude`` (roll, pitch, yaw) deg
        of the left camera (from the IMU). A box leaving the image, no texture, no positive
        disparity or too few plane inliers give an invalid estimate with the reason.
        """
        lg, rg = check_pair(left, right)
        h, w = lg.shape
        box, inside = check_box((0, 0, w, h) if box is None else box, lg.shape)
        src = f"landing {self.name or self.label}"
        if not inside:
            return StereoEstimate(False, f"landing box {box} leaves the {w}x{h} image", source=src)
        timings: dict[str, float] = {}
        m = self._matches(lg, rg, box, disparity_prior=disparity_prior, timings=timings)
        return distance_from_matches(
            m,
            rig=rig,
            box=box,
            attitude=attitude,
            timings=timings,
            source=src,
            rng=np.random.default_rng(self.seed),
            iterations=self.ransac_iterations,
            threshold_px=self.ransac_threshold_px,
            min_inliers=self.min_inliers,
        )
