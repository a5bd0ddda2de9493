"""Asking a pipeline for a fix with what the state knows, and confirming relocalisations.

:func:`request_fix` speaks the ``locate`` contract: window from the state, ``heading_deg`` and
``heading_sigma_deg`` from the heading filter, ``scale_sigma``; the fix answers with
``extras["heading_deg"]``/``["heading_sigma_deg"]``. A heading known to better than +-30 deg
(3 sigma) is used as it is; a worse one is searched. With a position prior the search is
:func:`consistent_search`: each heading may only place the frame within ``reach_m`` of the
prediction, because on repetitive ground a frame turned by 90 or 180 deg matches somewhere
else about as well as it matches where it is (see there). Lost (no prior), locate's own search
runs over the whole reference.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from mlauvv.framework.core.types import Frame, Measurement, ReferenceMap
from mlauvv.framework.evaluation.fix_search import (
    HEADING_SIGMA_FLOOR_DEG,
    HEADING_SIGMA_POWER,
    HEADING_SIGMA_SCALE_DEG,
)
from mlauvv.framework.navigation.gating import relative_margin
from mlauvv.framework.navigation.heading import SEARCH_ABOVE_DEG
from mlauvv.framework.navigation.windows import footprint_m, footprint_side_m

HEADING_STEP_DEG = 10.0
"""Spacing of the coarse headings of :func:`consistent_search`."""
FINE_STEP_DEG = 1.0
"""The heading refinement of :func:`consistent_search` halves its step down to this."""
REFINE_CANDIDATES = 3
"""Coarse local maxima of :func:`consistent_search` refined before the best is chosen."""


def with_heading(frame: Frame, heading_deg: float) -> Frame:
    """``frame`` as the navigator believes it: its heading prior replaced by ``heading_deg``."""
    return Frame(dataclasses.replace(frame.record, heading=float(heading_deg) % 360.0), frame.image)


def request_fix(
    pipeline: Any,
    frame: Frame,
    reference: ReferenceMap,
    prior: np.ndarray | None,
    *,
    window_m: float,
    heading_deg: float,
    heading_sigma_deg: float,
    scale_sigma: float = 0.0,
    reach_m: float | None = None,
    search: bool | None = None,
) -> Measurement:
    """A fix of ``frame`` from ``pipeline`` (prior None: the whole reference); ``reach_m``: how
    far from ``prior`` the frame may lie (k sigma of the prediction), for a heading search;
    ``search``: search the heading (None: when 3 sigma exceeds ``SEARCH_ABOVE_DEG``)."""
    from mlauvv.framework.evaluation.localize import locate

    searched = 3.0 * heading_sigma_deg > SEARCH_ABOVE_DEG if search is None else search
    if searched and prior is not None and reach_m is not None:
        return consistent_search(
            pipeline,
            frame,
            reference,
            prior,
            heading_deg=heading_deg,
            heading_sigma_deg=heading_sigma_deg,
            reach_m=reach_m,
            window_m=window_m,
            scale_sigma=scale_sigma,
        )
    return locate(
        pipeline,
        frame,
        reference,
        prior,
        window_m=window_m,
        heading_deg=float(heading_deg) % 360.0,
        # A heading known to +-30 deg is used as is (see SEARCH_ABOVE_DEG): the track and VO
        # refine it; searching at every frame made it worse on the synthetic world.
        heading_sigma_deg=float(heading_sigma_deg) if searched else 0.0,
        scale_sigma=float(scale_sigma),
    )


def consistent_search(
    pipeline: Any,
    frame: Frame,
    reference: ReferenceMap,
    prior: np.ndarray,
    *,
    heading_deg: float,
    heading_sigma_deg: float,
    reach_m: float,
    window_m: float,
    scale_sigma: float = 0.0,
) -> Measurement:
    """The heading within +-3 sigma (all round when unknown) whose match, *within ``reach_m``
    of the prediction*, scores best: headings ``HEADING_STEP_DEG`` apart, then halving steps
    around the best down to ``FINE_STEP_DEG``.

    Each heading gets a window of its own turned footprint plus ``reach_m`` each side, so no
    heading can win with a peak the position state rules out. Why: on the synthetic world's
    street grid, the first frame of seed 42 turned by 90 deg scores 0.41 at 44 m from where the
    drone is, against 0.37 for the true heading at 1.4 m, in a window of five footprints
    (locate's own search took the 90 deg); within 15 m of the start (known to 5 m) the true
    heading scores best on every one of the first 20 frames. Matches are compared by score
    (the matcher's correlation): PSR, which the calibrated sigma uses, ranked a wrong heading
    first on frame 0.
    """
    from mlauvv.framework.evaluation.localize import locate

    span = min(3.0 * float(heading_sigma_deg), 180.0)
    if span >= 180.0:
        n = round(360.0 / HEADING_STEP_DEG)
        step = 360.0 / n
        coarse = [heading_deg + k * step for k in range(n)]
    else:
        step = HEADING_STEP_DEG
        n = math.ceil(span / step)
        coarse = [heading_deg + k * step for k in range(-n, n + 1)]
    reach = max(float(reach_m), 0.0)
    tries: dict[float, Measurement] = {}

    def at(h: float) -> Measurement:
        key = round(h % 360.0, 6)
        if key not in tries:
            side = footprint_side_m(
                frame.camera, frame.altitude, h, 0.0, k=2.0, scale_sigma=scale_sigma
            )
            side = min(side + 2.0 * reach, window_m)
            tries[key] = locate(
                pipeline,
                frame,
                reference,
                prior,
                window_m=max(side, 1.0),
                heading_deg=h % 360.0,
                scale_sigma=float(scale_sigma),
            )
        return tries[key]

    def score(h: float) -> float:
        m = at(h)
        # The square window leaves a turned, oblong footprint more room along its short side:
        # a peak beyond the reach is no more allowed there than elsewhere.
        far = m.valid and float(np.hypot(*(m.position - prior))) > reach + reference.gsd
        return -np.inf if far else _score(m)

    asked = at(heading_deg)
    if not asked.valid and not _fits(frame, reference, heading_deg):
        # As locate's own search: the footprint is checked at the state's heading. A reference
        # that holds the frame only turned far from it leaves no room to find a peak, only to
        # place the frame (a 60 x 40 m reference, a 43 x 35 m footprint turned by 74 deg).
        return asked
    scores = [score(h) for h in coarse]
    top = int(np.argmax(scores))
    if not np.isfinite(scores[top]):
        # No heading places the frame within reach: the state's own heading's fix, for the gate
        # to judge, not the span's edge heading's (an arbitrary one).
        return asked
    # The true heading's peak is narrow in heading (a street grid turned by a few degrees no
    # longer lines up) and a false one's broad, so a coarse step can rank the false one first:
    # the best REFINE_CANDIDATES coarse local maxima are all refined before one is chosen.
    ring = span >= 180.0
    seeds = [
        i
        for i in np.argsort(scores)[::-1]
        if np.isfinite(scores[i]) and _local_max(scores, int(i), ring)
    ][:REFINE_CANDIDATES]
    finals = []
    for i in seeds or [top]:
        best, fine = coarse[i], step / 2.0
        while fine >= FINE_STEP_DEG:
            best = max((best - fine, best, best + fine), key=score)
            fine /= 2.0
        finals.append(best)
    best = max(finals, key=score)
    fix = at(best)
    # The chosen heading matched once more over the state's own window: where its peak is the
    # one within the reach, that is an ordinary fix, whose PSR (over the whole window, not a
    # reach-sized box, which would make it low) gives the calibrated sigmas.
    whole = locate(
        pipeline, frame, reference, prior, window_m=window_m, heading_deg=best % 360.0,
        scale_sigma=float(scale_sigma),
    )  # fmt: skip
    if whole.valid and np.hypot(*(whole.position - fix.position)) <= 2.0 * reference.gsd:
        fix = whole
    conf = max(float(fix.confidence), 1e-3) if np.isfinite(fix.confidence) else 1e-3
    sigma = math.hypot(
        HEADING_SIGMA_SCALE_DEG * conf**-HEADING_SIGMA_POWER, HEADING_SIGMA_FLOOR_DEG
    )
    extras = {
        **fix.extras,
        "heading_deg": best % 360.0,
        "heading_sigma_deg": min(max(sigma, 2.0 * fine), 180.0),
        "heading_measured": True,
        "headings_tried": len(tries),
        "reach_m": reach,
    }
    total = float(np.nansum([t.runtime_ms for t in (*tries.values(), whole)]))
    return fix.with_(extras=extras, runtime_ms=total)


def _fits(frame: Frame, reference: ReferenceMap, heading_deg: float) -> bool:
    """Does the frame's footprint turned to ``heading_deg`` fit the reference's extent?"""
    w, h = footprint_m(frame.camera, frame.altitude)
    t = math.radians(heading_deg)
    c, s = abs(math.cos(t)), abs(math.sin(t))
    e0, n0, e1, n1 = reference.extent()
    return w * c + h * s <= e1 - e0 and w * s + h * c <= n1 - n0


def _local_max(scores: list[float], i: int, ring: bool) -> bool:
    """Is coarse heading ``i`` at least as good as its neighbours (around the circle if
    ``ring``)?"""
    n = len(scores)
    near = [(i + d) % n for d in (-1, 1)] if ring else [j for j in (i - 1, i + 1) if 0 <= j < n]
    return all(scores[i] >= scores[j] for j in near)


def _score(m: Measurement) -> float:
    s = m.extras.get("score")
    if not m.valid or s is None or not np.isfinite(s):
        return -np.inf
    return float(s)


def turn_vector(d: np.ndarray, turn_deg: float) -> np.ndarray:
    """``(east, north)`` vector ``d`` turned clockwise by ``turn_deg`` (headings' sense)."""
    t = math.radians(turn_deg)
    c, s = math.cos(t), math.sin(t)
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])


Candidate = tuple[np.ndarray, float, bool]
"""An unconfirmed whole-reference fix: its position, the heading it found (NaN: none), and
whether its peak is known to be distinct (``gating.relative_margin`` at least the bar)."""


def confirm(
    fix: Measurement,
    candidate: Candidate | None,
    vo: Measurement | None,
    vo_heading_deg: float = math.nan,
    *,
    min_margin: float = math.inf,
    unique_margin: float = math.inf,
) -> tuple[Measurement, Candidate | None]:
    """A whole-reference fix re-seeds the filter only when the previous frame's one, moved
    by this frame's VO displacement, agrees with it: a lone false match must not win.

    VO's displacement was turned into map axes with the state's heading ``vo_heading_deg``;
    when the previous fix found a heading of its own, the displacement is turned with that one
    instead. A lost state's heading is often what is wrong (it drifted through a strip turn),
    and two true fixes agree in the frame of the heading they found, where a false pair does
    not.

    A coasted displacement (VO failed: a guess, with a covariance wide enough to let two
    random matches agree) links two fixes only when both peaks are known to be distinct, their
    relative margin (``gating.relative_margin``) at least ``min_margin``: on Seneca the false
    whole-reference matches are those of a field of the same stripes, ambiguous by that
    measure, and the lost frames are the strip turns, where VO fails.

    A peak whose relative margin reaches ``unique_margin`` is taken alone, as Lowe's ratio
    test takes a descriptor match whose second-best is below 0.8 of the best (0.2)."""
    if fix.status != "relocalised":
        # No candidate from this frame (no fix, or an ambiguous one): the previous frame's
        # candidate cannot be linked to a later one by this frame's VO alone.
        return fix, None
    rel = relative_margin(fix)
    distinct = bool(min_margin > 0 and np.isfinite(rel) and rel >= min_margin)
    if distinct and rel >= unique_margin:
        return fix, None
    if candidate is not None:
        position, cand_heading, cand_distinct = candidate
        measured = vo is not None and vo.valid and not vo.source.endswith(":coast")
        coasted = vo is not None and vo.valid and not measured and distinct and cand_distinct
        if vo is not None and (measured or coasted):
            moved = vo.position
            if math.isfinite(cand_heading) and math.isfinite(vo_heading_deg):
                moved = turn_vector(moved, cand_heading - vo_heading_deg)
            spread = 0.0
            if vo.covariance is not None:
                spread = float(np.sqrt(max(np.trace(vo.covariance), 0.0)))
            if np.linalg.norm(fix.position - (position + moved)) <= max(10.0, 3 * spread):
                return fix, None
    unconfirmed = fix.with_(
        valid=False,
        reason="unconfirmed whole-reference fix: waiting for the next frame to agree",
    )
    found = fix.extras.get("heading_deg") if fix.extras.get("heading_measured") else None
    heading = float(found) if found is not None and np.isfinite(found) else math.nan
    return unconfirmed, (fix.position.copy(), heading, distinct)
