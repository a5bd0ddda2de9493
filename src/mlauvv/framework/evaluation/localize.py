"""Absolute position of a frame by template matching its edges against the reference's edges.

Steps of :func:`locate` (``Pipeline.locate`` calls it):

1. **Geometry**: the gray frame is rotated north-up and rescaled to the reference GSD with
   :func:`mlauvv.framework.core.geometry.warp_north_up`, from the frame's heading and altitude
   priors (both required). The corners a rotation leaves empty are filled with the mean of the
   frame so that they add no strong edges, and edges within ``border_px`` of them are dropped.
2. **Edges**: the pipeline's filter then edge extractor run on the warped frame, and once per
   (pipeline, reference) on the whole reference (cached on the pipeline).
3. **Search window**: a square of ``window_m`` metres of reference around the prior position,
   clipped to the reference; the whole reference when there is no prior.
4. **Match -> position**: the matcher's best template position gives the reference pixel under
   the principal point (the point below a nadir camera), then map metres via the reference's
   georeference.
5. **Covariance** from the matcher's confidence (its peak-to-sidelobe ratio, PSR): isotropic with
   ``sigma = clip(sigma_scale_px / PSR, sigma_min_px, half window diagonal)`` reference pixels.
   This is a heuristic to be calibrated against a ``PerformanceTable``: PSR 20 -> 1 px.

Inputs that make a fix impossible give ``Measurement.invalid(reason)``; inputs that are the
caller's mistake (a NaN prior, missing priors, a non-north-up reference) raise ``InputError``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from mlauvv.errors import ConfigError, GeoreferenceError, InputError
from mlauvv.framework.core.geometry import north_up_matrix, warp_north_up
from mlauvv.framework.core.types import Frame, FrameRecord, Measurement, ReferenceMap

if TYPE_CHECKING:
    from mlauvv.framework.evaluation.pipeline import Pipeline

DEFAULT_WINDOW_M = 200.0
"""Default side of the search window in metres (400 px of a 0.5 m/px reference)."""


@dataclass(frozen=True)
class LocateParams:
    """Tuning of :func:`locate` that is not the window size (see the module docstring)."""

    sigma_scale_px: float = 20.0
    sigma_min_px: float = 0.5
    border_px: int = 3
    """Edges this close to the empty corners of a rotated frame are dropped (filter halo)."""
    use_mask: bool = False
    """Pass the frame's valid-pixel mask to the matcher (exact, but masked NCC is ~4x slower)."""
    min_confidence: float = 0.0
    """Matches with a lower confidence are returned invalid ("ambiguous match")."""
    min_shift_px: int = 3
    """The clipped window must let the template move this many positions along each axis."""


def frame_priors(record: FrameRecord) -> tuple[float, float]:
    """``(heading_deg, gsd)`` of a frame record, or :class:`InputError` naming the missing prior."""
    who = f"frame {record.index} ({record.name or 'unnamed'})"
    if record.heading is None or not math.isfinite(record.heading):
        raise InputError(
            f"{who}: heading prior missing ({record.heading!r}); template matching needs it to "
            "turn the frame north-up"
        )
    if not (math.isfinite(record.altitude) and record.altitude > 0):
        raise InputError(
            f"{who}: altitude prior missing or not positive ({record.altitude!r}); template "
            "matching needs it to scale the frame to the reference"
        )
    return float(record.heading), record.camera.gsd(record.altitude)


def _check_reference(reference: ReferenceMap) -> None:
    if not reference.is_north_up:
        raise GeoreferenceError(
            f"reference {reference.source or ''}: template matching needs a north-up reference "
            f"(transform {reference.transform} is rotated or flipped)",
            path=reference.source,
        )


def edge_map(
    pipeline: Pipeline, gray: np.ndarray, valid: np.ndarray | None, border: int
) -> np.ndarray:
    """Filter then edge-extract ``gray`` (uint8 ``(H, W)``); edges outside ``valid`` are dropped.

    ``valid`` is an optional bool ``(H, W)`` mask of pixels that hold data; the invalid ones are
    filled with the mean of the valid ones first, and edges within ``border`` pixels of them are
    removed. Returns uint8 ``(H, W)`` in {0, 1}.
    """
    if valid is not None and not valid.all():
        gray = gray.copy()
        gray[~valid] = round(float(gray[valid].mean())) if valid.any() else 0
    edges = pipeline.edge.extract(pipeline.filter.apply(gray))
    if valid is not None and not valid.all():
        keep = valid.astype(np.uint8)
        if border > 0:
            keep = cv2.erode(keep, np.ones((2 * border + 1, 2 * border + 1), np.uint8))
        edges = edges * keep
    return edges


def reference_edges(pipeline: Pipeline, reference: ReferenceMap, border: int = 3) -> np.ndarray:
    """The pipeline's edge map of the whole reference, computed once and cached on the pipeline."""
    return pipeline.cached_edges(
        reference, lambda: edge_map(pipeline, reference.gray, reference.valid, border)
    )


def warp_frame(
    frame: Frame, target_gsd: float
) -> tuple[np.ndarray, np.ndarray, tuple[float, float]]:
    """North-up gray frame at ``target_gsd``, its valid mask, and where its principal point lands.

    Returns ``(warped uint8 (h, w), valid bool (h, w), (x, y))`` with ``(x, y)`` the warped
    pixel of the camera's principal point ``(cx, cy)``.
    """
    heading, gsd = frame_priors(frame.record)
    gray = frame.gray
    warped, valid = warp_north_up(gray, heading, gsd, target_gsd)
    m, _ = north_up_matrix(gray.shape[1], gray.shape[0], heading, gsd, target_gsd)
    cam = frame.camera
    px, py = m @ np.array([cam.cx, cam.cy, 1.0])
    return warped, valid, (float(px), float(py))


