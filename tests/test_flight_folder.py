"""Flight folders: a flight written and read back is identical; every bad input is named."""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np
import pytest

from mlauvv.datasets import load_flight, write_flight_folder
from mlauvv.datasets.folder import PosesOutsideReferenceWarning, check_frames
from mlauvv.errors import DataError, GeoreferenceError, ImageReadError
from mlauvv.framework.core.types import CameraIntrinsics, Flight, FrameRecord, ReferenceMap

W, H = 48, 32


def tiny_flight(rng: np.random.Generator, *, n: int = 5, gray: bool = True) -> Flight:
    """A small flight over a 200x160 px reference at 0.5 m/px, with labels and headings."""
    cam = CameraIntrinsics(fx=400.0, fy=401.5, cx=23.5, cy=15.25, width=W, height=H)
    shape = (H, W) if gray else (H, W, 3)
    images = [rng.integers(0, 256, shape, dtype=np.uint8) for _ in range(n)]
    ref_img = rng.integers(0, 256, (160, 200), dtype=np.uint8)
    valid = np.ones((160, 200), bool)
    valid[:, :20] = False
    ref = ReferenceMap(
        ref_img, (0.5, 0.0, 0.0, -0.5, 500000.25, 4100079.75), "EPSG:32617", valid, "mem"
    )
    records = [
        FrameRecord(
            index=i,
            timestamp=0.1 + 0.5 * i,
            camera=cam,
            altitude=60.0 + 0.1 * i,
            heading=None if i == 2 else 10.0 * i + 0.125,
            position=None if i == 3 else (500030.0 + 7.3 * i, 4100040.0 - 1.1 * i),
            label=[None, "road", "smooth", "building", "crossroad"][i % 5],
            name=f"shot-{i}",
        )
        for i in range(n)
    ]
    return Flight(
        records,
        lambda r: images[r.index],
        ref,
        name="tiny",
        metadata={"seed": 7, "preset": "unit", "speeds": [3.0, 3.5]},
    )


def test_written_flight_reads_back_identically(tmp_path, rng):
    flight = tiny_flight(rng)
    manifest = write_flight_folder(flight, tmp_path / "f")
    assert manifest == tmp_path / "f" / "flight.toml"
    back = load_flight(tmp_path / "f")
    assert back.name == "tiny" and back.crs == "EPSG:32617" and len(back) == len(flight)
    for a, b in zip(flight, back, strict=True):
        assert np.array_equal(a.image, b.image) and b.image.dtype == np.uint8
        ra, rb = a.record, b.record
        for attr in ("index", "timestamp", "camera", "altitude", "heading", "position", "label"):
            assert getattr(ra, attr) == getattr(rb, attr), attr
        assert rb.name == ra.name
    ref, rb = flight.reference, back.reference
    assert rb.transform == ref.transform and rb.crs == ref.crs
    assert np.array_equal(rb.image, ref.image) and np.array_equal(rb.valid, ref.valid)
    assert back.metadata["seed"] == 7 and back.metadata["speeds"] == [3.0, 3.5]


def test_colour_frames_and_no_reference_round_trip(tmp_path, rng):
    flight = tiny_flight(rng, gray=False)
    flight = Flight(flight.records, flight._loader, None, name="colour")
    write_flight_folder(flight, tmp_path)
    back = load_flight(tmp_path)
    assert back.reference is None
    assert all(np.array_equal(a.image, b.image) for a, b in zip(flight, back, strict=True))
    assert back[0].image.shape == (H, W, 3)


def test_writing_over_a_flight_needs_overwrite_and_leaves_no_stale_frame(tmp_path, rng):
    write_flight_folder(tiny_flight(rng, n=5), tmp_path)
    with pytest.raises(DataError, match="already holds a flight"):
        write_flight_folder(tiny_flight(rng, n=3), tmp_path)
    write_flight_folder(tiny_flight(rng, n=3), tmp_path, overwrite=True)
    assert len(load_flight(tmp_path)) == 3


# --- bad input -------------------------------------------------------------------------------


@pytest.fixture
def folder(tmp_path, rng) -> Path:
    write_flight_folder(tiny_flight(rng), tmp_path / "f")
    return tmp_path / "f"


def edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text, f"{old!r} not in {path}"
    path.write_text(text.replace(old, new, 1))


def test_missing_folder_and_missing_manifest_are_named(tmp_path):
    with pytest.raises(DataError, match="flight folder not found"):
        load_flight(tmp_path / "nope")
    with pytest.raises(DataError, match=r"no flight manifest: .*flight\.toml does not exist"):
        load_flight(tmp_path)


