"""Image headers (PNG, JPEG, BMP, TIFF) and GeoTIFF tags: mutated files and generated tags."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from fuzz.conftest import outcome
from fuzz.strategies import mutated_bytes
from mlauvv.framework.core.georef import read_geotiff_reference
from mlauvv.framework.core.imageio import image_size, read_image


@pytest.fixture(autouse=True)
def small_limits(monkeypatch):
    # A mutated header may claim any size below the limit; a low (configurable) limit keeps
    # the campaign from decoding hundreds of megapixels of nothing.
    monkeypatch.setenv("MLAUVV_MAX_IMAGE_PIXELS", str(4_000_000))
    monkeypatch.setenv("MLAUVV_MAX_REFERENCE_PIXELS", str(4_000_000))


@pytest.fixture(scope="module")
def images() -> dict[str, bytes]:
    rng = np.random.default_rng(0)
    img = cv2.GaussianBlur(rng.integers(0, 256, (24, 32, 3), dtype=np.uint8), (0, 0), 2)
    out = {ext: cv2.imencode(ext, img)[1].tobytes() for ext in (".png", ".jpg", ".bmp", ".tif")}
    return out


@pytest.mark.parametrize("ext", [".png", ".jpg", ".bmp", ".tif"])
def test_mutated_image_files(images, tmp_path, ext, fuzz_settings):
    p = tmp_path / f"frame{ext}"

    @fuzz_settings
    @given(mutated_bytes(images[ext]))
    def run(data):
        p.write_bytes(data)
        outcome("image header", lambda: image_size(p))
        outcome("image", lambda: read_image(p, gray=True))

    run()


@pytest.mark.parametrize("ext", [".png", ".jpg"])
def test_headers_claiming_any_size(images, tmp_path, ext, fuzz_settings):
    import struct

    p = tmp_path / f"frame{ext}"
    good = images[ext]

    @fuzz_settings
    @given(st.integers(0, 2**32 - 1), st.integers(0, 2**32 - 1))
    def run(w, h):
        b = bytearray(good)
        if ext == ".png":
            b[16:24] = struct.pack(">II", w, h)
        else:
            i = b.find(b"\xff\xc0")
            if i < 0:
                return
            b[i + 5 : i + 9] = struct.pack(">HH", h & 0xFFFF, w & 0xFFFF)
        p.write_bytes(bytes(b))
        outcome("image header", lambda: image_size(p))
        outcome("image", lambda: read_image(p))

    run()


TAG_VALUES = st.lists(
    st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-(2**31), 2**31)),
    min_size=0,
    max_size=20,
)


def test_generated_geotiff_tags(tmp_path, fuzz_settings):
    import tifffile

    p = tmp_path / "ref.tif"
    shapes = st.sampled_from([(8, 12), (8, 12, 3), (8, 12, 4), (3, 8, 12), (8, 12, 2), (1, 1)])
    dtypes = st.sampled_from([np.uint8, np.uint16, np.float32, np.int16])

    @fuzz_settings
    @given(shapes, dtypes, st.dictionaries(st.sampled_from([33550, 33922, 34264, 34735, 338]),
                                           TAG_VALUES, max_size=4))  # fmt: skip
    def run(shape, dtype, tags):
        extratags = []
        for code, vals in tags.items():
            if code in (34735, 338):  # GeoKeyDirectory, ExtraSamples: unsigned shorts
                v = tuple(int(x) % 65536 for x in vals if np.isfinite(x)) or (0,)
                extratags.append((code, 3, len(v), v, False))
            elif vals:
                v = tuple(float(x) for x in vals)
                extratags.append((code, 12, len(v), v, False))
        try:
            tifffile.imwrite(p, np.zeros(shape, dtype), extratags=extratags)
        except Exception:  # tifffile refuses to write some combinations: not our reader's input
            return
        outcome("GeoTIFF", lambda: read_geotiff_reference(p))

    run()


def test_mutated_geotiffs(tmp_path, fuzz_settings):
    import tifffile

    good = tmp_path / "good.tif"
    tags = [(33550, 12, 3, (0.5, 0.5, 0.0), False), (33922, 12, 6, (0, 0, 0, 1e3, 2e3, 0), False)]
    tifffile.imwrite(good, np.arange(96, dtype=np.uint8).reshape(8, 12), extratags=tags)
    p = tmp_path / "ref.tif"

    @fuzz_settings
    @given(mutated_bytes(good.read_bytes()))
    def run(data):
        p.write_bytes(data)
        outcome("GeoTIFF", lambda: read_geotiff_reference(p))

    run()
