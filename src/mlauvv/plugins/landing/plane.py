"""Disparity planes, RANSAC outlier rejection and the paper's distance ``Ed``.

For a rectified rig, a 3D plane seen by the left camera is an affine function of the pixel in
disparity space: ``d = a u + b v + c``. Fitting there keeps the noise homogeneous (about the
matching error in pixels at any range), so one threshold in pixels serves every distance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mlauvv.framework.core.stereo_geometry import StereoRig


@dataclass(frozen=True)
class PlaneFit:
    """``coef`` (a, b, c) of ``d = a u + b v + c``; ``inliers`` bool (n,); ``rms_px`` residual."""

    coef: np.ndarray
    inliers: np.ndarray
    rms_px: float

    def disparity_at(self, u: float, v: float) -> float:
        return float(self.coef[0] * u + self.coef[1] * v + self.coef[2])


def ransac_plane(
    uv: np.ndarray,
    d: np.ndarray,
    rng: np.random.Generator,
    *,
    iterations: int = 64,
    threshold_px: float = 0.5,
) -> PlaneFit | None:
    """Best disparity plane over ``iterations`` random triples, all evaluated at once.

    ``uv`` float (n, 2), ``d`` float (n,). Returns None when fewer than 3 points or every sample
    is degenerate (collinear).
    """
    inliers = ransac_inliers(uv, d, rng, iterations=iterations, threshold_px=threshold_px)
    if inliers is None:
        return None
    return refine_plane(uv, d, inliers, threshold_px=threshold_px)


def ransac_inliers(
    uv: np.ndarray,
    d: np.ndarray,
    rng: np.random.Generator,
    *,
    iterations: int = 64,
    threshold_px: float = 0.5,
) -> np.ndarray | None:
    """Inlier mask (n,) of the best of ``iterations`` 3-point hypotheses (the RANSAC stage)."""
    n = len(d)
    if n < 3:
        return None
    a_all = np.column_stack([uv[:, 0], uv[:, 1], np.ones(n)])
    # Three distinct indices per hypothesis: draw with replacement, drop rows with a repeat.
    idx = rng.integers(0, n, size=(2 * iterations + 8, 3))
    idx = idx[(idx[:, 0] != idx[:, 1]) & (idx[:, 0] != idx[:, 2]) & (idx[:, 1] != idx[:, 2])]
    idx = idx[:iterations]
    a = a_all[idx]  # (it, 3, 3)
    b = d[idx]
    det = np.linalg.det(a)
    ok = np.abs(det) > 1e-6 * (np.abs(uv).max() + 1.0) ** 2
    if not ok.any():
        return None
    coef = np.linalg.solve(a[ok], b[ok][..., None])[..., 0]  # (k, 3)
    resid = np.abs(a_all @ coef.T - d[:, None])  # (n, k)
    counts = (resid < threshold_px).sum(axis=0)
    best = int(np.argmax(counts))
    return resid[:, best] < threshold_px


def refine_plane(
    uv: np.ndarray, d: np.ndarray, inliers: np.ndarray, *, threshold_px: float = 0.5
) -> PlaneFit | None:
    """Least-squares refit on ``inliers``, then one re-selection of inliers (the refinement step)."""
    for _ in range(2):
        if inliers.sum() < 3:
            return None
        a = np.column_stack([uv[inliers, 0], uv[inliers, 1], np.ones(int(inliers.sum()))])
        coef, *_ = np.linalg.lstsq(a, d[inliers], rcond=None)
        resid = np.abs(uv[:, 0] * coef[0] + uv[:, 1] * coef[1] + coef[2] - d)
        inliers = resid < threshold_px
    if inliers.sum() < 3:
        return None
    rms = float(np.sqrt(np.mean(resid[inliers] ** 2)))
    return PlaneFit(coef=coef, inliers=inliers, rms_px=rms)


def plane_normal_camera(coef: np.ndarray, rig: StereoRig) -> np.ndarray:
    """Unit normal (3,) in the left camera frame of the 3D plane behind a disparity plane.

    From ``d = fB/Z`` and the pinhole model: ``fB = a fx X + b fy Y + (a cx + b cy + c) Z``.
    The normal points towards the camera side (negative z component).
    """
    cam = rig.camera
    a, b, c = (float(x) for x in coef)
    n = np.array([a * cam.fx, b * cam.fy, a * cam.cx + b * cam.cy + c])
    n = n / (np.linalg.norm(n) + 1e-300)
    return -n if n[2] > 0 else n


def plane_slope_deg(coef: np.ndarray, rig: StereoRig, r_wc: np.ndarray) -> float:
    """Angle (deg) between the plane's normal and the world vertical."""
    n_world = r_wc @ plane_normal_camera(coef, rig)
    return math.degrees(math.acos(min(1.0, abs(float(n_world[2])))))


def plane_residual_m(fit: PlaneFit, d: np.ndarray, rig: StereoRig) -> float:
    """Plane residual in metres of depth: ``dZ = Z^2 / (fB) * dd`` at the points' mean depth."""
    z = rig.fb / np.median(d[fit.inliers])
    return float(z * z / rig.fb * fit.rms_px)
