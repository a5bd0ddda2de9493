"""Absolute position of a frame by template matching its edges against the reference's edges.

Steps of :func:`locate` (``Pipeline.locate`` calls it):

1. **Geometry**: the gray frame is rotated north-up and rescaled to the reference GSD with
   :func:`mlauvv.framework.core.geometry.warp_north_up`, from a heading (``heading_deg``, else
   the frame's own heading prior; none at all: unknown, searched over 360 deg) and the frame's
   altitude prior (required). The corners a rotation leaves empty are filled with the mean of
   the frame so that they add no strong edges, and edges within ``border_px`` of them are
   dropped (gray-output pipelines keep the fill and pass the valid mask to the matcher).
2. **Edges**: the pipeline's filter then edge extractor run on the warped frame, and once per
   (pipeline, reference, pyramid level) on the whole reference (cached on the pipeline).
3. **Search window**: a square of ``window_m`` metres of reference around the prior position,
   clipped to the reference; the whole reference when there is no prior.
4. **Match -> position**: the matcher's best template position gives the reference pixel under
   the principal point (the point below a nadir camera), then map metres via the reference's
   georeference. Matchers that measure a similarity (``sift``, ``orb``) map the principal point
   through it and so also give heading and scale.
5. **Search** (:mod:`~mlauvv.framework.evaluation.fix_search`): with ``heading_sigma_deg > 0``
   (or no heading) headings within about +-3 sigma, with ``scale_sigma > 0`` a few scales, are
   tried coarse-to-fine; with no prior the whole reference is searched on a downsampled
   pyramid level first, then refined in a small window. With a known heading, no sigma and a
   prior, exactly one match is made (the paper pipelines' results are those of that one match).
6. **Covariance**: from the matcher's own calibrated model where it has one (the robust
   matchers), else from its confidence (PSR): isotropic with
   ``sigma = clip(sigma_scale_px / PSR, sigma_min_px, half window diagonal)`` reference pixels.

The measurement's extras hold ``heading_deg`` (used or found, clockwise from north),
``heading_sigma_deg`` (its 1-sigma: the search's, or ``heading_sigma_deg`` echoed when nothing
was measured; ``heading_measured`` says which) and ``scale`` (found GSD relative to the
altitude prior; 1.0 if not searched).

Inputs that make a fix impossible give ``Measurement.invalid(reason)``; inputs that are the
caller's mistake (a NaN prior, no altitude, a non-north-up reference) raise ``InputError``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from mlauvv.errors import ConfigError, GeoreferenceError, InputError
from mlauvv.framework.core.types import Frame, Measurement, ReferenceMap
from mlauvv.framework.evaluation import fix_search
from mlauvv.framework.evaluation.warping import (  # re-exported: callers import them from here
    edge_map,
    frame_gsd,
    frame_priors,
    gray_output,
    reference_edges,
    reference_level,
    warp_frame,
)

if TYPE_CHECKING:
    from mlauvv.framework.evaluation.pipeline import Pipeline

__all__ = [
    "DEFAULT_WINDOW_M",
    "ROBUST_DEFAULT_PIPELINE",
    "LocateParams",
    "edge_map",
    "frame_gsd",
    "frame_priors",
    "gray_output",
    "locate",
    "reference_edges",
    "reference_level",
    "search_window",
    "warp_frame",
]

DEFAULT_WINDOW_M = 200.0
"""Default side of the search window in metres (400 px of a 0.5 m/px reference)."""

ROBUST_DEFAULT_PIPELINE = "gauss+none+gradorient"
"""The pipeline a navigator should use by default on real imagery (another date, poor heading):
the dense doubled-angle gradient-orientation matcher on Gaussian-smoothed gray. See
``bench/bench_robust.py`` for the figures behind the choice."""


@dataclass(frozen=True)
class LocateParams:
    """Tuning of :func:`locate` that is not the window size (see the module docstring)."""

    sigma_scale_px: float = 20.0
    sigma_min_px: float = 0.5
    border_px: int = 3
    """Edges this close to the empty corners of a rotated frame are dropped (filter halo)."""
    use_mask: bool = False
    """Pass the frame's valid-pixel mask to the matcher (exact, but masked NCC is ~4x slower);
    matchers with ``uses_mask = True`` always get it."""
    min_confidence: float = 0.0
    """Matches with a lower confidence are returned invalid ("ambiguous match")."""
    min_shift_px: int = 3
    """The clipped window must let the template move this many positions along each axis."""
    coarse_step_deg: float = 10.0
    """Heading spacing of the coarse search grid."""
    fine_step_deg: float = 1.0
    """The heading refinement stops below this step."""
    scale_step: float = 0.08
    """Spacing of the coarse scale grid in log-scale (about 8 %)."""
    max_scales: int = 5
    min_coarse_px: int = 40
    """A coarse pyramid level keeps the template's smaller side at least this many pixels."""
    max_level: int = 2
    refine_levels_finer: int = 0
    """Heading and scale are refined this many pyramid levels finer than the coarse grid."""
    relocalize_candidates: int = 3
    """Coarse peaks refined at full resolution when the whole reference is searched."""


def _check_reference(reference: ReferenceMap) -> None:
    if not reference.is_north_up:
        raise GeoreferenceError(
            f"reference {reference.source or ''}: template matching needs a north-up reference "
            f"(transform {reference.transform} is rotated or flipped)",
            path=reference.source,
        )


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