def test_missing_frame_file_is_named(folder):
    (folder / "frames" / "000002.png").unlink()
    with pytest.raises(DataError, match=r"no pose for frame|000002"):
        load_flight(folder)
    edit(
        folder / "flight.toml",
        'glob = "frames/*.png"',
        'files = ["frames/000000.png", "frames/000002.png"]',
    )
    with pytest.raises(ImageReadError, match=r"frame file not found: .*000002\.png"):
        load_flight(folder)


def test_glob_matching_nothing_is_named(folder):
    edit(folder / "flight.toml", "frames/*.png", "frames/*.jpg")
    with pytest.raises(ImageReadError, match=r"glob 'frames/\*\.jpg' matches no file"):
        load_flight(folder)


def test_corrupt_frame_raises_image_read_error_naming_the_file_on_access(folder):
    bad = folder / "frames" / "000001.png"
    bad.write_bytes(bad.read_bytes()[:40])  # header survives, pixels do not
    flight = load_flight(folder)  # lazy: loading does not decode pixels
    _ = flight[0].image
    with pytest.raises(ImageReadError, match=re.escape(str(bad))):
        _ = flight[1].image
    bad.write_bytes(b"not an image at all")
    with pytest.raises(ImageReadError, match=re.escape(str(bad))):
        check_frames(load_flight(folder))


def test_frame_of_another_size_than_the_manifest_is_named(folder, rng):
    import cv2

    odd = folder / "frames" / "000003.png"
    cv2.imwrite(str(odd), rng.integers(0, 256, (H + 2, W), dtype=np.uint8))
    flight = load_flight(folder)
    msg = rf"frame 3 \(.*000003\.png\) is {W}x{H + 2} but the manifest says {W}x{H}"
    with pytest.raises(ImageReadError, match=msg):
        check_frames(flight)
    with pytest.raises(ImageReadError, match=msg):
        _ = flight[3].image


def test_non_monotonic_timestamps_name_the_rows(folder):
    edit(folder / "poses.csv", "frames/000002.png,1.1,", "frames/000002.png,0.3,")
    with pytest.raises(
        DataError,
        match=r"timestamps must increase.*line 3 \(shot-1\) t=0\.6 then line 4 \(shot-2\) t=0\.3",
    ):
        load_flight(folder)


@pytest.mark.parametrize(
    ("value", "column", "why"),
    [("nan", "easting", "not a finite"), ("abc", "northing", "not a number")],
)
def test_nan_or_non_numeric_position_names_row_and_column(folder, value, column, why):
    csv = folder / "poses.csv"
    lines = csv.read_text().splitlines()
    header = lines[0].split(",")
    cells = lines[2].split(",")
    cells[header.index(column)] = value
    lines[2] = ",".join(cells)
    csv.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError, match=rf"line 3, column '{column}': .*{why}"):
        load_flight(folder)


def test_reference_without_georeference_is_named(folder):
    (folder / "reference" / "reference.pgw").unlink()
    with pytest.raises(GeoreferenceError, match=r"reference\.png has no georeference"):
        load_flight(folder)


def test_poses_outside_the_reference_warn_with_the_count(folder):
    csv = folder / "poses.csv"
    csv.write_text(csv.read_text().replace("500037.3", "400037.3").replace("500044.6", "400044.6"))
    with pytest.warns(PosesOutsideReferenceWarning, match=r"2 of 4 poses fall outside"):
        flight = load_flight(folder)
    assert len(flight) == 5


def test_inside_poses_do_not_warn(folder):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_flight(folder)


def test_frames_and_poses_count_mismatch_is_named(folder):
    csv = folder / "poses.csv"
    lines = csv.read_text().splitlines()
    csv.write_text("\n".join(lines[:-1]) + "\n")
    with pytest.raises(
        DataError, match=r"5 frames but 4 poses .*no pose for frame\(s\) 000004\.png"
    ):
        load_flight(folder)
    csv.write_text("\n".join([*lines, lines[-1].replace("000004", "000009")]) + "\n")
    with pytest.raises(
        DataError, match=r"poses for unknown frame\(s\) frames/000009\.png \(line 7\)"
    ):
        load_flight(folder)


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("version = 1", "version = 2", r"unsupported version 2 \(this mlauvv reads version 1\)"),
        ('format = "mlauvv-flight"', 'format = "other"', "format must be 'mlauvv-flight'"),
        ("[poses]", "[poses]\ncvs = 'x.csv'", r"unknown key \[poses\] 'cvs'"),
        ('name = "tiny"', 'name = "tiny"\ncolour = 1', r"unknown key 'colour'"),
        ("width = 48", "width = '48'", r"\[frames\] width must be int"),
        ("fx = 400.0\n", "", r"\[camera\] missing fx"),
    ],
)
def test_bad_manifest_keys_and_versions_are_named(folder, old, new, message):
    edit(folder / "flight.toml", old, new)
    with pytest.raises(DataError, match=message):
        load_flight(folder)
