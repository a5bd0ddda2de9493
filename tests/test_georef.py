"""Georeference: world files and GeoTIFF tags give the same pixel <-> metre transform."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mlauvv.errors import GeoreferenceError, ImageReadError
from mlauvv.framework.core.types import ReferenceMap

SENECA_WORLD = (0.4619529867, 0.0, 0.0, -0.4619529867, 305919.8099577557, 4545647.7067131838)


def _ref(transform=SENECA_WORLD) -> ReferenceMap:
    return ReferenceMap(image=np.zeros((100, 120), np.uint8), transform=transform)


def test_world_file_convention_is_pixel_centres():
    ref = _ref()
    e, n = ref.pixel_to_map(0, 0)
    assert (float(e), float(n)) == (SENECA_WORLD[4], SENECA_WORLD[5])
    e, n = ref.pixel_to_map(10, 20)
    assert float(e) == pytest.approx(SENECA_WORLD[4] + 10 * 0.4619529867)
    assert float(n) == pytest.approx(SENECA_WORLD[5] - 20 * 0.4619529867)
    assert ref.is_north_up and ref.gsd == pytest.approx(0.4619529867)


@given(
    col=st.floats(-1e4, 1e4),
    row=st.floats(-1e4, 1e4),
    rot=st.floats(-0.2, 0.2),
)
def test_pixel_to_map_round_trip_for_rotated_transforms(col, row, rot):
    a, e = 0.5 * np.cos(rot), -0.5 * np.cos(rot)
    b, d = 0.5 * np.sin(rot), 0.5 * np.sin(rot)
    ref = _ref((a, d, b, e, 5e5, 4.5e6))
    c2, r2 = ref.map_to_pixel(*ref.pixel_to_map(col, row))
    assert float(c2) == pytest.approx(col, abs=1e-6) and float(r2) == pytest.approx(row, abs=1e-6)


def test_seneca_world_file_round_trip_and_geotiff_agree(data_dir: Path):
    ref_dir = data_dir / "seneca" / "reference"
    jpg = ReferenceMap.from_file(ref_dir / "seneca_mosaic.jpg")
    tif = ReferenceMap.from_geotiff(ref_dir / "seneca_mosaic_utm17n.tif")
    assert jpg.crs == tif.crs == "EPSG:32617"
    assert jpg.shape == tif.shape == (1168, 1158)
    np.testing.assert_allclose(jpg.transform, tif.transform, rtol=0, atol=1e-6)
    cols = np.array([0.0, 578.5, 1157.0])
    rows = np.array([0.0, 584.0, 1167.0])
    e, n = jpg.pixel_to_map(cols, rows)
    c2, r2 = jpg.map_to_pixel(e, n)
    np.testing.assert_allclose(c2, cols, atol=1e-6)
    np.testing.assert_allclose(r2, rows, atol=1e-6)
    # The mosaic is about 535 x 540 m (its notes), with white no-data masked out.
    min_e, min_n, max_e, max_n = jpg.extent()
    assert max_n - min_n == pytest.approx(1168 * 0.46195, rel=1e-4)
    assert max_e - min_e == pytest.approx(1158 * 0.46195, rel=1e-4)
    assert 0.3 < jpg.valid.mean() < 0.8
    # A GPS fix of the flight falls inside the valid mosaic.
    assert jpg.contains(306201.413, 4545176.353)


def test_naip_geotiff_reads_its_utm_crs(data_dir: Path):
    ref = ReferenceMap.from_geotiff(data_dir / "naip" / "m_4709963_se_14_1_20100629.tif")
    assert ref.crs == "EPSG:26914" and ref.gsd == pytest.approx(5.0) and ref.shape == (723, 934)


def test_reference_without_georeference_is_refused(tmp_path: Path):
    img = tmp_path / "ortho.png"
    cv2.imwrite(str(img), np.zeros((8, 8), np.uint8))
    with pytest.raises(GeoreferenceError, match="ortho.png has no georeference"):
        ReferenceMap.from_file(img)


def test_geotiff_without_geotags_is_refused(tmp_path: Path):
    import tifffile

    p = tmp_path / "plain.tif"
    tifffile.imwrite(p, np.zeros((8, 8), np.uint8))
    with pytest.raises(GeoreferenceError, match="plain.tif has no georeference"):
        ReferenceMap.from_file(p)


def test_malformed_world_file_names_the_file(tmp_path: Path):
    img = tmp_path / "ortho.png"
    cv2.imwrite(str(img), np.zeros((8, 8), np.uint8))
    (tmp_path / "ortho.pgw").write_text("0.5\n0\n0\nabc\n100\n200\n")
    with pytest.raises(GeoreferenceError, match="ortho.pgw: not a number"):
        ReferenceMap.from_file(img)
    (tmp_path / "ortho.pgw").write_text("0.5\n0\n0\n")
    with pytest.raises(GeoreferenceError, match="expected 6 numbers"):
        ReferenceMap.from_file(img)
    (tmp_path / "ortho.pgw").write_text("0\n0\n0\n0\n100\n200\n")
    with pytest.raises(GeoreferenceError, match="singular"):
        ReferenceMap.from_file(img)


def test_missing_reference_image(tmp_path: Path):
    with pytest.raises(ImageReadError, match="not found.*nothere.jpg"):
        ReferenceMap.from_file(tmp_path / "nothere.jpg")