def _check_sigma(value: Any, name: str) -> float:
    if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
        raise ConfigError(f"{name} must be a finite number >= 0, got {value!r}")
    return float(value)


def _heading_prior(frame: Frame, heading_deg: float | None) -> float | None:
    if heading_deg is not None:
        if not (isinstance(heading_deg, int | float) and math.isfinite(heading_deg)):
            raise InputError(f"heading_deg must be a finite number or None, got {heading_deg!r}")
        return float(heading_deg)
    h = frame.record.heading
    return float(h) if h is not None and math.isfinite(h) else None  # NaN hole: unknown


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
    heading_deg: float | None = None,
    heading_sigma_deg: float = 0.0,
    scale_sigma: float = 0.0,
    params: LocateParams | None = None,
) -> Measurement:
    """Absolute ``(easting, northing)`` fix of ``frame`` on ``reference`` (see module docstring).

    ``prior`` is ``(easting, northing)`` or None (search the whole reference). ``runtime_ms``
    covers the per-frame work (warp, filter, edges, crop, match, search); building the cached
    reference edge map is reported once in ``extras["reference_edges_ms"]``.
    """
    p = params or LocateParams()
    source = pipeline.name
    t_ref = time.perf_counter()
    _check_reference(reference)
    heading_sigma_deg = _check_sigma(heading_sigma_deg, "heading_sigma_deg")
    scale_sigma = _check_sigma(scale_sigma, "scale_sigma")
    heading = _heading_prior(frame, heading_deg)
    frame_gsd(frame.record)  # the altitude prior is required whatever is searched
    cached = pipeline.has_cached_edges(reference)
    reference_edges(pipeline, reference, p.border_px)
    extras: dict[str, Any] = {}
    if not cached:
        extras["reference_edges_ms"] = (time.perf_counter() - t_ref) * 1e3

    t0, c0 = time.perf_counter(), time.process_time()
    box = search_window(reference, prior, window_m)
    x0, y0, x1, y1, side = box
    extras["window"] = (x0, y0, x1, y1)

    def invalid(reason: str, **kw: Any) -> Measurement:
        extras["cpu_ms"] = (time.process_time() - c0) * 1e3
        return Measurement.invalid(
            reason, source=source, runtime_ms=(time.perf_counter() - t0) * 1e3, extras=extras,
            **kw,
        )  # fmt: skip

    if _is_flat(pipeline, reference):
        name = f"reference {reference.source}" if reference.source else "the reference"
        return invalid(f"{name} has no texture (a constant image): nothing to match")
    search = fix_search.SearchPlan.make(
        pipeline, frame, reference, prior, heading, heading_sigma_deg, scale_sigma, p
    )
    # The footprint checks use the template at the prior heading (0 when unknown), level 0.
    tmpl, valid, (px, py) = search.template(search.heading0, 1.0, 0)
    th, tw = tmpl.shape
    extras["template_ms"] = (time.perf_counter() - t0) * 1e3
    room = p.min_shift_px - 1  # the template must be able to move to find a peak
    rh, rw = reference.shape
    if th + room > rh or tw + room > rw:
        return invalid(
            f"frame footprint {tw}x{th} px at the reference GSD is larger than the whole "
            f"reference ({rw}x{rh} px, less {room} px to move): fly lower or use a larger "
            "reference"
        )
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
    if search.single:
        cand = search.evaluate_template(tmpl, valid, (px, py), None, box[:4])
    else:
        cand = search.run(box[:4])
    if cand is None:
        return invalid(search.failure or "no heading or scale of the search fits the window")
    result = cand.result
    extras.update(match_ms=result.runtime_ms, score=result.score, **result.extras)
    extras.update(search.extras(cand))
    if not result.valid:
        return invalid(result.reason, confidence=result.confidence)
    if result.confidence < p.min_confidence:
        return invalid(
            f"ambiguous match: confidence {result.confidence:.2f} < {p.min_confidence}",
            confidence=result.confidence,
        )
    east, north = reference.pixel_to_map(cand.col, cand.row)
    extras["reference_pixel"] = (float(cand.col), float(cand.row))
    if cand.cov_px is None:
        cov = _covariance(result.confidence, reference.gsd, side, p)
    else:
        cap = max(p.sigma_min_px, side / math.sqrt(2.0)) ** 2
        cov = np.minimum(cand.cov_px, cap) * reference.gsd**2
    # CPU time of the process over the same span as runtime_ms (OpenCV's threads included):
    # it moves far less than wall time with the machine's load, so time-weighted choices made
    # on one machine's tables hold on another's.
    extras["cpu_ms"] = (time.process_time() - c0) * 1e3
    return Measurement(
        position=np.array([float(east), float(north)]),
        covariance=cov,
        confidence=result.confidence,
        source=source,
        runtime_ms=(time.perf_counter() - t0) * 1e3,
        extras=extras,
    )


def _is_flat(pipeline: Pipeline, reference: ReferenceMap) -> bool:
    """Is the reference's gray image constant over its valid pixels? (cached per reference)"""

    def build() -> bool:
        gray = reference.gray
        vals = gray[reference.valid] if reference.valid is not None else gray
        return vals.size == 0 or int(vals.max()) == int(vals.min())

    return pipeline.cached_edges(reference, build, tag="flat")