def search_window(
    reference: ReferenceMap, prior: Any, window_m: float
) -> tuple[int, int, int, int, int]:
    """``(x0, y0, x1, y1, side_px)``: the clipped pixel box (end-exclusive) of the search window.

    ``side_px`` is the unclipped side in pixels; with ``prior=None`` the box is the whole
    reference and ``side_px`` its larger side.
    """
    h, w = reference.shape
    if prior is None:
        return 0, 0, w, h, max(w, h)
    pe, pn = _check_prior(prior)
    if not (isinstance(window_m, int | float) and math.isfinite(window_m) and window_m > 0):
        raise ConfigError(f"search window must be a positive number of metres, got {window_m!r}")
    col, row = reference.map_to_pixel(pe, pn)
    side = max(1, round(window_m / reference.gsd))
    x0 = math.floor(float(col) - (side - 1) / 2.0 + 0.5)
    y0 = math.floor(float(row) - (side - 1) / 2.0 + 0.5)
    return max(x0, 0), max(y0, 0), min(x0 + side, w), min(y0 + side, h), side


def _check_prior(prior: Any) -> tuple[float, float]:
    try:
        arr = np.asarray(prior, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(f"prior position must be (easting, northing), got {prior!r}") from None
    if arr.shape != (2,):
        raise InputError(f"prior position must be (easting, northing), got {prior!r}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"prior position {arr.tolist()} is not finite (NaN or infinite)")
    return float(arr[0]), float(arr[1])


def _covariance(confidence: float, gsd: float, side_px: int, p: LocateParams) -> np.ndarray:
    sigma_max = max(p.sigma_min_px, side_px / math.sqrt(2.0))
    sigma = sigma_max if confidence <= 0 else p.sigma_scale_px / confidence
    sigma = float(np.clip(sigma, p.sigma_min_px, sigma_max)) * gsd
    return np.eye(2) * sigma * sigma


def locate(
    pipeline: Pipeline,
    frame: Frame,
    reference: ReferenceMap,
    prior: Any = None,
    *,
    window_m: float = DEFAULT_WINDOW_M,
    params: LocateParams | None = None,
) -> Measurement:
    """Absolute ``(easting, northing)`` fix of ``frame`` on ``reference`` (see module docstring).

    ``prior`` is ``(easting, northing)`` or None (search the whole reference). ``runtime_ms``
    covers the per-frame work (warp, filter, edges, crop, match); building the cached
    reference edge map is reported once in ``extras["reference_edges_ms"]``.
    """
    p = params or LocateParams()
    source = pipeline.name
    t_ref = time.perf_counter()
    _check_reference(reference)
    cached = pipeline.has_cached_edges(reference)
    ref_edges = reference_edges(pipeline, reference, p.border_px)
    extras: dict[str, Any] = {}
    if not cached:
        extras["reference_edges_ms"] = (time.perf_counter() - t_ref) * 1e3

    t0 = time.perf_counter()
    x0, y0, x1, y1, side = search_window(reference, prior, window_m)
    warped, valid, (px, py) = warp_frame(frame, reference.gsd)
    t_warp = time.perf_counter()
    tmpl = edge_map(pipeline, warped, valid, p.border_px)
    t_edge = time.perf_counter()
    th, tw = tmpl.shape
    extras.update(
        window=(x0, y0, x1, y1), warp_ms=(t_warp - t0) * 1e3, edge_ms=(t_edge - t_warp) * 1e3
    )

    def invalid(reason: str) -> Measurement:
        return Measurement.invalid(
            reason, source=source, runtime_ms=(time.perf_counter() - t0) * 1e3, extras=extras
        )

    room = p.min_shift_px - 1  # the template must be able to move to find a peak
    if prior is not None and (th + room > side or tw + room > side):
        return invalid(
            f"frame footprint {tw}x{th} px at the reference GSD is larger than the "
            f"{side}x{side} px search window (less {room} px to move)"
        )
    if x1 - x0 < tw + room or y1 - y0 < th + room:
        left = f"{max(x1 - x0, 0)}x{max(y1 - y0, 0)} px"
        what = "of the search window lies on" if prior is not None else "is"
        return invalid(
            f"too little {what} the reference: {left}, the frame needs {tw}x{th} px "
            f"plus {room} px to move"
        )
    result = pipeline.matcher.match(
        tmpl, ref_edges[y0:y1, x0:x1], mask=valid if p.use_mask else None
    )
    extras.update(match_ms=result.runtime_ms, score=result.score, **result.extras)
    if not result.valid:
        return invalid(result.reason).with_(confidence=result.confidence)
    if result.confidence < p.min_confidence:
        return invalid(
            f"ambiguous match: confidence {result.confidence:.2f} < {p.min_confidence}"
        ).with_(confidence=result.confidence)
    col = x0 + result.position[0] + px
    row = y0 + result.position[1] + py
    east, north = reference.pixel_to_map(col, row)
    extras["reference_pixel"] = (float(col), float(row))
    return Measurement(
        position=np.array([float(east), float(north)]),
        covariance=_covariance(result.confidence, reference.gsd, side, p),
        confidence=result.confidence,
        source=source,
        runtime_ms=(time.perf_counter() - t0) * 1e3,
        extras=extras,
    )
