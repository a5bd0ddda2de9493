"""Camera <-> ground geometry for nadir views, and bringing a frame into north-up geometry.

One place for the heading convention (degrees clockwise from north, the ground direction the
image top points to) so that the renderer, the matchers and visual odometry agree.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from mlauvv.errors import InputError


def image_to_ground(
    du: np.ndarray | float, dv: np.ndarray | float, heading_deg: float, gsd: float
) -> tuple[np.ndarray, np.ndarray]:
    """Ground offsets ``(d_easting, d_northing)`` in metres of image offsets ``(du, dv)`` pixels.

    ``du`` grows to the image right, ``dv`` downwards; ``gsd`` is the frame's m/px.
    """
    psi = math.radians(heading_deg)
    right = np.asarray(du, dtype=float) * gsd
    fwd = -np.asarray(dv, dtype=float) * gsd
    s, c = math.sin(psi), math.cos(psi)
    return right * c + fwd * s, -right * s + fwd * c


def ground_to_image(
    de: np.ndarray | float, dn: np.ndarray | float, heading_deg: float, gsd: float
) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`image_to_ground`."""
    psi = math.radians(heading_deg)
    de, dn = np.asarray(de, dtype=float), np.asarray(dn, dtype=float)
    s, c = math.sin(psi), math.cos(psi)
    right = de * c - dn * s
    fwd = de * s + dn * c
    return right / gsd, -fwd / gsd


def north_up_matrix(
    width: int, height: int, heading_deg: float, frame_gsd: float, target_gsd: float
) -> tuple[np.ndarray, tuple[int, int]]:
    """Affine 2x3 matrix and output ``(width, height)`` that warp a frame to north-up at ``target_gsd``.

    The frame centre lands on the output centre; the output is just large enough to hold the
    rotated, rescaled frame.
    """
    if not (math.isfinite(heading_deg) and math.isfinite(frame_gsd) and math.isfinite(target_gsd)):
        raise InputError("north-up warp: heading and GSDs must be finite")
    if frame_gsd <= 0 or target_gsd <= 0:
        raise InputError("north-up warp: GSDs must be positive")
    scale = frame_gsd / target_gsd
    # cv2's positive angle turns content counter-clockwise; a frame whose top points to heading
    # psi shows north psi degrees counter-clockwise from its top, so it is turned by -psi.
    cx, cy = (width - 1) / 2.0, (height - 1) / 2.0
    m = cv2.getRotationMatrix2D((cx, cy), -heading_deg, scale)
    psi = math.radians(heading_deg)
    out_w = math.ceil(scale * (abs(width * math.cos(psi)) + abs(height * math.sin(psi))))
    out_h = math.ceil(scale * (abs(width * math.sin(psi)) + abs(height * math.cos(psi))))
    out_w, out_h = max(out_w, 1), max(out_h, 1)
    m[0, 2] += (out_w - 1) / 2.0 - cx
    m[1, 2] += (out_h - 1) / 2.0 - cy
    return m, (out_w, out_h)


def warp_north_up(
    image: np.ndarray,
    heading_deg: float,
    frame_gsd: float,
    target_gsd: float,
    *,
    interpolation: int = cv2.INTER_AREA,
) -> tuple[np.ndarray, np.ndarray]:
    """Rotate and rescale ``image`` so that its top is north and its pixels are ``target_gsd``.

    Returns ``(warped, valid)``: the warped uint8 image and a bool mask of pixels that came
    from the frame (the corners of a rotated frame are not).
    """
    h, w = image.shape[:2]
    m, size = north_up_matrix(w, h, heading_deg, frame_gsd, target_gsd)
    scale = frame_gsd / target_gsd
    if scale < 1 and interpolation == cv2.INTER_AREA:
        # warpAffine has no true area filter: pre-blur to avoid aliasing when shrinking.
        sigma = 0.5 / scale
        image = cv2.GaussianBlur(image, (0, 0), sigma)
        interpolation = cv2.INTER_LINEAR
    warped = cv2.warpAffine(image, m, size, flags=interpolation, borderMode=cv2.BORDER_CONSTANT)
    mask = cv2.warpAffine(
        np.full((h, w), 255, np.uint8), m, size, flags=cv2.INTER_NEAREST, borderValue=0
    )
    return warped, mask > 0
