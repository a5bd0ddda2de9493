"""Two-view (motion) stereo from consecutive nadir frames with a GPS baseline (e.g. Brighton).

Each pair of consecutive frames of one strip becomes a rectified stereo pair: SIFT matches and
the essential matrix (nominal intrinsics) give the relative rotation and the direction of
travel, the GPS distance between the two exposures gives its length, ``cv2.stereoRectify``
aligns the epipolar lines. A drone flies along its image's vertical axis, so the rectified
pair is usually stacked vertically: it is then transposed, which makes the disparity
horizontal, and the two views are ordered so that disparities are positive (``d = fB/Z``).

Truth is only the GPS relative altitude (take-off-relative, +-1 m, and the ground is not the
take-off level everywhere): an honest real-data check of the height, not a benchmark.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

import cv2
import numpy as np

from mlauvv.errors import DataError
from mlauvv.framework.core.imageio import read_image
from mlauvv.framework.core.keypoints import keypoint_array, matched_points
from mlauvv.framework.core.types import CameraIntrinsics

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".tif", ".tiff")


@dataclass(frozen=True, eq=False)
class RectifiedPair:
    """``left``/``right`` uint8 (H, W) rectified, ``camera`` their shared intrinsics, ``baseline``
    m; ``swapped`` when the later frame is the left view, ``transposed`` when the pair was
    stacked vertically; ``n_inliers`` essential-matrix inliers."""

    left: np.ndarray
    right: np.ndarray
    camera: CameraIntrinsics
    baseline: float
    swapped: bool
    transposed: bool
    n_inliers: int


def rectify_pair(
    a: np.ndarray, b: np.ndarray, k: np.ndarray, baseline_m: float, *, min_inliers: int = 20
) -> RectifiedPair:
    """Rectify gray views ``a`` then ``b`` (same size, intrinsics ``k`` 3x3) of a translation of
    ``baseline_m`` metres. Raises :class:`DataError` when too few correspondences support it."""
    if a.shape != b.shape:
        raise DataError(f"motion stereo: views of different sizes {a.shape} and {b.shape}")
    sift = cv2.SIFT_create(4000)
    ka, da = sift.detectAndCompute(a, None)
    kb, db = sift.detectAndCompute(b, None)
    if da is None or db is None or len(ka) < min_inliers or len(kb) < min_inliers:
        raise DataError("motion stereo: too few SIFT features to relate the two views")
    pa, pb = matched_points(keypoint_array(ka), da, keypoint_array(kb), db, ratio=0.8)
    if len(pa) < min_inliers:
        raise DataError(f"motion stereo: only {len(pa)} SIFT matches (< {min_inliers})")
    e, mask = cv2.findEssentialMat(pa, pb, k, cv2.RANSAC, 0.999, 1.0)
    if e is None or e.shape != (3, 3):
        raise DataError("motion stereo: no essential matrix")
    n, r, t, _ = cv2.recoverPose(e, pa, pb, k, mask=mask)
    if n < min_inliers:
        raise DataError(f"motion stereo: only {n} pose inliers (< {min_inliers})")
    # A nadir camera flying level moves in its image plane; forward motion means a bad pose.
    if abs(float(t[2, 0])) > 0.3 * float(np.linalg.norm(t)):
        raise DataError(
            f"motion stereo: implausible pose (travel {t.ravel().round(2)} along the axis)"
        )
    h, w = a.shape
    r1, r2, p1, p2, *_ = cv2.stereoRectify(k, None, k, None, (w, h), r, t * baseline_m, alpha=-1)
    maps = [
        cv2.initUndistortRectifyMap(k, None, rr, pp, (w, h), cv2.CV_32FC1)
        for rr, pp in ((r1, p1), (r2, p2))
    ]
    ra, rb = (
        cv2.remap(img, mx, my, cv2.INTER_LINEAR) for img, (mx, my) in zip((a, b), maps, strict=True)
    )
    transposed = abs(p2[1, 3]) > abs(p2[0, 3])
    shift = p2[1, 3] if transposed else p2[0, 3]  # f * T: d = x_a - x_b = -f T / Z
    fx, cx, cy = float(p1[0, 0]), float(p1[0, 2]), float(p1[1, 2])
    if transposed:
        ra, rb = np.ascontiguousarray(ra.T), np.ascontiguousarray(rb.T)
        cx, cy, w, h = cy, cx, h, w
    swapped = shift > 0
    left, right = (rb, ra) if swapped else (ra, rb)
    cam = CameraIntrinsics(fx=fx, fy=fx, cx=cx, cy=cy, width=w, height=h)
    return RectifiedPair(left, right, cam, abs(float(shift)) / fx, swapped, transposed, int(n))


@dataclass(frozen=True, eq=False)
class MotionFrame:
    """A rectified motion-stereo pair in the shape ``mlauvv land`` expects."""

    index: int
    timestamp: float
    left: np.ndarray
    right: np.ndarray
    camera: CameraIntrinsics
    baseline: float
    attitude: tuple[float, float, float]
    rel_alt: float | None
    names: tuple[str, str]
    extras: dict = field(default_factory=dict)


def _find_image(folder: Path, name: str) -> Path | None:
    for cand in [folder / name, *(d / name for d in sorted(folder.iterdir()) if d.is_dir())]:
        if cand.is_file():
            return cand
    return None


class MotionStereoSequence:
    """Consecutive frames of a folder with a GPS CSV as rectified stereo pairs.

    Pairs whose baseline exceeds ``max_baseline_m`` or whose headings differ by more than
    ``max_turn_deg`` (strip ends) are left out, as are pairs that cannot be rectified; both are
    listed in ``skipped``. Images are resized to ``width`` pixels first.
    """

    has_scene = False
    trackable = False  # frames seconds apart: the tracker needs video-rate frames

    def __init__(
        self,
        folder: Path,
        *,
        width: int = 1000,
        sensor_width_mm: float = 6.17,
        max_baseline_m: float = 20.0,
        max_turn_deg: float = 20.0,
    ) -> None:
        from mlauvv.datasets.sources import read_gps_csv

        folder = Path(folder)
        csvs = sorted(folder.glob("*.csv"))
        if not csvs:
            raise DataError(f"{folder}: no GPS CSV in the folder", path=folder)
        poses, _ = read_gps_csv(csvs[0])
        self.folder, self.width, self.sensor_width_mm = folder, width, sensor_width_mm
        self.name = folder.name
        self.config = {"kind": "motion-stereo", "folder": str(folder), "width": width}
        self.skipped: list[tuple[str, str]] = []
        self.pairs = []
        for p0, p1 in itertools.pairwise(poses):
            where = f"{csvs[0].name}: {p0.file} -> {p1.file}"
            if (
                p0.easting is None
                or p0.northing is None
                or p1.easting is None
                or p1.northing is None
            ):
                self.skipped.append((where, "no UTM position"))
                continue
            base = math.hypot(p1.easting - p0.easting, p1.northing - p0.northing)
            if p0.rel_alt is not None and p1.rel_alt is not None:
                base = math.hypot(base, p1.rel_alt - p0.rel_alt)
            turn = abs(((p1.yaw or 0) - (p0.yaw or 0) + 180) % 360 - 180)
            if base > max_baseline_m or turn > max_turn_deg or base <= 0:
                self.skipped.append((where, f"baseline {base:.1f} m, turn {turn:.0f} deg"))
                continue
            self.pairs.append((p0, p1, base))
        # Wide enough to find a 40 m ground at a 12 m baseline: about f B / Z = 0.3 f.
        self.estimator_defaults = {"bootstrap_max_disparity": width // 2}

    def __len__(self) -> int:
        return len(self.pairs)

    def _load(self, name: str) -> np.ndarray:
        path = _find_image(self.folder, name)
        if path is None:
            raise DataError(
                f"{self.folder}: image {name} of the GPS CSV not found", path=self.folder
            )
        g = read_image(path, gray=True)
        s = self.width / g.shape[1]
        return cv2.resize(g, None, fx=s, fy=s, interpolation=cv2.INTER_AREA)

    def _time(self, pose, t0) -> float:
        t = pose.time
        if isinstance(t, datetime) and isinstance(t0, datetime):
            return (t - t0).total_seconds()
        return (
            float(t) - float(t0)
            if isinstance(t, int | float) and isinstance(t0, int | float)
            else 0.0
        )

    def __iter__(self):
        t0 = self.pairs[0][0].time if self.pairs else None
        for i, (p0, p1, base) in enumerate(self.pairs):
            a, b = self._load(p0.file), self._load(p1.file)
            h, w = a.shape
            f = (p0.focal_mm or 3.61) / self.sensor_width_mm * w
            k = np.array([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1.0]])
            try:
                rp = rectify_pair(a, b, k, base)
            except DataError as exc:
                self.skipped.append((f"{p0.file} -> {p1.file}", str(exc)))
                continue
            left_pose = p1 if rp.swapped else p0
            yield MotionFrame(
                index=i,
                timestamp=self._time(p0, t0) if t0 is not None else float(i),
                left=rp.left,
                right=rp.right,
                camera=rp.camera,
                baseline=rp.baseline,
                attitude=(0.0, 0.0, 0.0),  # gimbal nadir; rectification tilts it by < 2 deg
                rel_alt=left_pose.rel_alt,
                names=(p0.file, p1.file),
                extras={
                    "swapped": rp.swapped,
                    "transposed": rp.transposed,
                    "inliers": rp.n_inliers,
                },
            )

    def truth(self, frame, box) -> dict | None:
        """Height only: the GPS relative altitude of the left view (flat ground assumed)."""
        return None if frame.rel_alt is None else {"height": float(frame.rel_alt)}
