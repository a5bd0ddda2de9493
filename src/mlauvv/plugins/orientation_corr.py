"""The numerical core of the ``gradorient`` matcher: the doubled-angle orientation field, its
correlation by DFT, window energies and peak statistics (see :mod:`.robust_matchers`)."""

from __future__ import annotations

import math
from typing import Any

import cv2
import numpy as np

from mlauvv.plugins.matchers import MIN_SIDELOBE, PSR_CAP, _subpixel

_EPS = 1e-12


def orientation_field(
    image: np.ndarray, mask: np.ndarray | None, saturation: float
) -> tuple[np.ndarray, np.ndarray]:
    """Real and imaginary parts (float32 ``(H, W)`` each) of the doubled-angle gradient field.

    Pixels outside ``mask`` (and one pixel inside its border, where the Sobel kernel reads the
    fill) are zero.
    """
    g = image.astype(np.float32, copy=False)
    gx = cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3)
    # In place, the squares computed once: the same float32 operations in the same order as
    # (gx^2 - gy^2) / den and 2 gx gy / den, so the same bits, with fewer passes.
    gx2 = gx * gx
    gy2 = gy * gy
    den = gx2 + gy2
    drop = None
    if mask is not None:
        keep = cv2.erode(mask.astype(np.uint8), np.ones((3, 3), np.uint8)).view(bool)
        energy = float(den[keep].mean()) if keep.any() else 0.0
        drop = ~keep
    else:
        energy = float(cv2.mean(den)[0])
    den += np.float32(saturation * energy + _EPS)
    gx2 -= gy2
    re = np.divide(gx2, den, out=gx2)
    gx *= 2.0
    gx *= gy
    im = np.divide(gx, den, out=gx)
    if drop is not None:
        re[drop] = 0.0
        im[drop] = 0.0
    return re, im


_FAST_ODD_PARTS = (1, 3, 5, 9, 15, 25, 45)
"""Odd parts of the DFT lengths that OpenCV's real DFT handles fastest per sample (measured on
one core: 512, 576 and 640 take 0.14-0.15 ns per n^2 log2 n, where 540 = 4 * 135 takes 0.21
and odd lengths such as 625 twice that; ``cv2.getOptimalDFTSize`` picks any 5-smooth length)."""


def _dft_size(n: int) -> int:
    """The shortest length >= ``n`` that is even and has one of :data:`_FAST_ODD_PARTS`."""
    best = 1 << max(n - 1, 1).bit_length()
    for odd in _FAST_ODD_PARTS[1:]:
        size = 2 * odd
        while size < n:
            size *= 2
        best = min(best, size)
    return best


def _spectrum(a: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Forward real DFT (OpenCV's packed CCS layout) of ``a`` zero-padded to ``shape``."""
    h, w = a.shape
    padded = cv2.copyMakeBorder(a, 0, shape[0] - h, 0, shape[1] - w, cv2.BORDER_CONSTANT, value=0)
    return cv2.dft(padded)  # (nonzeroRows makes OpenCV's transform slower, not faster)


def _correlate(prepared: dict[str, Any], re_t: np.ndarray, im_t: np.ndarray) -> np.ndarray:
    """``TM_CCORR`` of the real plus that of the imaginary parts, ``(H - h + 1, W - w + 1)``.

    By DFT, with the two products summed before one inverse transform (5 real DFTs where two
    ``cv2.matchTemplate`` calls take 6 and re-tile the image); the search image's spectra are
    kept in ``prepared`` so that the many templates of a heading search pay for them once. A
    circular correlation of length >= H is exact over the valid positions (no wrap-around).
    """
    re_s, im_s = prepared["re"], prepared["im"]
    big_h, big_w = re_s.shape
    spectra = prepared.get("spectra")
    if spectra is None:
        shape = (_dft_size(big_h), _dft_size(big_w))
        spectra = prepared["spectra"] = (_spectrum(re_s, shape), _spectrum(im_s, shape))
    f_re, f_im = spectra
    shape = f_re.shape
    h, w = re_t.shape
    prod = cv2.mulSpectrums(f_re, _spectrum(re_t, shape), 0, conjB=True)
    prod += cv2.mulSpectrums(f_im, _spectrum(im_t, shape), 0, conjB=True)
    out_h, out_w = big_h - h + 1, big_w - w + 1
    flags = cv2.DFT_INVERSE | cv2.DFT_REAL_OUTPUT | cv2.DFT_SCALE
    return cv2.dft(prod, flags=flags)[:out_h, :out_w]


def _box_sums(ii: np.ndarray, h: int, w: int) -> np.ndarray:
    """Sums over every ``h x w`` window of the image whose integral image is ``ii``."""
    out = np.subtract(ii[h:, w:], ii[:-h, w:])
    out -= ii[h:, :-w]
    out += ii[:-h, :-w]
    return out


def _peak_stats(surface: np.ndarray, radius: int) -> dict[str, Any]:
    """:func:`mlauvv.plugins.matchers._peak_stats` of a surface with every position usable,
    from sums (float64) instead of a boolean-indexed copy of the sidelobe: same peak, PSR and
    margin, a few times faster on the large surfaces of a navigation window."""
    iy, ix = (int(v) for v in np.unravel_index(int(np.argmax(surface)), surface.shape))
    peak = float(surface[iy, ix])
    block = surface[max(iy - radius, 0) : iy + radius + 1, max(ix - radius, 0) : ix + radius + 1]
    n = surface.size - block.size
    if n >= MIN_SIDELOBE:
        total = cv2.sumElems(surface)[0] - cv2.sumElems(block)[0]
        squares = cv2.norm(surface, cv2.NORM_L2SQR) - cv2.norm(block, cv2.NORM_L2SQR)
        mean = total / n
        std = math.sqrt(max(squares / n - mean * mean, 0.0))
        psr = PSR_CAP if std <= 1e-12 else min(PSR_CAP, max(0.0, (peak - mean) / std))
        kept = block.copy()
        block[...] = -np.inf  # the sidelobe's maximum, peak neighbourhood masked for a moment
        margin = peak - float(surface.max())
        block[...] = kept
    else:
        psr, margin = 0.0, float("nan")
    x, y = _subpixel(surface, iy, ix)
    return {"x": x, "y": y, "peak": peak, "psr": psr, "margin": margin}
