"""The heading / scale / position search inside one fix (used by :func:`localize.locate`).

A *candidate* is one (heading, scale) warp of the frame matched in a box of one pyramid level.

* **Grid**: headings ``h0 + k * step`` within ``+-3 sigma`` (the whole circle when the heading is
  unknown or 3 sigma reaches 180 deg), scales ``exp(k * scale_step)`` within ``+-2 scale_sigma``.
* **Coarse**: when the grid has several points or the whole reference is searched, all of them
  are matched on a downsampled level of the pyramid (the largest that keeps the template's
  smaller side >= ``min_coarse_px``), cheap because both images are 4^level times smaller.
* **Refine**: the best coarse candidate (without a prior: the best of ``relocalize_candidates``
  distinct coarse peaks, told apart one level finer) has heading then scale refined on the
  coarse level by halving steps (``h +- step``; after the first halving only the side the
  peak lies on) down to ``fine_step_deg`` / 1 %, each match in a tight box around its
  position; then one full-resolution match in a tight box gives the position. Candidates are compared by match score.
* Per fix, the prepared search crops (with the matcher's spectra) and the templates are kept,
  and a heading whose rotated footprint cannot fit the box is skipped before warping.
* Matchers that measure a similarity (``measures_similarity``) need no grid: one match at the
  prior heading (0 if unknown) gives heading and scale.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from mlauvv.framework.core.geometry import north_up_matrix, warp_north_up
from mlauvv.framework.evaluation.warping import (
    edge_map,
    frame_gsd,
    reference_edges,
    warp_frame,
)

if TYPE_CHECKING:
    from mlauvv.framework.core.types import Frame, ReferenceMap
    from mlauvv.framework.evaluation.localize import LocateParams
    from mlauvv.framework.evaluation.pipeline import Pipeline
    from mlauvv.plugins.matchers import MatchResult

HEADING_SIGMA_SCALE_DEG = 32.7
HEADING_SIGMA_POWER = 1.25
HEADING_SIGMA_FLOOR_DEG = 1.0
"""Searched heading 1-sigma = hypot(scale * PSR ** -power, floor) degrees; calibrated on
synthetic seeds 1-2 with ``bench/calibrate_fix_covariance.py``."""


RELOCALIZE_FINAL_PX = 100
"""Half-size of the full-resolution box of a whole-reference search's final match."""


@dataclass
class Candidate:
    heading: float
    scale: float
    level: int
    result: MatchResult
    col: float
    """Level-0 reference column of the principal point (NaN if the match is invalid)."""
    row: float
    cov_px: np.ndarray | None
    """Position covariance in level-0 reference pixels squared, if the matcher models it."""
    heading_sigma: float | None = None
    """1-sigma of ``heading`` if the matcher measured it (a similarity)."""

    def better_than(self, other: Candidate | None, similarity: bool) -> bool:
        if other is None or not other.result.valid:
            return self.result.valid or other is None
        if not self.result.valid:
            return False
        key = "confidence" if similarity else "score"
        return getattr(self.result, key) > getattr(other.result, key)


