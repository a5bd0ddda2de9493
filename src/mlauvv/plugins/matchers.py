"""Template matchers: where does a (frame edge) template lie inside a (reference edge) search image.

Role: ``match(template, search, *, mask=None) -> MatchResult``.

* ``template``: ``(h, w)`` uint8 or float32/float64, finite; ``search``: ``(H, W)`` of the same
  kinds with ``H >= h`` and ``W >= w``. Edge maps (uint8 in {0, 1}) are the usual input.
* ``mask``: optional ``(h, w)`` bool, True where the template holds data (a rotated frame's
  corners do not). ``ncc`` uses it through OpenCV's masked matching (about 4x slower);
  ``phase`` zeroes the template outside it.
* The result's ``position`` is ``(x, y)``: the sub-pixel column and row of the template's
  top-left pixel in the search image (so template pixel ``(u, v)`` lies at ``(x + u, y + v)``).

**Confidence** is the *peak-to-sidelobe ratio* (PSR) of the match surface:
``(peak - mean(sidelobe)) / std(sidelobe)``, where the sidelobe is the surface without a
``(2 r + 1)^2`` square around the peak (``r = exclude_radius``). It is 0 when the sidelobe is
too small to judge (fewer than ``MIN_SIDELOBE`` positions) and is capped at ``PSR_CAP``. The
margin of the peak over the best sidelobe value is reported in ``extras["margin"]``.

Undefined matches are *not* errors but invalid results with a reason: a constant template or a
search image whose every window is constant (normalised correlation divides by zero there).
Search windows that are constant are excluded from the NCC surface, because OpenCV returns
arbitrary values (0 or 1) for them.
"""

from __future__ import annotations

import math
import time
from typing import Any

import cv2
import numpy as np
import scipy.fft as sfft

from mlauvv.errors import ConfigError, InputError
from mlauvv.framework.core.base import Algorithm
from mlauvv.framework.core.hookspecs import hookimpl
from mlauvv.framework.core.roles import MatchResult  # re-exported: the role's result type

MIN_SIDELOBE = 8
"""Fewest sidelobe positions for which a PSR is computed."""

PSR_CAP = 1000.0
"""PSR is capped here: a perfectly flat sidelobe would make it infinite."""


def _check_image(arr: Any, who: str, what: str) -> np.ndarray:
    if not isinstance(arr, np.ndarray):
        raise InputError(f"{who}: {what} must be a numpy array, got {type(arr).__name__}")
    if arr.ndim != 2:
        raise InputError(f"{who}: {what} must be 2-D (H, W), got shape {arr.shape}")
    if arr.shape[0] < 1 or arr.shape[1] < 1:
        raise InputError(f"{who}: {what} is empty (shape {arr.shape})")
    if arr.dtype == np.uint8:
        return arr
    if arr.dtype in (np.float32, np.float64):
        if not np.all(np.isfinite(arr)):
            raise InputError(f"{who}: {what} holds NaN or infinite values")
        return arr.astype(np.float32, copy=False)
    raise InputError(f"{who}: {what} must be uint8 or float32/float64, got {arr.dtype}")


