"""Priors derived from a GPS track and image motion, for imported flights.

* :func:`track_headings`: direction of travel at each frame, smoothed over adjacent segments.
* :func:`measure_pair_motion`: for consecutive frames, register the images (SIFT + RANSAC
  similarity) and compare the image motion with the GPS displacement. That gives, per pair, the
  frame's ground sampling distance (metres of GPS baseline per pixel of image motion) and the
  ground direction of the image top. Over many pairs their medians calibrate what a GPS log
  alone does not hold: the height above ground and the camera's mounting/crab angle.

All angles are degrees clockwise from north (the heading convention of
:mod:`mlauvv.framework.core.geometry`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from mlauvv.errors import DataError
from mlauvv.framework.core.imageio import read_image
from mlauvv.framework.core.keypoints import keypoint_array, matched_points, ransac_similarity


def wrap180(deg: np.ndarray | float) -> np.ndarray:
    """Angles wrapped to ``[-180, 180)``."""
    return (np.asarray(deg, dtype=float) + 180.0) % 360.0 - 180.0


def circular_median(deg: Sequence[float] | np.ndarray) -> float:
    """A robust central angle: median of the deviations from the circular mean, in [0, 360)."""
    a = np.radians(np.asarray(deg, dtype=float))
    mean = math.atan2(float(np.sin(a).sum()), float(np.cos(a).sum()))
    d = wrap180(np.degrees(a - mean))
    return float((math.degrees(mean) + np.median(d)) % 360.0)


def track_headings(positions: np.ndarray, *, min_step_m: float = 0.5) -> np.ndarray:
    """``(N,)`` direction of travel (deg) at each frame from ``(N, 2)`` positions (NaN = unknown).

    The direction at frame i is that of the sum of the unit vectors of the track segments on
    either side of it (and half-weighted the next ones out), which smooths GPS noise and gives
    the mid-turn direction at a turn. Steps under ``min_step_m`` (hovering, GPS jitter) are
    ignored. NaN where no moving segment is near.
    """
    p = np.asarray(positions, dtype=float)
    n = len(p)
    seg = np.diff(p, axis=0)
    length = np.hypot(seg[:, 0], seg[:, 1]) if n > 1 else np.zeros(0)
    ok = np.isfinite(length) & (length >= min_step_m)
    unit = np.zeros_like(seg)
    unit[ok] = seg[ok] / length[ok, None]
    out = np.full(n, np.nan)
    for i in range(n):
        v = np.zeros(2)
        for k, w in ((i - 1, 1.0), (i, 1.0), (i - 2, 0.5), (i + 1, 0.5)):
            if 0 <= k < len(unit):
                v += w * unit[k]
        if np.hypot(*v) > 1e-9 and np.all(np.isfinite(p[i])):
            out[i] = math.degrees(math.atan2(v[0], v[1])) % 360.0
    return out


@dataclass(frozen=True)
class PairMotion:
    """Image motion between frames ``i`` and ``j`` compared with their GPS displacement."""

    i: int
    j: int
    gsd: float
    """Metres of GPS baseline per pixel of image motion (at the frames' resolution)."""
    heading: float
    """Ground direction of the image top (deg), from the motion's direction."""
    track: float
    """Direction of the GPS displacement (deg)."""
    inliers: int
    turn: float = 0.0
    """Heading change from frame ``i`` to ``j`` (deg, clockwise), from the image rotation."""


def measure_pair_motion(
    paths: Sequence[Path],
    positions: np.ndarray,
    *,
    max_pairs: int = 48,
    max_width: int = 480,
    min_baseline_m: float = 3.0,
    run: int = 4,
    progress: Callable[[int, int], None] | None = None,
) -> list[PairMotion]:
    """Register up to ``max_pairs`` consecutive frame pairs spread over the flight; those that match.

    ``positions`` is ``(N, 2)`` map metres (NaN = unknown). Pairs are taken in runs of ``run``
    consecutive ones, evenly spread: a frame inside a run serves two pairs, so its features are
    computed once for both. Images are reduced to at most ``max_width`` pixels for speed;
    results are in the frames' own pixels.

    One pair's GSD is noisy (GPS error over a baseline of a few tens of metres: on Seneca the
    pairs spread from 0.6x to 2.8x their median), so calibrations take the median of many.
    """
    pos = np.asarray(positions, dtype=float)
    cand = [
        i
        for i in range(len(paths) - 1)
        if np.all(np.isfinite(pos[i : i + 2]))
        and np.hypot(*(pos[i + 1] - pos[i])) >= min_baseline_m
    ]
    if len(cand) > max_pairs:
        run = max(1, min(run, max_pairs))
        starts = np.linspace(0, len(cand) - run, math.ceil(max_pairs / run)).round().astype(int)
        keep = sorted({k for s in starts for k in range(s, s + run)})[:max_pairs]
        cand = [cand[k] for k in keep]
    sift = cv2.SIFT_create(nfeatures=1500)
    cache: dict[int, tuple] = {}

    def features(k: int):
        if k not in cache:
            gray = read_image(paths[k], gray=True)
            h, w = gray.shape
            s = min(1.0, max_width / w)
            small = (
                cv2.resize(gray, None, fx=s, fy=s, interpolation=cv2.INTER_AREA) if s < 1 else gray
            )
            kp, desc = sift.detectAndCompute(small, None)
            pts = keypoint_array(kp) / s
            for old in [o for o in cache if o < k - 1]:  # pairs advance: keep memory flat
                del cache[old]
            cache[k] = (pts, desc, (w, h))
        return cache[k]

    out: list[PairMotion] = []
    for done, i in enumerate(cand, start=1):
        pa, da, (w, h) = features(i)
        pb, db, _ = features(i + 1)
        if progress is not None:
            progress(done, len(cand))
        if da is None or db is None or len(da) < 8 or len(db) < 8:
            continue
        src, dst = matched_points(pa, da, pb, db, ratio=0.75)
        if len(src) < 15:
            continue
        m, inl = ransac_similarity(src, dst, 3.0 * w / min(w, max_width))
        if m is None or inl is None or int(inl.sum()) < 12:
            continue
        scale = math.hypot(m[0, 0], m[1, 0])
        if not 0.7 < scale < 1.4:  # frames of one flight at similar heights: a false match
            continue
        c = np.array([(w - 1) / 2.0, (h - 1) / 2.0])
        du, dv = m[:, :2] @ c + m[:, 2] - c  # where frame i's centre lands in frame j
        de, dn = pos[i + 1] - pos[i]
        moved = math.hypot(du, dv)
        if moved < 2.0:
            continue
        # The ground point below camera i lies at -(de, dn) from camera j, seen at (du, dv):
        # bearing on the ground = bearing in the image (from its top) + heading.
        heading = math.degrees(math.atan2(-de, -dn)) - math.degrees(math.atan2(du, -dv))
        out.append(
            PairMotion(
                i=i,
                j=i + 1,
                gsd=math.hypot(de, dn) / moved,
                heading=heading % 360.0,
                track=math.degrees(math.atan2(de, dn)) % 360.0,
                inliers=int(inl.sum()),
                # Content turning anticlockwise in the image = the camera turning clockwise.
                turn=-math.degrees(math.atan2(m[1, 0], m[0, 0])),
            )
        )
    return out


@dataclass(frozen=True)
class HeadingCorrection:
    """How image motion corrected a heading prior: a constant offset plus quarter turns."""

    offset: float
    """Constant offset (deg) added to every frame (camera mount, crab angle, yaw bias)."""
    quarter_turns: np.ndarray
    """``(N,)`` int in 0..3: extra multiples of 90 deg per frame (e.g. a leg flown backwards)."""
    pairs: int


def correct_headings(base: np.ndarray, pairs: Sequence[PairMotion]) -> HeadingCorrection:
    """Fit ``heading = base + offset + 90 * k_i`` to the image-motion headings of ``pairs``.

    ``base`` is the ``(N,)`` prior (GPS track or a yaw column, NaN = unknown). Each pair votes
    for the quarter turn nearest to its residual; a frame takes the majority vote of its three
    nearest pairs (a single bad registration is outvoted), and ``offset`` is the circular median
    of the residuals left. With no usable pair the correction is zero.
    """
    n = len(base)
    res = []
    for p in pairs:
        b = base[p.i]
        if np.isfinite(b):
            res.append((p.i, float(wrap180(p.heading - b))))
    if not res:
        return HeadingCorrection(0.0, np.zeros(n, dtype=int), 0)
    idx = np.array([i for i, _ in res])
    r = np.array([v for _, v in res])
    k = np.rint(r / 90.0).astype(int) % 4
    offset = float(wrap180(circular_median(r - 90.0 * k)))
    turns = np.zeros(n, dtype=int)
    for f in range(n):
        near = np.argsort(np.abs(idx - f), kind="stable")[:3]
        votes = np.bincount(k[near], minlength=4)
        turns[f] = int(np.argmax(votes)) if votes.max() > 1 else int(k[near[0]])
    return HeadingCorrection(offset, turns, len(res))


MIN_CALIBRATION_PAIRS = 3


def altitude_prior(
    rel_alt: Sequence[float | None],
    gps_alt: Sequence[float | None],
    pairs: Sequence[PairMotion],
    focal_px: float,
    *,
    where: Sequence[str],
) -> tuple[np.ndarray, str]:
    """``(N,)`` height above ground per frame and a sentence saying where it came from.

    A relative altitude (above the take-off point) is taken as it is. Otherwise image motion
    calibrates it: each registered pair's GSD times ``focal_px`` is the height above ground, so
    the GPS altitude (above sea level) minus the median ground elevation gives each frame's
    height; without a GPS altitude the median height is used for every frame. ``where`` names
    each frame's source row for messages.
    """
    n = len(rel_alt)
    if all(a is not None and a > 0 for a in rel_alt):
        return np.array(rel_alt, dtype=float), "relative altitude (above take-off) of the data"
    if len(pairs) < MIN_CALIBRATION_PAIRS:
        raise DataError(
            f"altitude above ground unknown: the data has no relative altitude and image motion "
            f"calibrated only {len(pairs)} frame pair(s) (need {MIN_CALIBRATION_PAIRS}); pass "
            "--altitude METRES"
        )
    agl = np.array([m.gsd * focal_px for m in pairs])
    if all(a is not None for a in gps_alt):
        ground = float(np.median([gps_alt[m.i] - a for m, a in zip(pairs, agl, strict=True)]))
        out = np.array(gps_alt, dtype=float) - ground
        if (out <= 0).any():
            raise DataError(
                f"{where[int(np.argmin(out))]}: GPS altitude is below the ground elevation "
                f"{ground:.1f} m calibrated from image motion; pass --altitude METRES"
            )
        return out, (
            f"GPS altitude minus ground elevation {ground:.1f} m calibrated from image motion "
            f"({len(pairs)} frame pairs)"
        )
    med = float(np.median(agl))
    return np.full(n, med), (
        f"constant {med:.1f} m calibrated from image motion ({len(pairs)} frame pairs)"
    )


def heading_prior(
    yaw: Sequence[float | None],
    yaw_label: str,
    positions: np.ndarray,
    pairs: Sequence[PairMotion],
) -> tuple[np.ndarray, str | None, HeadingCorrection | None]:
    """``(N,)`` heading per frame (NaN = unknown), its source, and the image-motion correction.

    The base is the data's yaw when every frame has one, else the GPS track's direction of
    travel. Registered ``pairs`` correct the base for a constant offset (camera mount, crab
    angle) and per-frame quarter turns (a leg flown backwards, a yaw log that disagrees with the
    images); with none the base is returned as it is.
    """
    n = len(yaw)
    if all(y is not None for y in yaw):
        base, what = np.array(yaw, dtype=float) % 360.0, yaw_label
    elif np.all(np.isfinite(positions), axis=1).sum() >= 2:
        base, what = track_headings(positions), "GPS track direction of travel"
    else:
        return np.full(n, np.nan), None, None
    corr = correct_headings(base, pairs)
    if corr.pairs == 0:
        return base, f"{what} (not checked against image motion)", None
    out = (base + corr.offset + 90.0 * corr.quarter_turns) % 360.0
    turned = int(np.count_nonzero(corr.quarter_turns))
    extra = f", {turned} frame(s) turned by quarter turns" if turned else ""
    return (
        out,
        (
            f"{what} corrected by image motion (offset {corr.offset:+.1f} deg from {corr.pairs} "
            f"frame pairs{extra})"
        ),
        corr,
    )


def chain_headings(base: np.ndarray, pairs: Sequence[PairMotion]) -> tuple[np.ndarray, int]:
    """Headings carried through runs of registered consecutive pairs; ``(headings, chained)``.

    Within a run the heading changes by each pair's image-measured ``turn`` (accurate to about
    a degree, and it follows a fixed wing's yawing and turns, which a GPS track smooths away);
    the run's absolute level is the circular median of ``base`` over it. Frames outside any run
    keep ``base``. ``chained`` counts the frames inside runs.
    """
    out = np.array(base, dtype=float)
    turn = {p.i: p.turn for p in pairs if p.j == p.i + 1}
    chained, i, n = 0, 0, len(out)
    while i < n:
        j, rel = i, [0.0]
        while j in turn:
            rel.append(rel[-1] + turn[j])
            j += 1
        idx = np.arange(i, j + 1)
        ok = np.isfinite(out[idx])
        if j > i and ok.any():
            level = circular_median((out[idx] - np.array(rel))[ok])
            out[idx] = (np.array(rel) + level) % 360.0
            chained += len(idx)
        i = j + 1
    return out, chained
