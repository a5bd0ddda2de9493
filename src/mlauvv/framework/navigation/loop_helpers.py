"""Helpers of the navigation loop: bad input checked up front, heading corrections, VO widening."""

from __future__ import annotations

from typing import Any, TypeGuard

import numpy as np

from mlauvv.errors import DataError
from mlauvv.framework.core.types import Frame, Measurement, ReferenceMap
from mlauvv.framework.navigation.heading import HeadingState, wrap180
from mlauvv.framework.navigation.track import TrackHeading
from mlauvv.framework.navigation.windows import footprint_m


def finite(x: Any) -> TypeGuard[float]:
    return x is not None and bool(np.isfinite(x))


def widen_by_heading(meas: Measurement, sigma_deg: float) -> Measurement:
    """A displacement turned into map axes with an uncertain heading is uncertain across
    its direction by ``sigma * |d|`` (small-angle)."""
    if meas.covariance is None or not np.isfinite(sigma_deg):
        return meas
    d = meas.position
    across = np.array([-d[1], d[0]])
    s = np.deg2rad(min(sigma_deg, 90.0))
    return meas.with_(covariance=meas.covariance + s * s * np.outer(across, across))


def keep_on_reference(meas: Measurement, origin: np.ndarray, ref: ReferenceMap) -> Measurement:
    """A coasted displacement shortened so that it does not carry the estimate off the
    reference (its covariance kept): coasting extrapolates the last velocity, and over a long
    gap (Seneca: 73 s between two frames, a loop outside the survey) it would fly on straight,
    350 m off the map, where no fix can reach it, while the drone was surveying that map.
    The reference is the prior on where it flies; a start off it is left as is."""
    o = np.asarray(origin, float)
    d = meas.position
    if not (np.all(np.isfinite(o)) and np.all(np.isfinite(d))) or not bool(ref.contains(*o)):
        return meas
    if bool(ref.contains(*(o + d))):
        return meas
    # The farthest of 64 points along d that lies on the (valid) reference.
    t = np.linspace(0.0, 1.0, 65)
    inside = np.asarray(ref.contains(o[0] + t * d[0], o[1] + t * d[1]), bool)
    lo = float(t[inside].max())
    return meas.with_(
        position=lo * d, reason=f"{meas.reason}; shortened to {lo:.2f} on the reference"
    )


def variance(m: Measurement) -> float:
    """Mean per-axis variance of a measurement (0 without covariance)."""
    return 0.0 if m.covariance is None else float(np.trace(m.covariance)) / 2


def correct_heading(
    heading: HeadingState, track: TrackHeading, fix: Measurement, vo_measured: bool = True
) -> None:
    """Take the heading a fix found (contract: ``extras["heading_deg"]``/``["heading_sigma_deg"]``)
    and the one the track between accepted fixes shows; ``vo_measured``: VO measured this
    frame's displacement (see :func:`_refused_search`)."""
    if not fix.valid:
        return
    h = fix.extras.get("heading_deg")
    hs = fix.extras.get("heading_sigma_deg")
    if fix.extras.get("heading_measured") is False:
        h = hs = None  # the heading it was asked with, echoed: no information
    found = (float(h), max(float(hs), 1e-3)) if finite(h) and finite(hs) else None
    if fix.status == "relocalised":
        track.restart(fix.position, variance(fix))
        if found is not None:
            heading.reset(*found)
            heading.measured()
        return
    if found is not None:
        if heading.update(*found):
            heading.measured()
            heading.refused = None
        elif heading.recovering:
            _refused_search(heading, *found, vo_measured)
    seen = track.add_fix(fix.position, variance(fix))
    if seen is None:
        return
    delta, sigma = seen
    if heading.update(heading.mean + delta, sigma):
        track.pending = None
    elif track.pending is not None and abs(wrap180(delta - track.pending)) < 20.0:
        # Two track headings in a row, each far beyond the state's sigma and agreeing: the
        # state is the one that is wrong (a template match turned half-way round: edge and
        # gradient-orientation matching cannot tell 180 deg apart on straight roads).
        heading.reset(heading.mean + delta, 2.0 * sigma)
        track.pending = None
    else:
        track.pending = delta


def _refused_search(
    heading: HeadingState, found_deg: float, sigma_deg: float, vo_measured: bool = True
) -> None:
    """A heading search the state's gate refused: two in a row that agree (relative to the
    state, which VO turns between them) say the state is what is wrong. Seen on synthetic
    seed 42: after a 20 deg turn VO did not see, the searches of the doubt found the true
    heading twice (27 deg off the state, 4.9 and 2.4 deg sigma) and the gate refused both by
    less than a degree. Only where VO measured the frame: ground too bare for VO is too bare
    for a heading search to overrule the state (synthetic seed 43: 80 frames without VO, two
    searches 35 and 43 deg off, scoring half what the true heading scores on textured
    ground, turned a state right to 2 deg by 43 deg)."""
    if not vo_measured:
        heading.refused = None
        return
    delta = wrap180(found_deg - heading.mean)
    agree = heading.refused is not None and abs(wrap180(delta - heading.refused)) < max(
        3.0 * sigma_deg, 5.0
    )
    if agree:
        heading.reset(found_deg, sigma_deg)
        heading.measured()
        heading.refused = None
    else:
        heading.refused = delta


def check_reference_texture(ref: ReferenceMap) -> None:
    gray = ref.gray if ref.valid is None else ref.gray[ref.valid]
    std = float(gray.std()) if gray.size else 0.0
    if std < 1.0:
        raise DataError(
            f"navigator: reference {ref.source or ''} has no texture (gray std {std:.2f}): "
            "there is nothing to match frames against".replace("reference  ", "reference ")
        )


def check_footprint(frame: Frame, ref: ReferenceMap) -> None:
    w, h = footprint_m(frame.camera, frame.altitude)
    e0, n0, e1, n1 = ref.extent()
    rw, rh = e1 - e0, n1 - n0
    if not ((w <= rw and h <= rh) or (h <= rw and w <= rh)):
        raise DataError(
            f"navigator: frame {frame.index} ({frame.name}) covers {w:.0f} x {h:.0f} m from "
            f"{frame.altitude:g} m, more than the whole {rw:.0f} x {rh:.0f} m reference "
            f"{ref.source or ''}: nothing to match it in (a larger reference, or lower frames)"
        )
