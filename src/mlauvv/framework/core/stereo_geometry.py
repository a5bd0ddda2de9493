"""Rig geometry shared by the stereo renderer and the landing estimators.

Frames: world is x east, y north, z up (metres). The camera frame is x right, y down (image
rows), z forward along the optical axis. A level nadir camera whose image top points to heading
``yaw`` (degrees clockwise from north, the core convention) looks straight down. ``roll`` turns
the camera about its forward axis (the image top direction), ``pitch`` about its right axis.
The right camera of a rectified rig sits at ``+baseline`` along the left camera's x axis, so
``d = x_left - x_right = f B / Z > 0``.
"""

from __future__ import annotations

import math

import numpy as np

from mlauvv.errors import InputError

# Camera axes of a level camera with heading 0: x -> east, y -> south, z -> down.
_R0 = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])


def _rot(axis: int, angle_rad: float) -> np.ndarray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    i, j = [k for k in range(3) if k != axis]
    m = np.eye(3)
    m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
    return m


def attitude_matrix(
    roll_deg: float = 0.0, pitch_deg: float = 0.0, yaw_deg: float = 0.0
) -> np.ndarray:
    """3x3 float64 rotation taking camera-frame vectors to the world frame (``R_wc``)."""
    vals = (roll_deg, pitch_deg, yaw_deg)
    if not all(math.isfinite(float(v)) for v in vals):
        raise InputError(f"attitude must be finite degrees, got roll/pitch/yaw {vals}")
    r, p, y = (math.radians(float(v)) for v in vals)
    # Heading turns clockwise seen from above (negative about world z); pitch about camera x;
    # roll about the camera's forward (image-top, -y) axis.
    return _rot(2, -y) @ _R0 @ _rot(0, p) @ _rot(1, -r)


def pixel_rays(
    u: np.ndarray | float, v: np.ndarray | float, fx: float, fy: float, cx: float, cy: float
) -> np.ndarray:
    """Camera-frame rays ``(..., 3)`` with z = 1 through pixel centres ``(u, v)``."""
    u = np.asarray(u, dtype=float)
    v = np.asarray(v, dtype=float)
    return np.stack([(u - cx) / fx, (v - cy) / fy, np.ones_like(u)], axis=-1)


def line_of_sight(ray_cam: np.ndarray, r_wc: np.ndarray) -> tuple[float, np.ndarray]:
    """Angle alpha (rad) between the world vertical and a camera ray, and its unit world vector."""
    w = r_wc @ np.asarray(ray_cam, dtype=float)
    w = w / np.linalg.norm(w)
    alpha = math.acos(max(-1.0, min(1.0, -w[2])))
    return alpha, w


def horizontal_displacement(
    range_m: float, ray_cam: np.ndarray, r_wc: np.ndarray
) -> tuple[float, float, np.ndarray]:
    """The paper's trigonometry: ``height = Ed cos(alpha)``, ``horizontal = Ed sin(alpha)``.

    Returns ``(height_m, horizontal_m, (d_east, d_north))`` from the camera to the target.
    """
    alpha, w = line_of_sight(ray_cam, r_wc)
    height = range_m * math.cos(alpha)
    horizontal = range_m * math.sin(alpha)
    return height, horizontal, range_m * w[:2]


def project(
    points_w: np.ndarray, centre: np.ndarray, r_wc: np.ndarray, k: np.ndarray
) -> np.ndarray:
    """Pixel coordinates ``(n, 2)`` of world points ``(n, 3)``; NaN behind the camera."""
    pc = (np.asarray(points_w, dtype=float) - centre) @ r_wc  # = R_wc^T (P - C) row-wise
    z = pc[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = np.stack([k[0, 0] * pc[:, 0] / z + k[0, 2], k[1, 1] * pc[:, 1] / z + k[1, 2]], axis=1)
    uv[z <= 1e-9] = np.nan
    return uv


class StereoRig:
    """A rectified stereo rig: both cameras share ``camera``; the right one sits ``baseline`` m
    to the right of the left one (along its x axis)."""

    __slots__ = ("baseline", "camera")

    def __init__(self, camera, baseline: float) -> None:
        if not (isinstance(baseline, int | float) and math.isfinite(baseline) and baseline > 0):
            raise InputError(
                f"stereo rig: baseline must be a positive number of metres, got {baseline!r}"
            )
        self.camera = camera
        self.baseline = float(baseline)

    @property
    def fb(self) -> float:
        """Focal length times baseline (px m): ``Z = fb / d``."""
        return float(self.camera.fx) * self.baseline

    def __repr__(self) -> str:
        return f"StereoRig(camera={self.camera!r}, baseline={self.baseline!r})"
