"""Reading images with errors that name the file, never a ``None`` from OpenCV."""

from __future__ import annotations

import struct
from pathlib import Path
from typing import cast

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


MAX_IMAGE_BYTES = 4 * 2**30
"""Largest image file read into memory (a sparse or mislabelled file is refused by size)."""


def read_image(
    path: str | Path, *, gray: bool = False, max_pixels: int | None = None
) -> np.ndarray:
    """Read an image file as uint8 ``(H, W, 3)`` BGR, or ``(H, W)`` when ``gray``.

    Raises :class:`ImageReadError` naming ``path`` if it is missing, empty, truncated, larger
    than ``max_pixels`` by its header (default ``MLAUVV_MAX_IMAGE_PIXELS``, see
    :mod:`~mlauvv.framework.core.validate`; checked before any pixel is decoded) or not an
    image OpenCV can decode. 16-bit images are scaled to 8 bits.
    """
    p = Path(path)
    if not p.is_file():
        raise ImageReadError(f"image file not found: {p}", path=p)
    check_header(p, max_pixels=max_pixels)
    data = np.fromfile(p, dtype=np.uint8)
    if data.size == 0:
        raise ImageReadError(f"image file is empty: {p}", path=p)
    flags = cv2.IMREAD_GRAYSCALE if gray else cv2.IMREAD_COLOR
    return _decode(p, data, flags)


def _decode(p: Path, data: np.ndarray, flags: int) -> np.ndarray:
    try:
        img = cv2.imdecode(data, flags | cv2.IMREAD_ANYDEPTH)
    except cv2.error as exc:
        raise ImageReadError(f"image file cannot be decoded: {p}: {exc.err}", path=p) from None
    if img is None:
        raise ImageReadError(f"image file is corrupt or not a supported image: {p}", path=p)
    if _looks_truncated(data):
        raise ImageReadError(f"image file is truncated: {p}", path=p)
    if img.dtype == np.uint16:
        img = np.right_shift(img, 8).astype(np.uint8)
    elif img.dtype != np.uint8:
        raise ImageReadError(f"image file has unsupported pixel type {img.dtype}: {p}", path=p)
    return img


def check_header(
    p: Path, *, max_pixels: int | None = None, what: str = "image"
) -> tuple[int, int] | None:
    """``(width, height)`` from the header (None: a format without a quick header), refused
    when the file or the image is larger than the limits."""
    from mlauvv.framework.core.validate import limit

    size = p.stat().st_size
    if size > MAX_IMAGE_BYTES:
        raise ImageReadError(
            f"{what} file {p} is {size / 2**30:.1f} GiB, more than the {MAX_IMAGE_BYTES / 2**30:g} "
            "GiB an image is read into memory", path=p,
        )  # fmt: skip
    wh = header_size(p)
    cap = limit("MLAUVV_MAX_IMAGE_PIXELS") if max_pixels is None else max_pixels
    if wh is not None:
        w, h = wh
        if w < 1 or h < 1:
            raise ImageReadError(f"{what} file {p}: header says {w}x{h} pixels", path=p)
        if w * h > cap:
            raise ImageReadError(
                f"{what} file {p} is {w}x{h} = {w * h / 1e6:.0f} megapixels by its header, more "
                f"than the limit of {cap / 1e6:.0f} (raise MLAUVV_MAX_IMAGE_PIXELS if it is real)",
                path=p,
            )
    return wh


def header_size(p: Path) -> tuple[int, int] | None:
    """``(width, height)`` of a PNG, JPEG, BMP or TIFF from its header; None if not one of them."""
    try:
        with p.open("rb") as fh:
            head = fh.read(32)
            if head[:8] == b"\x89PNG\r\n\x1a\n" and len(head) >= 24:
                w, h = struct.unpack(">II", head[16:24])
                return int(w), int(h)
            if head[:2] == b"\xff\xd8":
                return _jpeg_size(fh)
            if head[:2] == b"BM" and len(head) >= 26:
                w, h = struct.unpack("<ii", head[18:26])
                return abs(int(w)), abs(int(h))
    except OSError as exc:
        raise ImageReadError(f"cannot read image file {p}: {exc}", path=p) from exc
    if head[:4] in (b"II*\x00", b"MM\x00*", b"II+\x00", b"MM\x00+"):
        import tifffile

        try:
            with tifffile.TiffFile(p) as tif:
                page = cast("tifffile.TiffPage", tif.pages[0])  # the first is never a frame
                return int(page.imagewidth), int(page.imagelength)
        except Exception:  # a broken TIFF: the decoder says how, later
            return None
    return None


