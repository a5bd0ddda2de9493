"""Helpers of the navigation loop: bad input checked up front, heading corrections, VO widening."""

from __future__ import annotations

from dataclasses import dataclass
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


def keep_on_reference(
    meas: Measurement, origin: np.ndarray, ref: ReferenceMap, *, bring_back: bool = True
) -> Measurement:
    """A displacement that would carry the estimate off the reference, ending instead on the
    nearest point of the reference's valid area (its covariance kept).

    The reference is the prior on where the drone flies (a survey flies over the map it is
    matched against): coasting extrapolates the last velocity, and over a long gap (Seneca: 73
    s between two frames, a loop outside the survey) it flew on straight, 350 m off the map,
    where no fix can reach it; VO turned with a heading gone wrong does the same, and once off
    the map a shortened step alone never brings it back (the particles' noise keeps it there).
    So an estimate already off is brought back too, unless ``bring_back`` is False (a flight
    that started off the map may still be flying towards it)."""
    o = np.asarray(origin, float)
    d = meas.position
    if not (np.all(np.isfinite(o)) and np.all(np.isfinite(d))):
        return meas
    target = o + d
    if bool(ref.contains(*target)) or not (bring_back or bool(ref.contains(*o))):
        return meas
    near = nearest_on_reference(ref, target)
    if near is None:
        return meas
    return meas.with_(
        position=near - o,
        reason=f"{meas.reason}; ended on the reference, {float(np.hypot(*(near - target))):.0f} m "
        "from where it pointed",
    )


_NEAREST: dict[int, tuple[Any, np.ndarray]] = {}
"""Per reference mask: the index of the nearest valid pixel of every pixel (one at a time)."""
INWARD_M = 10.0
"""The valid area is eroded by this much first, so that the point lies inside it and the
particles' spread around it (the mean of 1,000 particles of a 200 m cloud moves by 6 m a
step) does not carry the estimate back over the border."""


def nearest_on_reference(ref: ReferenceMap, point: np.ndarray) -> np.ndarray | None:
    """The map point of the valid pixel nearest ``point`` (None: the reference has none)."""
    from scipy import ndimage

    h, w = ref.shape
    valid = np.ones((h, w), bool) if ref.valid is None else np.asarray(ref.valid, bool)
    key = id(ref.valid) if ref.valid is not None else id(ref)
    hit = _NEAREST.get(key)
    if hit is None or hit[0] is not (ref.valid if ref.valid is not None else ref):
        px = max(1, round(INWARD_M / ref.gsd))
        inner = ndimage.binary_erosion(valid, iterations=px, border_value=0)
        if not inner.any():
            inner = valid
        if not inner.any():
            return None
        idx = ndimage.distance_transform_edt(~inner, return_distances=False, return_indices=True)
        _NEAREST.clear()
        hit = _NEAREST[key] = (ref.valid if ref.valid is not None else ref, np.asarray(idx))
    col, row = ref.map_to_pixel(point[0], point[1])
    ci = int(np.clip(np.rint(col), 0, w - 1))
    ri = int(np.clip(np.rint(row), 0, h - 1))
    r, c = hit[1][0, ri, ci], hit[1][1, ri, ci]
    e, n = ref.pixel_to_map(c, r)
    return np.array([float(e), float(n)])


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


STEADY_TURN_DEG = 15.0
"""Priors changing by less than this from one frame to the next are a straight leg."""
STEADY_OFF_DEG = 45.0
"""A state this far from the priors of a straight leg is wrong: a GPS track there is off by
its crab angle (Seneca: up to 25-30 deg on one leg, against the image-matched headings)."""
STEADY_FRAMES = 2
"""Frames in a row of a straight leg whose prior the state is that far from, before the state
is put in doubt (chosen on Seneca: 2 gave a fused mean of 54.2 m; resetting the state to the
prior instead, which a compass biased by 60 deg defeats, 51.8 m with 2 and 58.8 m with 3)."""
STEADY_RESET_SIGMA_DEG = 15.0
"""Sigma at which a state wider than it takes a steady prior: 3 sigma covers a crab angle, so
the next fix still searches the headings around the prior."""


@dataclass
class SteadyPriors:
    """Puts the heading in doubt when the priors fly a straight leg far from the state.

    The state's own test of the priors (``HeadingState.update_prior``) weighs them with a
    noise it adapts from their innovations, so a state that went wrong makes the priors look
    noisy and stays wrong: on the real Seneca flight a turn measured from a state 47 deg off
    left it 85-99 deg from seven priors in a row that agreed to within 10 deg (frames
    103-109), with the adapted prior sigma at its 30 deg bound. Steady priors are judged by
    themselves instead: their frame-to-frame change is small (white 30 deg noise changes by
    42 deg a frame; two steady changes in a row whose priors also lie 45 deg off a state held
    right happen 0.6 times in 600 frames, simulated). The state is widened to cover the
    prior, not reset to it, since a steady prior may be the biased one (a compass 60 deg off,
    ``tests/test_heading_recovery.py``): the fix searches and the images decide. Priors that
    the heading module judges to be white noise (``HeadingState.recovering``) are left to its
    recovery."""

    last: float | None = None
    off: int = 0

    def check(self, heading: HeadingState, prior: float | None) -> bool:
        """Account this frame's prior; True when it widened the heading."""
        if not finite(prior) or not heading.known or heading.recovering:
            self.last, self.off = None, 0
            return False
        steady = self.last is not None and abs(wrap180(prior - self.last)) < STEADY_TURN_DEG
        self.last = float(prior)
        if steady and heading.sigma > STEADY_RESET_SIGMA_DEG:
            # A state widened by a VO gap takes the steady prior at what a straight leg's
            # track is worth, not at the noise adapted from innovations against a wrong state.
            heading.update(prior, STEADY_RESET_SIGMA_DEG)
        far = abs(wrap180(prior - heading.mean)) > max(STEADY_OFF_DEG, 3.0 * heading.sigma)
        self.off = self.off + 1 if steady and far else 0
        if self.off < STEADY_FRAMES:
            return False
        # Widened, not reset: the prior could be the biased one (a compass off by 60 deg is as
        # steady), so this frame's fix searches every heading between them and the images
        # decide; if nothing measures the heading, the next steady prior is taken (above).
        off = abs(wrap180(prior - heading.mean))
        heading.var = max(heading.var, (0.5 * off) ** 2)
        self.off = 0
        return True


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


def start_position(frame: Frame, start: np.ndarray | None) -> np.ndarray:
    """Where the loop starts: ``start`` if given, else the first frame's truth."""
    if start is not None:
        s = np.asarray(start, float).reshape(2)
    elif frame.position is not None:
        s = np.asarray(frame.position, float)
    else:
        raise DataError(
            f"navigator: frame {frame.index} ({frame.name}) has no position to start from; pass start="
        )
    if not np.isfinite(s).all():
        raise DataError(f"navigator: start position {s.tolist()} is not finite")
    return s
