"""Reading images with errors that name the file, never a ``None`` from OpenCV."""

from __future__ import annotations

import struct
from pathlib import Path

import cv2
import numpy as np

from mlauvv.errors import ImageReadError, InputError

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".tif", ".tiff", ".bmp", ".pgm", ".ppm")


def as_gray(image: np.ndarray, *, name: str = "image") -> np.ndarray:
    """Return a ``(H, W)`` uint8 gray view/copy of a gray or BGR uint8 image.

    Raises :class:`InputError` naming ``name`` for any other dtype or shape.
    """
    if not isinstance(image, np.ndarray):
        raise InputError(f"{name}: expected a numpy array, got {type(image).__name__}")
    if image.dtype != np.uint8:
        raise InputError(f"{name}: expected dtype uint8, got {image.dtype}")
    if image.ndim == 2:
        out = image
    elif image.ndim == 3 and image.shape[2] == 3:
        out = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    elif image.ndim == 3 and image.shape[2] == 1:
        out = image[:, :, 0]
    else:
        raise InputError(f"{name}: expected shape (H, W) or (H, W, 3), got {image.shape}")
    if out.shape[0] < 1 or out.shape[1] < 1:
        raise InputError(f"{name}: empty image of shape {image.shape}")
    return out


def read_image(path: str | Path, *, gray: bool = False) -> np.ndarray:
    """Read an image file as uint8 ``(H, W, 3)`` BGR, or ``(H, W)`` when ``gray``.

    Raises :class:`ImageReadError` naming ``path`` if it is missing, empty, truncated or not an
    image OpenCV can decode. 16-bit images are scaled to 8 bits.
    """
    p = Path(path)
    if not p.is_file():
        raise ImageReadError(f"image file not found: {p}", path=p)
    data = np.fromfile(p, dtype=np.uint8)
    if data.size == 0:
        raise ImageReadError(f"image file is empty: {p}", path=p)
    flags = cv2.IMREAD_GRAYSCALE if gray else cv2.IMREAD_COLOR
    img = cv2.imdecode(data, flags | cv2.IMREAD_ANYDEPTH)
    if img is None:
        raise ImageReadError(f"image file is corrupt or not a supported image: {p}", path=p)
    if _looks_truncated(p, data):
        raise ImageReadError(f"image file is truncated: {p}", path=p)
    if img.dtype == np.uint16:
        img = np.right_shift(img, 8).astype(np.uint8)
    elif img.dtype != np.uint8:
        raise ImageReadError(f"image file has unsupported pixel type {img.dtype}: {p}", path=p)
    return img


def _looks_truncated(path: Path, data: np.ndarray) -> bool:
    # OpenCV decodes a truncated JPEG with a grey bottom and only a warning; the end-of-image
    # marker tells. PNG ends with an IEND chunk.
    suffix = path.suffix.lower()
    tail = data[-16:].tobytes()
    if suffix in (".jpg", ".jpeg"):
        return b"\xff\xd9" not in tail
    if suffix == ".png":
        return b"IEND" not in tail
    return False


def image_size(path: str | Path) -> tuple[int, int]:
    """``(width, height)`` of a JPEG or PNG from its header alone (fast), else by decoding.

    Raises :class:`ImageReadError` for a missing or unreadable file.
    """
    p = Path(path)
    if not p.is_file():
        raise ImageReadError(f"image file not found: {p}", path=p)
    try:
        with p.open("rb") as fh:
            head = fh.read(32)
            if head[:8] == b"\x89PNG\r\n\x1a\n":
                w, h = struct.unpack(">II", head[16:24])
                return int(w), int(h)
            if head[:2] == b"\xff\xd8":
                size = _jpeg_size(fh)
                if size is not None:
                    return size
    except OSError as exc:
        raise ImageReadError(f"cannot read image file {p}: {exc}", path=p) from exc
    img = read_image(p, gray=True)
    return img.shape[1], img.shape[0]


def _jpeg_size(fh) -> tuple[int, int] | None:
    fh.seek(2)
    while True:
        b = fh.read(1)
        while b and b != b"\xff":
            b = fh.read(1)
        while b == b"\xff":
            b = fh.read(1)
        if not b:
            return None
        marker = b[0]
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:
            continue
        seg = fh.read(2)
        if len(seg) < 2:
            return None
        (length,) = struct.unpack(">H", seg)
        if marker in (0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF):
            body = fh.read(5)
            if len(body) < 5:
                return None
            h, w = struct.unpack(">HH", body[1:5])
            return int(w), int(h)
        fh.seek(length - 2, 1)
