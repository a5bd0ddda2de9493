"""Image reading: a missing, empty, corrupt or truncated file is named, never a None."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from mlauvv.errors import ImageReadError
from mlauvv.framework.core.imageio import image_size, read_image


@pytest.fixture
def jpeg(tmp_path: Path) -> Path:
    img = (np.random.default_rng(0).random((60, 80, 3)) * 255).astype(np.uint8)
    p = tmp_path / "frame.jpg"
    cv2.imwrite(str(p), img)
    return p


def test_reads_colour_and_gray(jpeg):
    assert read_image(jpeg).shape == (60, 80, 3)
    assert read_image(jpeg, gray=True).shape == (60, 80)


def test_header_size_without_decoding(jpeg, tmp_path):
    assert image_size(jpeg) == (80, 60)
    png = tmp_path / "f.png"
    cv2.imwrite(str(png), np.zeros((7, 9), np.uint8))
    assert image_size(png) == (9, 7)


@pytest.mark.parametrize("suffix", [".jpg", ".png", ".webp", ".tif"])
@pytest.mark.parametrize("orientation", [1, 3, 6, 8])
def test_header_size_honours_the_exif_orientation_as_decoding_does(tmp_path, orientation, suffix):
    from PIL import Image

    p = tmp_path / f"rot{orientation}{suffix}"
    exif = Image.Exif()
    exif[274] = orientation  # Orientation: 6 and 8 are stored on their side
    pixels = (np.random.default_rng(1).random((60, 80, 3)) * 255).astype(np.uint8)
    Image.fromarray(pixels).save(p, exif=exif)
    h, w = read_image(p).shape[:2]
    assert image_size(p) == (w, h)
    assert (w, h) == ((60, 80) if orientation in (6, 8) else (80, 60))


def test_a_truncated_png_still_has_its_header_size(tmp_path):
    p = tmp_path / "cut.png"
    noise = (np.random.default_rng(2).random((70, 90)) * 255).astype(np.uint8)
    cv2.imwrite(str(p), noise)
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])  # the header survives, pixels do not
    assert image_size(p) == (90, 70)


def test_a_tiff_size_from_its_header(tmp_path):
    p = tmp_path / "f.tif"
    cv2.imwrite(str(p), np.zeros((11, 13), np.uint8))
    assert image_size(p) == (13, 11)


def test_missing_file(tmp_path):
    with pytest.raises(ImageReadError, match="not found.*nope.png"):
        read_image(tmp_path / "nope.png")


def test_empty_and_corrupt_files(tmp_path):
    empty = tmp_path / "empty.jpg"
    empty.write_bytes(b"")
    with pytest.raises(ImageReadError, match="empty.*empty.jpg"):
        read_image(empty)
    junk = tmp_path / "junk.png"
    junk.write_bytes(b"this is not an image at all")
    with pytest.raises(ImageReadError, match="corrupt.*junk.png"):
        read_image(junk)


def test_truncated_jpeg(jpeg):
    data = jpeg.read_bytes()
    jpeg.write_bytes(data[: len(data) // 2])
    with pytest.raises(ImageReadError, match="(truncated|corrupt).*frame.jpg"):
        read_image(jpeg)
