"""The 512-entry look-up table: compiler, CPU back end and LUT files.

Any trained 9-input binary-window network compiles to a table ``lut[code]`` in {0, 1} for the
512 window codes (code convention in :mod:`mlauvv.backends.binary`). On a CPU the whole edge
map is then a handful of whole-array operations plus one table look-up (:func:`apply_lut`).

LUT file format (``.mem``): optional ``//`` comment lines, then exactly 512 lines each ``0`` or
``1``, line ``i`` being the entry of code ``i``. Verilog's ``$readmemb`` reads the same file.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from mlauvv.backends.binary import N_PATTERNS, all_patterns, check_binary
from mlauvv.backends.mlp import EdgeMLP
from mlauvv.errors import InputError, ModelFileError


def compile_lut(net: EdgeMLP) -> np.ndarray:
    """Evaluate ``net`` on the 512 windows -> ``(512,)`` uint8 table in {0, 1}.

    Raises :class:`InputError` for a network that does not take the 9 binary window inputs.
    """
    net.require_binary_window()
    return net.classify(all_patterns())


def check_lut(lut: np.ndarray, *, source: str = "LUT") -> np.ndarray:
    """Refuse anything but 512 entries of 0/1; returns a contiguous uint8 copy."""
    arr = np.asarray(lut)
    if arr.shape != (N_PATTERNS,):
        raise InputError(f"{source}: a window LUT has {N_PATTERNS} entries, got shape {arr.shape}")
    if not np.isin(arr, (0, 1)).all():
        raise InputError(f"{source}: LUT entries must be 0 or 1")
    return np.ascontiguousarray(arr, dtype=np.uint8)


_ONES = np.uint64(0x0101010101010101)
_LOW2 = np.uint64(0x0303030303030303)


def _words(buf: np.ndarray, count: int, offset: int) -> np.ndarray:
    """``count`` uint64 words of ``buf`` starting at byte ``offset`` (a view, may be unaligned)."""
    return np.frombuffer(buf, np.uint64, count=count, offset=offset)


def apply_lut(binary: np.ndarray, lut: np.ndarray) -> np.ndarray:
    """Edge map by table look-up: ``(H, W)`` uint8 {0,1} -> ``(H, W)`` uint8 {0,1}.

    Equals ``np.take(lut, window_codes(binary))`` (the tests hold it to that), computed
    faster: every byte of the replicate-padded image holds one 0/1 pixel, so shifts and ors on
    uint64 words treat 8 pixels per operation without carries between bytes. Padded rows are
    ``S`` bytes, ``S`` the multiple of 8 from ``W + 2`` up, so the rows below are whole words
    away (aligned); only the right neighbours are read at byte offsets 1 and 2. Junk columns
    are dropped at the end. The 9-bit code is split into its top-left bit and an 8-bit rest so
    that ``cv2.LUT`` (256 entries) does the look-up on a table holding both halves of the 512
    entries (bit 0: top-left 0, bit 1: top-left 1); the top-left bit then picks one per byte.
    """
    b = check_binary(binary)
    table = lut
    if (
        not (isinstance(lut, np.ndarray) and lut.dtype == np.uint8 and lut.shape == (N_PATTERNS,))
        or lut.max() > 1
    ):  # the full check only when the cheap one fails
        table = check_lut(lut)
    h, w = b.shape
    s = (w + 2 + 7) // 8 * 8
    q = s // 8  # words per padded row
    m64, n64 = h * q, (h + 2) * q
    buf = np.empty(8 * n64 + 8, np.uint8)
    padded = buf[: (h + 2) * s].reshape(h + 2, s)
    cv2.copyMakeBorder(b, 1, 1, 1, s - w - 1, cv2.BORDER_REPLICATE, dst=padded)
    buf[(h + 2) * s :] = 0
    row3 = np.left_shift(_words(buf, n64, 0), np.uint64(2))  # left, centre, right: bits 2, 1, 0
    tmp = np.left_shift(_words(buf, n64, 1), np.uint64(1))
    row3 |= tmp
    row3 |= _words(buf, n64, 2)
    top, mid, bot = row3[:m64], row3[q : q + m64], row3[2 * q : 2 * q + m64]
    rest = np.bitwise_and(top, _LOW2)
    rest <<= np.uint64(6)
    scratch = tmp[:m64]
    np.left_shift(mid, np.uint64(3), out=scratch)
    rest |= scratch
    rest |= bot
    pick = np.right_shift(top, np.uint64(2))
    pick &= _ONES
    pick += _ONES  # per byte 1 + top-left bit: the bit of the pair entry to keep (1 or 2)
    pair = table[:256] | (table[256:] << 1)
    v = cv2.LUT(rest.view(np.uint8), pair).reshape(-1).view(np.uint64)
    v &= pick
    np.right_shift(v, np.uint64(1), out=scratch)  # a kept bit 1 moves to bit 0 ...
    v |= scratch
    v &= _ONES  # ... and bits shifted in from the next byte are dropped
    return np.ascontiguousarray(v.view(np.uint8).reshape(h, s)[:, :w])


def save_lut(lut: np.ndarray, path: str | Path, *, comment: str = "") -> Path:
    """Write a LUT as a ``$readmemb``-compatible ``.mem`` file (512 lines of 0/1)."""
    table = check_lut(lut)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    head = [f"// {line}" for line in comment.splitlines() if line.strip()]
    head.append("// mlauvv edge LUT: line i = edge bit of 3x3 window code i (top-left = MSB)")
    path.write_text("\n".join([*head, *map(str, table.tolist())]) + "\n", encoding="ascii")
    return path


def load_lut(path: str | Path) -> np.ndarray:
    """Read a ``.mem`` LUT file; a wrong length or a bad entry raises :class:`ModelFileError`."""
    path = Path(path)
    try:
        text = path.read_text(encoding="ascii")
    except (OSError, UnicodeDecodeError) as exc:
        raise ModelFileError(f"{path}: cannot read LUT file: {exc}", path=path) from exc
    entries: list[int] = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("//", 1)[0].strip()
        if not line:
            continue
        if line not in ("0", "1"):
            raise ModelFileError(
                f"{path}, line {lineno}: LUT entry {line!r} is not 0 or 1", path=path
            )
        entries.append(int(line))
    if len(entries) != N_PATTERNS:
        raise ModelFileError(
            f"{path}: a window LUT has {N_PATTERNS} entries, file has {len(entries)}", path=path
        )
    return np.asarray(entries, dtype=np.uint8)
