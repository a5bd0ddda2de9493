"""Perspective camera over flat ground: the homography of a tilted frame.

A nadir frame maps to the ground by an affine map
(:func:`mlauvv.framework.core.geometry.image_to_ground`);
a frame taken with the airframe rolled or pitched does not: its footprint is a trapezoid and
the point under the principal point is no longer the point under the camera. This module gives
the exact pinhole homography for a camera at height ``altitude`` above flat ground.

Attitude convention (aerospace, camera fixed to the body and looking down its belly):

* ``heading`` (yaw): degrees clockwise from north of the direction the image top points to;
* ``pitch``: degrees, positive nose up. The belly then faces forward, so the optical axis meets
  the ground ``altitude * tan(pitch)`` metres *ahead* (towards ``heading``);
* ``roll``: degrees, positive right wing down. The optical axis then meets the ground
  ``altitude * tan(roll)`` metres to the *left*.

Rotations apply yaw, then pitch about the body's right axis, then roll about its forward axis.
With ``roll = pitch = 0`` the homography equals the nadir affine map (tested).
"""

from __future__ import annotations

import math

import numpy as np

from mlauvv.errors import ConfigError
from mlauvv.framework.core.types import CameraIntrinsics

MAX_TILT_DEG = 30.0
"""Roll and pitch beyond this are refused: the footprint would reach towards the horizon."""


def camera_axes(heading: float, pitch: float = 0.0, roll: float = 0.0) -> np.ndarray:
    """``3x3`` matrix whose columns are the camera's x (image right), y (image down) and z
    (optical axis) in east-north-up coordinates."""
    if max(abs(pitch), abs(roll)) > MAX_TILT_DEG:
        raise ConfigError(
            f"camera: roll and pitch must be within +-{MAX_TILT_DEG:g} deg, got roll {roll:g}, "
            f"pitch {pitch:g}"
        )
    psi, th, ph = (math.radians(v) for v in (heading, pitch, roll))
    right = np.array([math.cos(psi), -math.sin(psi), 0.0])
    fwd = np.array([math.sin(psi), math.cos(psi), 0.0])
    down = np.array([0.0, 0.0, -1.0])
    # Nose up: forward tilts up and the belly (down) tilts forward.
    fwd, down = math.cos(th) * fwd - math.sin(th) * down, math.cos(th) * down + math.sin(th) * fwd
    # Right wing down: right tilts down and the belly tilts left.
    right, down = (
        math.cos(ph) * right + math.sin(ph) * down,
        math.cos(ph) * down - math.sin(ph) * right,
    )
    return np.column_stack([right, -fwd, down])


def frame_to_ground_homography(
    position: tuple[float, float],
    heading: float,
    altitude: float,
    camera: CameraIntrinsics,
    *,
    pitch: float = 0.0,
    roll: float = 0.0,
) -> np.ndarray:
    """``3x3`` homography taking frame pixel ``(u, v, 1)`` to ground ``(easting, northing, 1)``.

    ``position`` is the ground point straight below the camera centre.
    """
    if not (math.isfinite(altitude) and altitude > 0):
        raise ConfigError(f"camera: altitude must be a positive number, got {altitude!r}")
    rays = camera_axes(heading, pitch, roll) @ np.linalg.inv(camera.K)
    # A ray d from the camera centre (E, N, h) meets the ground at (E, N) + h * d_xy / -d_z.
    e, n = position
    lift = np.array([[altitude, 0.0, e], [0.0, altitude, n], [0.0, 0.0, 1.0]])
    return lift @ np.diag([1.0, 1.0, -1.0]) @ rays


def ground_to_raster(raster_gsd: float, west: float, north: float) -> np.ndarray:
    """``3x3`` affine taking ground ``(easting, northing, 1)`` to north-up raster pixel
    ``(col, row, 1)`` (pixel centres; ``west``/``north`` are the raster's outer corner)."""
    g = raster_gsd
    return np.array([[1 / g, 0.0, -west / g - 0.5], [0.0, -1 / g, north / g - 0.5], [0, 0, 1.0]])


def principal_ground_point(
    position: tuple[float, float],
    heading: float,
    altitude: float,
    camera: CameraIntrinsics,
    *,
    pitch: float = 0.0,
    roll: float = 0.0,
) -> tuple[float, float]:
    """Ground ``(easting, northing)`` seen at the principal point ``(cx, cy)``."""
    h = frame_to_ground_homography(position, heading, altitude, camera, pitch=pitch, roll=roll)
    p = h @ np.array([camera.cx, camera.cy, 1.0])
    return float(p[0] / p[2]), float(p[1] / p[2])


def footprint_radius(altitude: float, camera: CameraIntrinsics, max_tilt_deg: float) -> float:
    """Upper bound (m) of the distance from the point under the camera to any ground point
    of the frame, for roll and pitch each within ``max_tilt_deg``."""
    half = math.hypot(
        max(camera.cx, camera.width - 1 - camera.cx) / camera.fx,
        max(camera.cy, camera.height - 1 - camera.cy) / camera.fy,
    )
    # The corner ray is at most atan(half) off the axis, the axis at most ~sqrt(2)*tilt off nadir.
    tilt = math.radians(min(math.sqrt(2.0) * max_tilt_deg, 89.0 - math.degrees(math.atan(half))))
    return altitude * math.tan(math.atan(half) + tilt)
