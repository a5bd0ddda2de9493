"""Asking a pipeline for a fix with what the state knows, and confirming relocalisations.

:func:`request_fix` speaks the ``locate`` contract: window from the state, ``heading_deg`` and
``heading_sigma_deg`` from the heading filter, ``scale_sigma``; the fix answers with
``extras["heading_deg"]``/``["heading_sigma_deg"]``. Where the installed ``locate`` does not take
those yet, the frame is warped with the state's heading instead, and a heading known to worse than
+-30 deg (3 sigma) is searched here: the best confidence over headings ``HEADING_STEP_DEG`` apart,
then a quarter step around it, refined by a parabola.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import math
from typing import Any

import numpy as np

from mlauvv.framework.core.types import Frame, Measurement, ReferenceMap
from mlauvv.framework.navigation.gating import relative_margin

HEADING_STEP_DEG = 10.0
"""Spacing of the navigator's own heading search (used only where locate has none)."""
MAX_HEADINGS = 36
SEARCH_ABOVE_DEG = 30.0
"""A fix searches headings (locate's search, or the navigator's own) only when 3 sigma of the
heading exceeds this: edge matching tolerates a few degrees, and on the synthetic world the best
confidence over headings is 5-15 deg off often enough that searching at every frame made the
heading worse (9 deg mean error over 250 frames of seed 0, against 0.6 deg without)."""


def with_heading(frame: Frame, heading_deg: float) -> Frame:
    """``frame`` as the navigator believes it: its heading prior replaced by ``heading_deg``."""
    return Frame(dataclasses.replace(frame.record, heading=float(heading_deg) % 360.0), frame.image)


@functools.cache
def _locate_takes_heading() -> bool:
    from mlauvv.framework.evaluation.localize import locate

    return "heading_sigma_deg" in inspect.signature(locate).parameters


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
) -> Measurement:
    """A fix of ``frame`` from ``pipeline`` (prior None: the whole reference)."""
    from mlauvv.framework.evaluation.localize import locate

    searched = 3.0 * heading_sigma_deg > SEARCH_ABOVE_DEG
    if _locate_takes_heading():  # the contract's keywords (the installed locate may predate it)
        return locate(  # type: ignore[call-arg, unused-ignore]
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
    span = min(3.0 * heading_sigma_deg, 180.0)
    if not searched:
        return locate(
            pipeline, with_heading(frame, heading_deg), reference, prior, window_m=window_m
        )
    # Coarse: headings HEADING_STEP_DEG apart over +-3 sigma (all around when unknown); fine: a
    # quarter step around the best, then a parabola through the fine confidences.
    n = min(MAX_HEADINGS, 2 * math.ceil(span / HEADING_STEP_DEG) + 1)
    step = 360.0 / n if span >= 180.0 else HEADING_STEP_DEG
    coarse = heading_deg + (np.arange(n) - (n - 1) / 2) * step
    tries = {float(h): _at(pipeline, frame, reference, prior, window_m, h) for h in coarse}
    best = max(tries, key=lambda h: _score(tries[h]))
    if not tries[best].valid:
        return tries[best]
    fine = step / 4
    for h in (best - 2 * fine, best - fine, best + fine, best + 2 * fine):
        tries.setdefault(h, _at(pipeline, frame, reference, prior, window_m, h))
    best = max(tries, key=lambda h: _score(tries[h]))
    found = best
    a, b, c = (_score(tries.get(best + d * fine, tries[best])) for d in (-1, 0, 1))
    if np.isfinite([a, b, c]).all() and (a - 2 * b + c) < 0:
        found += float(np.clip(0.5 * (a - c) / (a - 2 * b + c), -0.5, 0.5)) * fine
    fix = tries[best]
    # The sigma is a full coarse step: on the synthetic world the best confidence is a few
    # degrees off often enough that a quarter step made the heading state confidently wrong.
    extras = {**fix.extras, "heading_deg": found % 360.0, "heading_sigma_deg": step}
    extras["headings_tried"], extras["heading_measured"] = len(tries), True
    total = float(np.nansum([t.runtime_ms for t in tries.values()]))
    return fix.with_(extras=extras, runtime_ms=total)


def _at(pipeline, frame, reference, prior, window_m, heading) -> Measurement:
    from mlauvv.framework.evaluation.localize import locate

    return locate(pipeline, with_heading(frame, heading), reference, prior, window_m=window_m)


def _score(m: Measurement) -> float:
    return float(m.confidence) if m.valid and np.isfinite(m.confidence) else -np.inf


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
