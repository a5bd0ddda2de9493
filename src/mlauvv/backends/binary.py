"""Binarisation and 3x3 binary window codes shared by every neural-edge back end.

Conventions (the Verilog design follows them bit for bit):

* **Binarisation**: ``bit = gray > threshold`` (OpenCV's ``THRESH_BINARY`` rule). The threshold
  is Otsu's on the (already filtered) gray image unless a fixed one is given. A constant image
  binarises to a uniform image, hence has no edges.
* **Window code**: the 3x3 window around pixel ``(r, c)`` is read in row-major order
  ``k = 0..8`` (``k = 0`` top-left, ``k = 4`` centre, ``k = 8`` bottom-right) and packed as
  ``code = sum(bit_k << (8 - k))``: the top-left pixel is the most significant bit.
* **Borders**: replicate padding. A neighbour outside the image reads as the nearest border
  pixel (``np.pad(mode="edge")``), so a region touching the image border gets no artificial
  frame of edges (zero padding would outline every bright border region, which then matches
  nothing in the reference). A streaming design does it with a 2:1 multiplexer per window row
  and column, chosen by the row/column counters: rows first, then columns.
"""

from __future__ import annotations

import cv2
import numpy as np

from mlauvv.errors import ConfigError, InputError
from mlauvv.framework.core.types import as_gray

N_INPUTS = 9
N_PATTERNS = 512


def otsu_threshold(gray: np.ndarray) -> int:
    """Otsu's threshold of a ``(H, W)`` uint8 image, as an int in 0..255."""
    thr, _ = cv2.threshold(gray, 0, 1, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
    return int(thr)


def resolve_threshold(gray: np.ndarray, threshold: int | None) -> int:
    """The binarisation threshold for ``gray``: Otsu's when ``threshold`` is None."""
    if threshold is None:
        return otsu_threshold(gray)
    if isinstance(threshold, bool) or not isinstance(threshold, int | np.integer):
        raise ConfigError(f"binarisation threshold must be an int in 0..255, got {threshold!r}")
    if not 0 <= int(threshold) <= 255:
        raise ConfigError(f"binarisation threshold must be in 0..255, got {threshold}")
    return int(threshold)


def binarise(image: np.ndarray, threshold: int | None = None, *, name: str = "image") -> np.ndarray:
    """``(H, W)`` uint8 gray (or BGR) -> ``(H, W)`` uint8 in {0, 1}: ``gray > threshold``."""
    gray = as_gray(image, name=name)
    if threshold is None:  # Otsu's threshold and the binary image in one OpenCV pass
        _, binary = cv2.threshold(gray, 0, 1, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
        return binary
    return (gray > resolve_threshold(gray, threshold)).view(np.uint8)


def check_binary(binary: np.ndarray, *, name: str = "binary image") -> np.ndarray:
    """Refuse anything but a non-empty ``(H, W)`` uint8 array with values in {0, 1}."""
    if not isinstance(binary, np.ndarray) or binary.dtype != np.uint8 or binary.ndim != 2:
        raise InputError(
            f"{name}: expected a (H, W) uint8 array, got "
            f"{getattr(binary, 'dtype', type(binary).__name__)} {getattr(binary, 'shape', '')}"
        )
    if binary.size == 0:
        raise InputError(f"{name}: empty image of shape {binary.shape}")
    if binary.max() > 1:
        raise InputError(f"{name}: values must be 0 or 1, found {int(binary.max())}")
    return binary


def window_codes(binary: np.ndarray) -> np.ndarray:
    """9-bit window code of every pixel: ``(H, W)`` uint8 {0,1} -> ``(H, W)`` uint16 in 0..511.

    Separable packing: a 3-bit code per row triple (left, centre, right), then three of them
    stacked (top, middle, bottom) - eight whole-array operations, no per-pixel loop.
    """
    b = check_binary(binary)
    p = np.pad(b, 1, mode="edge").astype(np.uint16)  # replicate padding = hardware border rule
    h = (p[:, :-2] << 2) | (p[:, 1:-1] << 1) | p[:, 2:]
    return (h[:-2] << 6) | (h[1:-1] << 3) | h[2:]


def window_inputs(binary: np.ndarray) -> np.ndarray:
    """The 9 window bits of every pixel: ``(H, W)`` {0,1} -> ``(H, W, 9)`` uint8, row-major.

    Built from nine shifted slices, independently of :func:`window_codes`, so that the float
    MLP back end does not share the LUT's bit-packing code.
    """
    b = check_binary(binary)
    p = np.pad(b, 1, mode="edge")
    h, w = b.shape
    return np.stack([p[dr : dr + h, dc : dc + w] for dr in range(3) for dc in range(3)], axis=-1)


def all_patterns() -> np.ndarray:
    """The 512 windows as a ``(512, 9)`` uint8 {0,1} matrix; row ``i`` is the window of code ``i``."""
    codes = np.arange(N_PATTERNS, dtype=np.uint16)[:, None]
    shifts = np.arange(N_INPUTS - 1, -1, -1, dtype=np.uint16)[None, :]
    return ((codes >> shifts) & 1).astype(np.uint8)


def edge_label(patterns: np.ndarray) -> np.ndarray:
    """The training label of 3x3 binary windows: ``(n, 9)`` {0,1} -> ``(n,)`` uint8 {0,1}.

    Rule derived from the first paper (section 2.2, Figure 2: "edge and non-edge patterns" of
    the binarised image): a window is an **edge** when its centre pixel is foreground (1) and
    at least one of its four 4-connected neighbours (up, left, right, down) is background (0),
    i.e. the centre lies on the inner boundary of a region. Uniform windows, windows whose
    centre is background and interior windows (centre and its 4-neighbours all 1) are
    non-edge. This gives 1-pixel-thick, 8-connected contours; 240 of the 512 patterns are edges.
    """
    pat = np.asarray(patterns)
    if pat.ndim != 2 or pat.shape[1] != N_INPUTS:
        raise InputError(f"edge_label: expected (n, 9) windows, got shape {pat.shape}")
    centre = pat[:, 4] == 1
    four = pat[:, [1, 3, 5, 7]]
    return (centre & (four == 0).any(axis=1)).astype(np.uint8)
