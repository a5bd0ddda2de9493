"""Frame and reference preparation shared by :mod:`.localize` and :mod:`.fix_search`: priors, the
north-up warp at a pyramid level, a pipeline's edge (or gray) maps and their cache."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import cv2
import numpy as np

from mlauvv.errors import InputError
from mlauvv.framework.core.geometry import north_up_matrix, warp_north_up
from mlauvv.framework.core.types import Frame, FrameRecord, ReferenceMap

if TYPE_CHECKING:
    from mlauvv.framework.evaluation.pipeline import Pipeline


def frame_priors(record: FrameRecord) -> tuple[float, float]:
    """``(heading_deg, gsd)`` of a frame record, or :class:`InputError` naming the missing prior."""
    who = f"frame {record.index} ({record.name or 'unnamed'})"
    if record.heading is None or not math.isfinite(record.heading):
        raise InputError(
            f"{who}: heading prior missing ({record.heading!r}); template matching needs it to "
            "turn the frame north-up"
        )
    return float(record.heading), frame_gsd(record)


def frame_gsd(record: FrameRecord) -> float:
    """The frame's GSD from its altitude prior, or :class:`InputError` if it has none."""
    if not (math.isfinite(record.altitude) and record.altitude > 0):
        raise InputError(
            f"frame {record.index} ({record.name or 'unnamed'}): altitude prior missing or not "
            f"positive ({record.altitude!r}); template matching needs it to scale the frame to "
            "the reference"
        )
    return record.camera.gsd(record.altitude)


def gray_output(pipeline: Pipeline) -> bool:
    """Does the pipeline's edge stage hand gray images (not binary edges) to the matcher?"""
    return getattr(pipeline.edge, "output_kind", "binary") == "gray"


def edge_map(
    pipeline: Pipeline, gray: np.ndarray, valid: np.ndarray | None, border: int
) -> np.ndarray:
    """Filter then edge-extract ``gray`` (uint8 ``(H, W)``); edges outside ``valid`` are dropped.

    ``valid`` is an optional bool ``(H, W)`` mask of pixels that hold data; the invalid ones are
    filled with the mean of the valid ones first, and edges within ``border`` pixels of them are
    removed. Returns uint8 ``(H, W)`` in {0, 1} (gray for a gray-output edge stage, whose
    filled pixels are kept: zeroing them would draw a false edge; the matcher gets the mask).
    """
    if valid is not None and not valid.all():
        gray = gray.copy()
        gray[~valid] = round(float(gray[valid].mean())) if valid.any() else 0
    edges = pipeline.edge.extract(pipeline.filter.apply(gray))
    if valid is not None and not valid.all() and not gray_output(pipeline):
        keep: np.ndarray = valid.astype(np.uint8)
        if border > 0:
            keep = cv2.erode(keep, np.ones((2 * border + 1, 2 * border + 1), np.uint8))
        edges = edges * keep
    return edges


def reference_level(reference: ReferenceMap, level: int) -> tuple[np.ndarray, np.ndarray | None]:
    """Gray and valid mask of ``reference`` downsampled by ``2**level`` (area average).

    Level-``k`` pixel ``(c, r)`` covers level-0 pixels ``f*c .. f*c + f - 1`` (``f = 2**k``):
    the remainder rows/columns are cropped so that the mapping is exact.
    """
    gray, valid = reference.gray, reference.valid
    if level == 0:
        return gray, valid
    f = 2**level
    h, w = gray.shape[0] // f, gray.shape[1] // f
    small = cv2.resize(gray[: h * f, : w * f], (w, h), interpolation=cv2.INTER_AREA)
    if valid is None:
        return small, None
    return small, np.asarray(valid[: h * f, : w * f].reshape(h, f, w, f).all(axis=(1, 3)))


def reference_edges(
    pipeline: Pipeline, reference: ReferenceMap, border: int = 3, level: int = 0
) -> np.ndarray:
    """The pipeline's edge map of the whole reference (at a pyramid level), cached on it."""

    def build() -> np.ndarray:
        gray, valid = reference_level(reference, level)
        return edge_map(pipeline, gray, valid, border)

    return pipeline.cached_edges(reference, build, tag=level)


def warp_frame(
    frame: Frame, target_gsd: float, heading: float | None = None, scale: float = 1.0
) -> tuple[np.ndarray, np.ndarray, tuple[float, float]]:
    """North-up gray frame at ``target_gsd``, its valid mask, and where its principal point lands.

    ``heading`` defaults to the frame's prior; ``scale`` multiplies the frame's GSD (an altitude
    error). Returns ``(warped uint8 (h, w), valid bool (h, w), (x, y))`` with ``(x, y)`` the
    warped pixel of the camera's principal point ``(cx, cy)``.
    """
    if heading is None:
        heading, gsd = frame_priors(frame.record)
    else:
        gsd = frame_gsd(frame.record)
    gsd = gsd * scale
    gray = frame.gray
    warped, valid = warp_north_up(gray, heading, gsd, target_gsd)
    m, _ = north_up_matrix(gray.shape[1], gray.shape[0], heading, gsd, target_gsd)
    cam = frame.camera
    px, py = m @ np.array([cam.cx, cam.cy, 1.0])
    return warped, valid, (float(px), float(py))