def read_image_reduced(
    path: str | Path, *, gray: bool = False, max_pixels: int
) -> tuple[np.ndarray, int]:
    """``(image, factor)``: the image, decoded at 1/``factor`` of its size when it has more
    than ``max_pixels`` (JPEG only: its decoder scales by 2, 4 or 8 without the full image in
    memory). Other formats that large are refused naming a way out."""
    p = Path(path)
    if not p.is_file():
        raise ImageReadError(f"image file not found: {p}", path=p)
    wh = check_header(p, max_pixels=2**62)
    if wh is None or wh[0] * wh[1] <= max_pixels:
        return read_image(p, gray=gray, max_pixels=max_pixels), 1
    w, h = wh
    factor = next((f for f in (2, 4, 8) if (w // f) * (h // f) <= max_pixels), None)
    with p.open("rb") as fh:
        is_jpeg = fh.read(2) == b"\xff\xd8"
    if not is_jpeg or factor is None:
        raise ImageReadError(
            f"image file {p} is {w}x{h} = {w * h / 1e6:.0f} megapixels, more than the limit of "
            f"{max_pixels / 1e6:.0f} (MLAUVV_MAX_REFERENCE_PIXELS); JPEGs are read downsampled "
            "up to 8x, GeoTIFFs at an overview level: convert it to one of those, or raise the "
            "limit",
            path=p,
        )
    flags = {
        2: (cv2.IMREAD_REDUCED_GRAYSCALE_2, cv2.IMREAD_REDUCED_COLOR_2),
        4: (cv2.IMREAD_REDUCED_GRAYSCALE_4, cv2.IMREAD_REDUCED_COLOR_4),
        8: (cv2.IMREAD_REDUCED_GRAYSCALE_8, cv2.IMREAD_REDUCED_COLOR_8),
    }[factor][0 if gray else 1]
    img = _decode(p, np.fromfile(p, dtype=np.uint8), flags)
    return img, factor


def _looks_truncated(data: np.ndarray) -> bool:
    # OpenCV decodes a truncated JPEG with a grey bottom and only a warning; the end-of-image
    # marker after the last scan tells (bytes after it are allowed). A PNG ends with IEND:
    # its chunks are walked, so trailing bytes after IEND are allowed too. Told by content,
    # not by suffix (a PNG named .jpg is still a PNG).
    raw = data.tobytes() if data.size < 2**31 else None
    if raw is None:
        return False
    if raw[:2] == b"\xff\xd8":
        sos = raw.rfind(b"\xff\xda")
        return raw.find(b"\xff\xd9", max(sos, 2)) < 0
    if raw[:8] == b"\x89PNG\r\n\x1a\n":
        pos = 8
        while pos + 8 <= len(raw):
            (length,) = struct.unpack(">I", raw[pos : pos + 4])
            if raw[pos + 4 : pos + 8] == b"IEND":
                return False
            pos += 12 + length
        return True
    return False


def image_size(path: str | Path) -> tuple[int, int]:
    """``(width, height)`` of an image as :func:`read_image` decodes it, from its header alone
    (fast), else by decoding.

    The EXIF orientation is honoured, read by Pillow without decoding: an image stored on its
    side (Orientation 5-8) is decoded upright by OpenCV, so its width and height swap. Raises
    :class:`ImageReadError` for a missing or unreadable file, or one larger than the image
    limits (see :func:`check_header`).
    """
    p = Path(path)
    if not p.is_file():
        raise ImageReadError(f"image file not found: {p}", path=p)
    wh = check_header(p)
    if wh is not None:
        # 274 is the EXIF Orientation tag; 5..8 are the transposed (quarter-turn) ones.
        return (wh[1], wh[0]) if _exif_orientation(p) in (5, 6, 7, 8) else wh
    img = read_image(p, gray=True)
    return img.shape[1], img.shape[0]


def _exif_orientation(p: Path) -> int | None:
    """The EXIF orientation in the header (JPEG/TIFF tags, a PNG eXIf chunk before the
    pixels), by Pillow without decoding; None when there is none or Pillow cannot tell."""
    import warnings

    from PIL import Image

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            im = Image.open(p)
        with im:
            if im.format == "PNG":  # getexif() would decode a PNG to find a late chunk
                raw = im.info.get("exif")
                if not raw:
                    return None
                exif = Image.Exif()
                exif.load(raw)
                return exif.get(274)
            return im.getexif().get(274)
    except (OSError, ValueError, SyntaxError, Image.DecompressionBombError):
        return None  # not an image Pillow reads: its decoder says what is wrong, later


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
