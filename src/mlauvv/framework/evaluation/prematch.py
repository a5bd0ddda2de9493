"""Context features: cues that need the frame record, the reference and the prior, not only pixels.

Image features (space ``features``: ``extract(gray) -> (d,)``) cannot tell whether a cheap
matcher will lock on *here*: that depends on the map under the prior. :class:`PrematchFeatures`
is the other kind, a *context* extractor with the contract

    ``extract_frame(frame, reference, prior, *, window_m) -> (d,) float64`` (always finite)

and ``feature_names``. It lives in the evaluation layer (it warps the frame like
:func:`~mlauvv.framework.evaluation.localize.locate`), is computed where the performance
mapping is (the frame, its prior and the search window are known there) and is concatenated
after the image features (``stats8+lock`` columns, then these). It is not registered in the
``features`` space on purpose: a plugin of that space must work from the image alone.

Features (names prefixed ``ctx_``):

* ``ctx_psr``: peak-to-sidelobe ratio of a coarse gray NCC of the north-up frame against the
  reference window around the prior, both downsampled by ``factor`` (default 8: a 400 px
  window becomes 50 px, one ``matchTemplate`` of a few thousand positions) -- a cheap pre-match;
  a clear peak means the cheap chain will probably lock on;
* ``ctx_peak``: the coarse correlation peak (-1..1);
* ``ctx_peak_ratio``: the second peak outside the main peak's neighbourhood over the peak
  (near 1: repetitive or ambiguous map);
* ``ctx_gsd_m``: the frame's GSD from its altitude prior (metres a pixel);
* ``ctx_footprint``: the north-up frame's footprint side over the search window's side (a
  footprint that fills the window leaves the match little room);
With ``cross_date=True`` two more (off by default: on the dev flights they did not improve the
choice, docs/selection-flights.md, and they add the cost of two more gradient fields):

* ``ctx_orient_corr``: correlation (-1..1) of the magnitude-weighted gradient-orientation
  histograms (8 bins over 0..180 degrees) of the coarse north-up frame and of the coarse
  window -- a cross-date hint: ground whose structure changed (new fields, other seasons)
  points its edges elsewhere than the map does, where an edge or gray matcher loses the lock;
* ``ctx_energy_ratio``: the frame's mean gradient magnitude over the window's (coarse, both)
  -- a frame much smoother than its map (haze, another season, blur) has little to lock on.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import cv2
import numpy as np

from mlauvv.errors import ConfigError
from mlauvv.framework.core.geometry import warp_north_up
from mlauvv.framework.core.types import Frame, ReferenceMap
from mlauvv.framework.evaluation.localize import DEFAULT_WINDOW_M, search_window
from mlauvv.framework.evaluation.warping import frame_priors

_NEUTRAL = (0.0, 0.0, 1.0, 0.0, 0.0)  # no usable pre-match: no peak, ambiguous, no structure


class PrematchFeatures:
    """Coarse pre-match confidence and footprint cues of a frame (see the module docstring)."""

    BASE_NAMES: ClassVar[list[str]] = [
        "ctx_psr",
        "ctx_peak",
        "ctx_peak_ratio",
        "ctx_gsd_m",
        "ctx_footprint",
    ]
    CROSS_DATE_NAMES: ClassVar[list[str]] = ["ctx_orient_corr", "ctx_energy_ratio"]

    def __init__(self, *, factor: int = 8, exclude: int = 2, cross_date: bool = False) -> None:
        self.factor = factor
        self.exclude = exclude
        self.cross_date = cross_date

    @property
    def feature_names(self) -> list[str]:
        return [*self.BASE_NAMES, *(self.CROSS_DATE_NAMES if self.cross_date else [])]

    def _check(self) -> None:
        if not (isinstance(self.factor, int) and self.factor >= 1):
            raise ConfigError(f"prematch factor must be an integer >= 1, got {self.factor!r}")
        if not (isinstance(self.exclude, int) and self.exclude >= 0):
            raise ConfigError(f"prematch exclude must be an integer >= 0, got {self.exclude!r}")
        if not isinstance(self.cross_date, bool):
            raise ConfigError(f"prematch cross_date must be True or False, got {self.cross_date!r}")

    def extract_frame(
        self,
        frame: Frame,
        reference: ReferenceMap,
        prior: Any,
        *,
        window_m: float = DEFAULT_WINDOW_M,
    ) -> np.ndarray:
        """``(5,)`` (or ``(7,)`` with ``cross_date``) float64 context features of ``frame`` at ``prior`` on ``reference``."""
        self._check()
        heading, gsd = frame_priors(frame.record)
        x0, y0, x1, y1, side = search_window(reference, prior, window_m)
        coarse = reference.gsd * self.factor
        # Area-downsample the frame close to the coarse GSD first, then warp: the warp's own
        # anti-alias blur at a large scale step would cost ~15 ms a frame; this costs ~0.2 ms.
        gray = frame.gray
        k = max(1, int(coarse / gsd))
        small = cv2.resize(gray, (max(2, gray.shape[1] // k), max(2, gray.shape[0] // k)),
                           interpolation=cv2.INTER_AREA)  # fmt: skip
        eff = gsd * gray.shape[1] / small.shape[1]
        tmpl, valid = warp_north_up(small, heading, eff, coarse)
        footprint = max(tmpl.shape) * self.factor / max(side, 1)
        if float(small.std()) < 1.0:  # under one gray level of structure: nothing to match
            cues = _NEUTRAL
        else:
            # The warp blends the border with the fill value: keep only the footprint's inside.
            valid = cv2.erode(valid.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
            cues = self._prematch(tmpl, valid, reference.gray[y0:y1, x0:x1])
        psr, peak, ratio, ocorr, eratio = cues
        out = [psr, peak, ratio, gsd, footprint, *((ocorr, eratio) if self.cross_date else ())]
        return np.array(out, dtype=np.float64)

    def _prematch(
        self, tmpl: np.ndarray, valid: np.ndarray, window: np.ndarray
    ) -> tuple[float, float, float, float, float]:
        f = self.factor
        win = cv2.resize(window, (max(1, window.shape[1] // f), max(1, window.shape[0] // f)),
                         interpolation=cv2.INTER_AREA)  # fmt: skip
        th, tw = tmpl.shape
        if th < 2 or tw < 2 or win.shape[0] < th + 2 or win.shape[1] < tw + 2:
            return _NEUTRAL  # footprint (nearly) as large as the window: nothing to slide
        t = tmpl.astype(np.float32)
        if not valid.any() or float(t[valid].std()) < 1e-6 or float(win.std()) < 1e-6:
            return _NEUTRAL
        # Pixels outside the warped footprint get the footprint's mean so they add no structure.
        t[~valid] = float(t[valid].mean())
        res = np.nan_to_num(cv2.matchTemplate(win.astype(np.float32), t, cv2.TM_CCOEFF_NORMED))
        _, peak, _, (px, py) = cv2.minMaxLoc(res)
        e = self.exclude
        mask = np.ones(res.shape, dtype=bool)
        mask[max(0, py - e) : py + e + 1, max(0, px - e) : px + e + 1] = False
        side = res[mask]
        if side.size < 2:
            return _NEUTRAL
        sd = float(side.std())
        psr = (peak - float(side.mean())) / sd if sd > 1e-9 else 0.0
        second = float(side.max())
        ratio = second / peak if peak > 1e-6 else 1.0
        ocorr = eratio = 0.0
        if self.cross_date:
            h_t, e_t = _orientation_histogram(t, valid)
            h_w, e_w = _orientation_histogram(win.astype(np.float32), None)
            ocorr = _correlation(h_t, h_w)
            eratio = float(min(e_t / e_w, 100.0)) if e_w > 1e-9 else 0.0
        return (
            float(min(max(psr, 0.0), 100.0)),
            float(peak),
            float(min(max(ratio, -1.0), 1.0)) if math.isfinite(ratio) else 1.0,
            ocorr,
            eratio,
        )


def _orientation_histogram(img: np.ndarray, mask: np.ndarray | None) -> tuple[np.ndarray, float]:
    """8-bin magnitude-weighted orientation histogram (mod 180 deg) and the mean magnitude."""
    gx = cv2.Sobel(img, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(img, cv2.CV_32F, 0, 1, ksize=3)
    mag, ang = cv2.cartToPolar(gx, gy, angleInDegrees=True)
    if mask is not None:
        # Sobel at the footprint's edge sees the fill: drop one more pixel ring.
        inside = cv2.erode(mask.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        mag, ang = mag[inside], ang[inside]
    mag, ang = mag.ravel(), ang.ravel()
    if mag.size == 0:
        return np.zeros(8), 0.0
    bins = (ang * (8 / 180.0)).astype(np.int64) & 7
    return np.bincount(bins, weights=mag, minlength=8)[:8], float(mag.mean())


def _correlation(a: np.ndarray, b: np.ndarray) -> float:
    """Pearson correlation of two histograms; 0 when either is flat (no preferred direction)."""
    a, b = a - a.mean(), b - b.mean()
    den = float(np.sqrt((a @ a) * (b @ b)))
    return float(np.clip((a @ b) / den, -1.0, 1.0)) if den > 1e-12 else 0.0