def _check_inputs(
    who: str, template: Any, search: Any, mask: Any
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    t = _check_image(template, who, "template")
    s = _check_image(search, who, "search image")
    if t.shape[0] > s.shape[0] or t.shape[1] > s.shape[1]:
        raise InputError(
            f"{who}: template {t.shape[1]}x{t.shape[0]} is larger than the search image "
            f"{s.shape[1]}x{s.shape[0]}"
        )
    if t.dtype != s.dtype:  # OpenCV wants one depth for both
        t, s = t.astype(np.float32), s.astype(np.float32)
    m = None
    if mask is not None:
        if not isinstance(mask, np.ndarray) or mask.shape != t.shape:
            got = getattr(mask, "shape", type(mask).__name__)
            raise InputError(f"{who}: mask must be an array of the template's shape, got {got}")
        m = mask.astype(bool)
        if m.all():
            m = None
        elif not m.any():
            raise InputError(f"{who}: mask selects no template pixel")
    return t, s, m


def _is_constant(a: np.ndarray, m: np.ndarray | None = None) -> bool:
    vals = a[m] if m is not None else a
    return bool(vals.max() == vals.min())


def _subpixel(surface: np.ndarray, iy: int, ix: int) -> tuple[float, float]:
    """Vertex of a parabola through the peak and its two neighbours, per axis (in pixels)."""

    def vertex(left: float, mid: float, right: float) -> float:
        den = left - 2.0 * mid + right
        if not (math.isfinite(den) and den < 0):  # not a strict maximum: no refinement
            return 0.0
        return float(np.clip(0.5 * (left - right) / den, -0.5, 0.5))

    h, w = surface.shape
    dx = vertex(*surface[iy, ix - 1 : ix + 2]) if 0 < ix < w - 1 else 0.0
    dy = vertex(*surface[iy - 1 : iy + 2, ix]) if 0 < iy < h - 1 else 0.0
    return ix + dx, iy + dy


def _peak_stats(surface: np.ndarray, usable: np.ndarray | None, radius: int) -> dict[str, Any]:
    """Peak location, value, PSR and margin of ``surface`` over its ``usable`` positions."""
    work = surface if usable is None else np.where(usable, surface, -np.inf)
    iy, ix = np.unravel_index(int(np.argmax(work)), work.shape)
    peak = float(work[iy, ix])
    side = np.ones(work.shape, bool) if usable is None else usable.copy()
    side[max(iy - radius, 0) : iy + radius + 1, max(ix - radius, 0) : ix + radius + 1] = False
    lobe = surface[side]
    if lobe.size >= MIN_SIDELOBE:
        mean, std = float(lobe.mean()), float(lobe.std())
        psr = PSR_CAP if std <= 1e-12 else min(PSR_CAP, max(0.0, (peak - mean) / std))
        margin = peak - float(lobe.max())
    else:
        psr, margin = 0.0, float("nan")
    x, y = _subpixel(work, int(iy), int(ix))
    return {"x": x, "y": y, "peak": peak, "psr": psr, "margin": margin}


class _SurfaceMatcher(Algorithm):
    """Shared part of the matchers: checks, timing, peak and PSR over a match surface."""

    def _surface(
        self, t: np.ndarray, s: np.ndarray, m: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray | None] | str:
        """``(surface, usable)`` of shape ``(H - h + 1, W - w + 1)``, or a reason it is undefined."""
        raise NotImplementedError

    def match(
        self, template: np.ndarray, search: np.ndarray, *, mask: np.ndarray | None = None
    ) -> MatchResult:
        """Best ``(x, y)`` of ``template`` in ``search``; see the module docstring."""
        t0 = time.perf_counter()
        who = f"matcher {self.name!r}"
        r = self.exclude_radius
        if not isinstance(r, int | np.integer) or r < 0:
            raise ConfigError(f"{who}: exclude_radius must be an integer >= 0, got {r!r}")
        t, s, m = _check_inputs(who, template, search, mask)
        if _is_constant(t, m):
            return MatchResult.invalid(
                "constant template (no edges/texture in the frame): correlation undefined",
                runtime_ms=(time.perf_counter() - t0) * 1e3,
            )
        out = self._surface(t, s, m)
        if isinstance(out, str):
            return MatchResult.invalid(out, runtime_ms=(time.perf_counter() - t0) * 1e3)
        surface, usable = out
        st = _peak_stats(surface, usable, int(r))
        return MatchResult(
            position=(st["x"], st["y"]),
            score=st["peak"],
            confidence=st["psr"],
            runtime_ms=(time.perf_counter() - t0) * 1e3,
            extras={"margin": st["margin"], "surface_shape": surface.shape},
        )


def _window_has_variance(s: np.ndarray, h: int, w: int) -> np.ndarray:
    """Bool ``(H - h + 1, W - w + 1)``: does the ``h x w`` search window at each offset vary?"""
    n = h * w

    def box(ii: np.ndarray) -> np.ndarray:
        return ii[h:, w:] - ii[:-h, w:] - ii[h:, :-w] + ii[:-h, :-w]

    if s.dtype == np.uint8 and int(s.max()) <= 1:
        # Binary edge maps (the usual case): a window is constant iff it is all 0 or all 1;
        # exact integer sums are also much faster than float sums of squares.
        total = box(cv2.integral(s, sdepth=cv2.CV_32S))
        return (total > 0) & (total < n)
    sums, sqsums = cv2.integral2(s, sdepth=cv2.CV_64F, sqdepth=cv2.CV_64F)
    total = box(sums)
    var_n = box(sqsums) - total * total / n  # n * variance
    scale = max(1.0, float(np.abs(s).max()) ** 2)
    return var_n > 1e-9 * n * scale


class NccMatcher(_SurfaceMatcher):
    """Normalised cross-correlation (``cv2.matchTemplate`` with ``TM_CCOEFF_NORMED``).

    ``exclude_radius``: half-size in pixels of the square around the peak left out of the
    sidelobe for the PSR.
    """

    def __init__(self, *, exclude_radius: int = 5) -> None:
        self.exclude_radius = exclude_radius

    def _surface(self, t, s, m):
        h, w = t.shape
        usable = _window_has_variance(s, h, w)
        if not usable.any():
            return (
                "constant search region (no edges/texture in the reference window): NCC undefined"
            )
        if m is None:
            surf = cv2.matchTemplate(s, t, cv2.TM_CCOEFF_NORMED)
        else:
            surf = cv2.matchTemplate(
                s.astype(np.float32), t.astype(np.float32), cv2.TM_CCOEFF_NORMED,
                mask=m.astype(np.uint8),
            )  # fmt: skip
            finite = np.isfinite(surf)
            usable &= finite
            surf = np.where(finite, surf, 0.0).astype(np.float32)
            if not usable.any():
                return "masked NCC undefined at every offset (constant data under the mask)"
        return surf, (None if usable.all() else usable)


class PhaseMatcher(_SurfaceMatcher):
    """Phase correlation: the whitened cross-power spectrum of template and search image.

    The template (mean removed, zero outside ``mask``) is zero-padded to the search size, so that
    offsets where the template lies wholly inside the search image are free of wrap-around.
    ``eps`` regularises the whitening relative to the largest spectral magnitude.
    """

    def __init__(self, *, exclude_radius: int = 5, eps: float = 1e-3) -> None:
        self.exclude_radius = exclude_radius
        self.eps = eps

    def _surface(self, t, s, m):
        if not (math.isfinite(self.eps) and self.eps >= 0):
            raise ConfigError(f"matcher 'phase': eps must be >= 0, got {self.eps!r}")
        if _is_constant(s):
            return "constant search region (no edges/texture in the reference window): phase correlation undefined"
        h, w = t.shape
        big_h, big_w = s.shape
        size = (sfft.next_fast_len(big_h, True), sfft.next_fast_len(big_w, True))
        tz = t.astype(np.float32) - np.float32(t[m].mean() if m is not None else t.mean())
        if m is not None:
            tz[~m] = 0.0
        # Real FFTs (half spectra, zero-padded by ``s=``), whitened in place: about half the
        # cost of OpenCV's full complex DFTs plus a separate magnitude pass.
        cross = sfft.rfft2(s.astype(np.float32) - np.float32(s.mean()), s=size, workers=1)
        cross *= np.conjugate(sfft.rfft2(tz, s=size, workers=1))
        mag = np.abs(cross)
        mag += np.float32(self.eps * float(mag.max()) + 1e-30)
        cross /= mag
        corr = sfft.irfft2(cross, s=size, workers=1)
        return corr[: big_h - h + 1, : big_w - w + 1].copy(), None


@hookimpl
def mlauvv_register(registrar) -> None:
    registrar.add("matchers", "ncc", NccMatcher, "normalised cross-correlation (TM_CCOEFF_NORMED)")
    registrar.add("matchers", "phase", PhaseMatcher, "phase correlation (whitened cross-power)")
