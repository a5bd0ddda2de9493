"""Search windows from the state, and when the state is lost.

The window is what the fix must be able to see: the frame's footprint turned north-up over
every heading the heading uncertainty allows (the bounding box locate's north-up template
has), grown by the altitude uncertainty, plus ``k`` sigma of the predicted position on each
side, clipped to the reference. So the default works at 30 m as at 1,000 m: at 600 m a
360-px-wide frame with fx = 500 covers 430 m, more than any constant window would hold.
"""

from __future__ import annotations

import math

import numpy as np

from mlauvv.framework.core.types import CameraIntrinsics, ReferenceMap


def footprint_m(camera: CameraIntrinsics, altitude: float) -> tuple[float, float]:
    """Ground width and height (m) of a nadir frame from ``altitude``."""
    return camera.width * altitude / camera.fx, camera.height * altitude / camera.fy


def rotated_box_side_m(
    width_m: float, height_m: float, heading_deg: float, heading_range_deg: float
) -> float:
    """Larger side of the north-up bounding box of a ``width_m`` x ``height_m`` rectangle turned
    by any heading within ``heading_deg +- heading_range_deg``."""
    if heading_range_deg >= 90.0:
        return math.hypot(width_m, height_m)
    angles = np.deg2rad(heading_deg + np.linspace(-heading_range_deg, heading_range_deg, 25))
    # Where the diagonal lines up with an axis the box is largest: include those headings too.
    diag = math.atan2(height_m, width_m)
    extra = np.array([a for a in (diag, -diag, math.pi / 2 - diag, diag - math.pi / 2)])
    lo, hi = (
        np.deg2rad(heading_deg - heading_range_deg),
        np.deg2rad(heading_deg + heading_range_deg),
    )
    for k in (-2, -1, 0, 1, 2):  # the same headings a half or full turn away
        shifted = extra + k * math.pi
        angles = np.concatenate([angles, shifted[(shifted >= lo) & (shifted <= hi)]])
    c, s = np.abs(np.cos(angles)), np.abs(np.sin(angles))
    bw = width_m * c + height_m * s
    bh = width_m * s + height_m * c
    return float(max(bw.max(), bh.max()))


def footprint_side_m(
    camera: CameraIntrinsics,
    altitude: float,
    heading_deg: float,
    heading_sigma_deg: float,
    *,
    k: float = 3.0,
    scale_sigma: float = 0.0,
) -> float:
    """Side (m) of the square that holds the frame's north-up footprint over the headings
    within ``k`` sigma and the scales within ``k`` ``scale_sigma``."""
    w, h = footprint_m(camera, altitude)
    side = rotated_box_side_m(w, h, heading_deg, k * heading_sigma_deg)
    return side * (1.0 + k * scale_sigma)


def reference_side_m(reference: ReferenceMap) -> float:
    """Larger side of the reference's extent (m)."""
    e0, n0, e1, n1 = reference.extent()
    return max(e1 - e0, n1 - n0)


def window_side_m(
    footprint_side: float,
    sigma_m: float,
    reference: ReferenceMap,
    *,
    k: float = 3.0,
    margin: float = 0.0,
) -> tuple[float, bool]:
    """``(side, clipped)``: footprint plus ``margin`` footprints and ``k`` sigma each side, at
    most the reference's larger side (``clipped`` True when that limit applied)."""
    want = footprint_side * (1.0 + 2.0 * margin) + 2.0 * k * sigma_m
    limit = reference_side_m(reference)
    return (limit, True) if want >= limit else (want, False)


def position_sigma_m(covariance: np.ndarray) -> float:
    """Sigma (m) along the most uncertain axis of a 2x2 covariance."""
    cov = np.asarray(covariance, float)
    if not np.all(np.isfinite(cov)):
        return math.inf
    return float(math.sqrt(max(np.linalg.eigvalsh(0.5 * (cov + cov.T)).max(), 0.0)))


def lost_reason(
    prediction: np.ndarray,
    sigma_m: float,
    reference: ReferenceMap,
    *,
    misses: int,
    relocalize_after: int | None,
    window_m: float,
    k: float = 3.0,
) -> str | None:
    """Why the filter is lost (so the next fix searches the whole reference), or None.

    Lost when the prediction lies off the reference, when its uncertainty alone (``k`` sigma
    each side) spans the reference, or after ``relocalize_after`` frames in a row without an
    accepted fix once 3 sigma exceeds half the search window ``window_m`` (the window, set by
    an option or clipped to the reference, no longer holds the drone). Not on misses alone:
    consecutive frames overlap, so a false whole-reference match tends to repeat and pass the
    two-frame confirmation (seen on the synthetic world: a track lost for 300 m).
    ``relocalize_after=None`` never declares it lost.
    """
    if relocalize_after is None:
        return None
    if not bool(reference.contains(prediction[0], prediction[1])):
        return "the prediction left the reference"
    if 2.0 * k * sigma_m >= reference_side_m(reference):
        return f"{k:g}-sigma of {k * sigma_m:.0f} m outgrew the reference"
    if misses >= relocalize_after and 3.0 * sigma_m > window_m / 2:
        return (
            f"{misses} frames without an accepted fix and 3-sigma {3 * sigma_m:.0f} m exceeds "
            f"half the {window_m:.0f} m window"
        )
    return None


FIX_TILT_DEG = 2.0
"""Attitude error a nadir fix does not model: the frame's centre lands altitude x tan(tilt) off."""


def reach_sigma(sigma_m: float, altitude_m: float) -> float:
    """How far (1 sigma) a true fix may land from the prediction: the prediction's own sigma and
    the fix's floor from an unmodelled tilt (21 m at 600 m). With the prediction's alone (5 m at
    the start) a heading search at 600 m kept only a wrong heading's peak within reach and
    turned the state 36 deg off at frame 0 (NAIP 2010 on 2020, seed 80: lost, 839 m)."""
    alt = abs(float(altitude_m))
    floor = alt * math.tan(math.radians(FIX_TILT_DEG)) if math.isfinite(alt) else 0.0
    return math.hypot(float(sigma_m), floor)