class SearchPlan:
    """What to search for one fix, and the search itself (see the module docstring)."""

    def __init__(self, pipeline, frame, reference, prior, heading, sigma_h, sigma_s, p) -> None:
        self.pipeline: Pipeline = pipeline
        self.frame: Frame = frame
        self.reference: ReferenceMap = reference
        self.prior = prior
        self.p: LocateParams = p
        self.heading_known = heading is not None
        self.heading0 = float(heading) if heading is not None else 0.0
        self.sigma_h = sigma_h
        self.sigma_s = sigma_s
        matcher = pipeline.matcher
        self.similarity = bool(getattr(matcher, "measures_similarity", False))
        self.uses_mask = bool(getattr(matcher, "uses_mask", False))
        self.headings, self.h_step = self._heading_grid()
        self.scales, self.s_step = self._scale_grid()
        self.single = prior is not None and len(self.headings) * len(self.scales) == 1
        self.failure: str | None = None
        self.evals = 0
        self.level = 0
        self._shrunk: dict[int, tuple[np.ndarray, float]] = {}
        # Per fix: the matcher's prepared crops per (level, box), which keep the search image's
        # spectra for every template matched in that box, and the templates per (heading,
        # scale, level), so that the footprint check's template is not built twice.
        self._crops: dict[tuple[int, tuple[int, int, int, int]], Any] = {}
        self._templates: dict[tuple[float, float, int], tuple] = {}

    @classmethod
    def make(cls, pipeline, frame, reference, prior, heading, sigma_h, sigma_s, p) -> SearchPlan:
        return cls(pipeline, frame, reference, prior, heading, sigma_h, sigma_s, p)

    # -- grids -----------------------------------------------------------------------------
    def _heading_grid(self) -> tuple[list[float], float]:
        if self.similarity:
            return [self.heading0], 0.0
        step = float(self.p.coarse_step_deg)
        reach = 180.0 if not self.heading_known else min(3.0 * self.sigma_h, 180.0)
        if reach <= 0:
            return [self.heading0], 0.0
        if reach >= 180.0:
            n = max(1, round(360.0 / step))
            step = 360.0 / n
            return [self.heading0 + k * step for k in range(n)], step
        step = min(step, reach)
        n = math.ceil(reach / step - 1e-9)
        return [self.heading0 + k * step for k in range(-n, n + 1)], step

    def _scale_grid(self) -> tuple[list[float], float]:
        if self.similarity or self.sigma_s <= 0:
            return [1.0], 0.0
        reach = 2.0 * math.log1p(self.sigma_s)
        step = min(float(self.p.scale_step), reach)
        n = min(math.ceil(reach / step - 1e-9), max(0, (self.p.max_scales - 1) // 2))
        return [math.exp(k * step) for k in range(-n, n + 1)], step

    # -- one candidate ---------------------------------------------------------------------
    def _search_image(self, level: int, box: tuple[int, int, int, int]) -> Any:
        x0, y0, x1, y1 = box
        edges = reference_edges(self.pipeline, self.reference, self.p.border_px, level)
        matcher = self.pipeline.matcher
        if not (hasattr(matcher, "prepare") and hasattr(matcher, "crop_prepared")):
            return edges[y0:y1, x0:x1]
        key = (level, box)
        crop = self._crops.get(key)
        if crop is None:
            prepared = self.pipeline.cached_edges(
                self.reference, lambda: matcher.prepare(edges), tag=("prepared", level)
            )
            crop = self._crops[key] = matcher.crop_prepared(prepared, box)
        return crop

    def evaluate_template(
        self, tmpl, valid, pp, search_image, box, *, level=0, heading=None, scale=1.0
    ) -> Candidate | None:
        """Match one template in ``box`` (of ``level``); None if it does not fit the box."""
        heading = self.heading0 if heading is None else heading
        x0, y0, x1, y1 = box
        th, tw = tmpl.shape
        room = self.p.min_shift_px - 1
        if x1 - x0 < tw + room or y1 - y0 < th + room:
            return None
        matcher = self.pipeline.matcher
        if self.uses_mask:
            b = self.p.border_px
            eroded = cv2.erode(valid.astype(np.uint8), np.ones((2 * b + 1, 2 * b + 1), np.uint8))
            mask: np.ndarray | None = np.asarray(eroded) > 0
        else:
            mask = valid if self.p.use_mask else None
        if search_image is None:
            search_image = self._search_image(level, box)
        if isinstance(search_image, np.ndarray):
            res = matcher.match(tmpl, search_image, mask=mask)
        else:
            res = matcher.match_prepared(tmpl, search_image, mask=mask)
        self.evals += 1
        px, py = pp
        cov, h_sigma = res.covariance, None
        if not res.valid:
            col = row = float("nan")
        elif self.similarity:
            a = np.asarray(res.extras["affine"])
            u, v = a @ np.array([px, py, 1.0])
            col, row = x0 + float(u), y0 + float(v)
            cov = matcher.point_covariance(res, px, py)
            heading = heading + float(res.extras["rotation_deg"])
            scale = scale * float(res.extras["scale"])
            h_sigma = float(res.extras["rotation_sigma_deg"])
        else:
            col = x0 + res.position[0] + px
            row = y0 + res.position[1] + py
        if level > 0:
            f = 2**level
            col, row = (col + 0.5) * f - 0.5, (row + 0.5) * f - 0.5
            cov = None if cov is None else cov * (f * f)
        return Candidate(heading, scale, level, res, col, row, cov, h_sigma)

    def evaluate(
        self, heading: float, scale: float, level: int, box, around=None, grow: int = 0
    ) -> Candidate | None:
        """One warp + match on ``level`` in ``box`` (that level's pixels); with ``around`` (a
        level-0 candidate) only in a tight box where its principal point may have moved to."""
        tw, th = self._template_size(heading, scale, level)
        room = self.p.min_shift_px - 1
        if box[2] - box[0] < tw + room or box[3] - box[1] < th + room:
            return None  # the rotated footprint does not fit: known without warping
        tmpl, valid, pp = self.template(heading, scale, level)
        if around is not None:
            box = self._tight_box(around, box, level, pp, tmpl.shape, grow)
        return self.evaluate_template(
            tmpl, valid, pp, None, box, level=level, heading=heading, scale=scale
        )

    def template(
        self, heading: float, scale: float, level: int
    ) -> tuple[np.ndarray, np.ndarray, tuple[float, float]]:
        """``(edge map, valid mask, principal point)`` of the frame warped at ``level`` (cached)."""
        key = (float(heading), float(scale), level)
        hit = self._templates.get(key)
        if hit is None:
            warped, valid, pp = self._warp(heading, scale, level)
            tmpl = edge_map(self.pipeline, warped, valid, self.p.border_px)
            hit = self._templates[key] = (tmpl, valid, pp)
        return hit

    def _shrunk_frame(self, level: int) -> tuple[np.ndarray, float]:
        """The gray frame shrunk (area average) for ``level``, and the factor it was shrunk by."""
        hit = self._shrunk.get(level)
        if hit is None:
            gray = self.frame.gray
            target = self.reference.gsd * 2**level
            k = min(1.0, frame_gsd(self.frame.record) * min(self.scales) / target)
            h, w = gray.shape
            size = (max(1, round(w * k)), max(1, round(h * k)))
            small = cv2.resize(gray, size, interpolation=cv2.INTER_AREA) if k < 1 else gray
            hit = self._shrunk[level] = (small, small.shape[1] / w)
        return hit

    def _template_size(self, heading: float, scale: float, level: int) -> tuple[int, int]:
        """``(width, height)`` of the template :meth:`template` would build (no warp)."""
        gsd = frame_gsd(self.frame.record) * scale
        if level == 0:
            h, w = self.frame.gray.shape
        else:
            small, k = self._shrunk_frame(level)
            (h, w), gsd = small.shape, gsd / k
        return north_up_matrix(w, h, heading, gsd, self.reference.gsd * 2**level)[1]

    def _warp(self, heading: float, scale: float, level: int):
        """:func:`warp_frame` at ``level``; coarse levels warp a frame shrunk once per level
        (area average) instead of blurring the full frame for every heading."""
        target = self.reference.gsd * 2**level
        if level == 0:
            return warp_frame(self.frame, target, heading, scale)
        gsd = frame_gsd(self.frame.record)
        small, k = self._shrunk_frame(level)
        g = gsd * scale / k
        warped, valid = warp_north_up(small, heading, g, target)
        m, _ = north_up_matrix(small.shape[1], small.shape[0], heading, g, target)
        cam = self.frame.camera
        px, py = m @ np.array([(cam.cx + 0.5) * k - 0.5, (cam.cy + 0.5) * k - 0.5, 1.0])
        return warped, valid, (float(px), float(py))

    def _tight_box(
        self, cand: Candidate, box, level: int, pp, shape, grow: int = 0
    ) -> tuple[int, int, int, int]:
        """The template's box at ``cand``'s position on ``level``, grown by the coarse level's
        uncertainty (two of its pixels) and the room to move."""
        f = 2**level
        col = (cand.col + 0.5) / f - 0.5 - pp[0]
        row = (cand.row + 0.5) / f - 0.5 - pp[1]
        m = math.ceil(2 * 2**self.level / f) + self.p.min_shift_px + 1 + grow
        x0, y0 = math.floor(col) - m, math.floor(row) - m
        x1, y1 = x0 + shape[1] + 2 * m + 1, y0 + shape[0] + 2 * m + 1
        bx0, by0, bx1, by1 = box
        return max(x0, bx0), max(y0, by0), min(x1, bx1), min(y1, by1)

    # -- the search ------------------------------------------------------------------------
    def _choose_level(self, tmpl_min_side: int) -> int:
        if self.similarity or (
            self.prior is not None and len(self.headings) * len(self.scales) == 1
        ):
            return 0
        level = 0
        while level < self.p.max_level and tmpl_min_side / 2 ** (level + 1) >= self.p.min_coarse_px:
            level += 1
        return level

    def run(self, box: tuple[int, int, int, int]) -> Candidate | None:
        """The best candidate over the grid in ``box`` (level-0 pixels), coarse to fine."""
        if self.similarity:
            return self.evaluate(self.heading0, 1.0, 0, box)
        cam = self.frame.camera
        side = min(cam.width, cam.height) * frame_gsd(self.frame.record) / self.reference.gsd
        # A level too coarse for the pipeline (no edges left at all) falls back to a finer one.
        for level in range(self._choose_level(int(side)), -1, -1):
            self.level = level
            f = 2**level
            lbox = (box[0] // f, box[1] // f, box[2] // f, box[3] // f) if level else box
            coarse = []
            for s in self.scales:
                for h in self.headings:
                    c = self.evaluate(h, s, level, lbox)
                    if c is not None:
                        coarse.append(c)
            valid = [c for c in coarse if c.result.valid]
            if valid:
                break
        if not coarse:
            self.failure = "no heading or scale of the search lets the frame fit the window"
            return None
        if not valid:
            return coarse[0]
        valid.sort(key=lambda c: c.result.score, reverse=True)
        k = self.p.relocalize_candidates if self.prior is None else 1
        seeds: list[Candidate] = []
        apart = 0.25 * side
        for c in valid:
            if all(math.hypot(c.col - s.col, c.row - s.row) > apart for s in seeds):
                seeds.append(c)
            if len(seeds) >= k:
                break
        best = seeds[0]
        if len(seeds) > 1:
            # Distinct coarse peaks are told apart one level finer, in tight boxes.
            lv = max(level - 1, 0)
            g = 2**lv
            fbox = (box[0] // g, box[1] // g, box[2] // g, box[3] // g) if lv else box
            top = -math.inf
            for c in seeds:
                e = self.evaluate(c.heading, c.scale, lv, fbox, around=c)
                if e is not None and e.result.valid and e.result.score > top:
                    best, top = c, e.result.score
        rl = max(level - self.p.refine_levels_finer, 0)
        g = 2**rl
        rbox = (box[0] // g, box[1] // g, box[2] // g, box[3] // g) if rl else box
        best = self._refine(best, rbox, rl)
        # The position at full resolution, at the refined heading and scale, over the whole
        # window (so that its PSR means what an unsearched fix's does); without a prior over
        # RELOCALIZE_FINAL_PX around the coarse position.
        if self.prior is None:
            final = self.evaluate(
                best.heading, best.scale, 0, box, around=best, grow=RELOCALIZE_FINAL_PX
            )
        else:
            final = self.evaluate(best.heading, best.scale, 0, box)
        return final if final is not None and final.result.valid else best

    def _refine(self, best: Candidate, lbox, level: int) -> Candidate:
        """Heading, then scale, by halving steps on the coarse level, in tight boxes.

        The heading's first halving tries both sides of the coarse best; it tells on which
        side the peak lies (the better neighbour's, or back towards where the best came from),
        and every later halving tries that side only: for a peak symmetric about its maximum
        the other side cannot win, so this finds what trying both does, at half the matches.
        """
        h, s = best.heading, best.scale

        def improve(values: list[tuple[float, float]]) -> list[float]:
            nonlocal best, h, s
            scores = []
            for hh, ss in values:
                c = self.evaluate(hh, ss, level, lbox, around=best)
                ok = c is not None and c.result.valid
                scores.append(c.result.score if ok else -math.inf)  # type: ignore[union-attr]
                if c is not None and c.better_than(best, False):
                    best, h, s = c, hh, ss
            return scores

        step = self.h_step / 2
        toward = 0.0  # the side of h where the peak lies; 0: not known, try both
        while self.h_step > 0 and step >= self.p.fine_step_deg:
            if toward == 0.0:
                h0 = h
                low, high = improve([(h - step, s), (h + step, s)])
                if h != h0:
                    toward = -1.0 if h > h0 else 1.0  # between the new best and the old one
                elif high != low:
                    toward = 1.0 if high > low else -1.0
            else:
                h0 = h
                improve([(h + toward * step, s)])
                if h != h0:
                    toward = -toward
            step /= 2
        step = self.s_step / 2
        while self.s_step > 0 and step >= 0.01:
            improve([(h, s * math.exp(-step)), (h, s * math.exp(step))])
            step /= 2
        return best

    def extras(self, cand: Candidate) -> dict[str, Any]:
        """``heading_deg``, ``heading_sigma_deg``, ``scale`` and search statistics."""
        searched = len(self.headings) > 1
        if cand.heading_sigma is not None and cand.result.valid:
            sigma, measured = cand.heading_sigma, True
        elif searched and cand.result.valid:
            conf = max(float(cand.result.confidence), 1e-3)
            spread = HEADING_SIGMA_SCALE_DEG * conf**-HEADING_SIGMA_POWER
            sigma, measured = min(math.hypot(spread, HEADING_SIGMA_FLOOR_DEG), 180.0), True
        else:
            sigma, measured = (self.sigma_h if self.heading_known else 180.0), False
        return {
            "heading_deg": float(cand.heading % 360.0),
            "heading_sigma_deg": float(sigma),
            "heading_measured": measured,
            "scale": float(cand.scale),
            "search_evals": self.evals,
            "search_level": self.level,
        }
