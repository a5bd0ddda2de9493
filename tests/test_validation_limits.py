"""One validation layer (manifest, poses, model files), limits before allocation and time
units (issue #14, items 3, 4 and 5): each crafted input of the issue is one clear error."""

from __future__ import annotations

import json
import socket
import struct
import threading
import time
import zlib
from datetime import UTC, datetime
from pathlib import Path

import cv2
import numpy as np
import pytest

from mlauvv.cli import main
from mlauvv.datasets import load_flight, write_flight_folder
from mlauvv.datasets.poses import read_poses_csv
from mlauvv.errors import DataError, ImageReadError, ModelFileError
from mlauvv.framework.core import times
from mlauvv.framework.core.georef import ReducedReferenceWarning, read_reference
from mlauvv.framework.core.imageio import image_size, read_image
from mlauvv.selectors.persistence import load_model
from test_flight_folder import tiny_flight


@pytest.fixture
def folder(tmp_path, rng) -> Path:
    write_flight_folder(tiny_flight(rng), tmp_path / "f")
    return tmp_path / "f"


def edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new))


# ------------------------------------------------------------------ manifests


@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        ("fx = 400.0", "fx = 1e308", r"\[camera\] fx = 1e\+308 is not plausible"),
        ("fx = 400.0", "fx = 100000000.0", r"\[camera\] fx = 100000000.0 is not plausible"),
        ("width = 48", "width = 10000000", r".*more than 100000 pixels a side"),
    ],
)
def test_implausible_camera_values_are_refused_naming_the_key(folder, old, new, match):
    edit(folder / "flight.toml", old, new)
    with pytest.raises(DataError, match=r"manifest .*flight\.toml: " + match):
        load_flight(folder)


def test_deeply_nested_manifest_is_refused_before_parsing(folder):
    m = folder / "flight.toml"
    m.write_text(m.read_text() + "\n[metadata]\ndeep = " + "[" * 5000 + "]" * 5000 + "\n")
    with pytest.raises(DataError, match=r"flight\.toml: nested 5000 deep, more than the limit"):
        load_flight(folder)


def test_an_altitude_of_60_km_is_refused_naming_line_and_column(folder):
    p = folder / "poses.csv"
    lines = p.read_text().splitlines()
    header = lines[0].split(",")
    cells = lines[2].split(",")
    cells[header.index("altitude")] = "60000"
    lines[2] = ",".join(cells)
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError, match=r"poses CSV poses\.csv line 3, column 'altitude': 60000 m"):
        load_flight(folder)


def test_a_frame_footprint_out_of_proportion_with_the_reference_is_refused(folder):
    edit(folder / "flight.toml", "fx = 400.0", "fx = 0.01")
    edit(folder / "flight.toml", "fy = 401.5", "fy = 0.01")
    with pytest.raises(DataError, match=r"frame shot-0 at 60 m with fx 0.01 px covers \d+ ref"):
        load_flight(folder)


def test_particles_beyond_memory_are_a_usage_error(capsys):
    assert main(["fly", "synthetic:1:small:3", "--particles", "1000000000000"]) == 2
    assert "--particles is 1000000000000; expected an integer in [1, " in capsys.readouterr().err


# ------------------------------------------------------------------ times


def write_poses(folder: Path, values: list[str]) -> None:
    p = folder / "poses.csv"
    lines = p.read_text().splitlines()
    header = lines[0].split(",")
    i = header.index("time")
    out = [lines[0]]
    for line, v in zip(lines[1:], values, strict=True):
        cells = line.split(",")
        cells[i] = v
        out.append(",".join(cells))
    p.write_text("\n".join(out) + "\n")


@pytest.mark.parametrize(
    ("scale", "unit"), [(1.0, "s"), (1e3, "ms"), (1e6, "us"), (1e9, "ns")], ids=str
)
def test_epoch_times_in_any_unit_read_as_seconds_and_log(folder, tmp_path, scale, unit):
    t0 = 1_718_000_000.0
    write_poses(folder, [f"{(t0 + 0.5 * i) * scale:.0f}" if scale > 1 else repr(t0 + 0.5 * i)
                         for i in range(5)])  # fmt: skip
    fl = load_flight(folder)
    np.testing.assert_allclose(fl.timestamps(), t0 + 0.5 * np.arange(5), atol=1e-6)
    assert times.numeric_unit([t0 * scale], where="x")[1] == unit


def test_iso_times_with_and_without_zones_and_a_mix_refused(folder):
    zoned = [f"2024-06-10T09:30:0{i}+02:00" for i in range(5)]
    write_poses(folder, zoned)
    t = load_flight(folder).timestamps()
    assert t[0] == datetime(2024, 6, 10, 7, 30, tzinfo=UTC).timestamp()
    write_poses(folder, [f"2024-06-10T09:30:0{i}" for i in range(5)])
    assert load_flight(folder).timestamps()[1] - t[0] == pytest.approx(2 * 3600 + 1)
    write_poses(folder, [*zoned[:2], "2024-06-10T09:30:02", *zoned[3:]])
    with pytest.raises(DataError, match=r"mix those with a time zone and those without .*line 4"):
        load_flight(folder)
    write_poses(folder, ["0", "1", "2024-06-10T09:30:02", "3", "4"])
    with pytest.raises(DataError, match="times mix plain numbers and ISO 8601 dates"):
        load_flight(folder)
    write_poses(folder, ["0", "1", "noon", "3", "4"])
    with pytest.raises(DataError, match=r"line 4: 'noon' is neither a number nor ISO 8601"):
        read_poses_csv(folder / "poses.csv")


def test_times_past_what_a_run_log_holds_are_refused(folder):
    write_poses(folder, [repr(1e20 + i) for i in range(5)])
    with pytest.raises(DataError, match="too large for seconds, ms, us or ns"):
        load_flight(folder)
    write_poses(folder, [repr(-5.0 + i) for i in range(5)])
    with pytest.raises(DataError, match="outside what a run log holds"):
        load_flight(folder)


# ------------------------------------------------------------------ images


def png_header(w: int, h: int) -> bytes:
    ihdr = struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0)
    chunk = b"IHDR" + ihdr
    return (
        b"\x89PNG\r\n\x1a\n" + struct.pack(">I", 13) + chunk + struct.pack(">I", zlib.crc32(chunk))
    )


def test_a_png_header_claiming_100k_squared_is_refused_before_decoding(tmp_path):
    p = tmp_path / "huge.png"
    p.write_bytes(png_header(100_000, 100_000) + b"\x00" * 64)
    with pytest.raises(ImageReadError, match=r"huge\.png is 100000x100000 = 10000 megapixels"):
        image_size(p)
    with pytest.raises(ImageReadError, match="MLAUVV_MAX_IMAGE_PIXELS"):
        read_image(p)


def test_a_huge_sparse_file_named_as_a_frame_is_refused_by_size(tmp_path):
    p = tmp_path / "frame.png"
    with open(p, "wb") as fh:
        fh.write(png_header(64, 64))
        fh.truncate(5 * 2**30)  # sparse: no disk used
    with pytest.raises(ImageReadError, match=r"frame\.png is 5\.0 GiB"):
        read_image(p)


def test_valid_images_with_trailing_bytes_or_another_suffix_are_read(tmp_path, rng):
    img = rng.integers(0, 256, (20, 30), dtype=np.uint8)
    png = cv2.imencode(".png", img)[1]
    jpg = cv2.imencode(".jpg", img)[1]
    for name, data in (
        ("a.png", png.tobytes() + b"trailing bytes" * 5),
        ("b.jpg", jpg.tobytes() + b"\x00" * 40),
        ("c.jpg", png.tobytes()),
    ):
        (tmp_path / name).write_bytes(data)
        assert read_image(tmp_path / name, gray=True).shape == (20, 30)
    (tmp_path / "cut.png").write_bytes(png.tobytes()[:-12])  # IEND gone, pixels intact
    with pytest.raises(ImageReadError, match="truncated|corrupt"):
        read_image(tmp_path / "cut.png")


def test_a_reference_over_the_limit_is_read_downsampled_with_its_georeference(
    tmp_path, rng, monkeypatch
):
    img = cv2.GaussianBlur(rng.integers(0, 256, (400, 600, 3), dtype=np.uint8), (0, 0), 3)
    cv2.imwrite(str(tmp_path / "ortho.jpg"), img)
    (tmp_path / "ortho.jgw").write_text("0.5\n0\n0\n-0.5\n1000.25\n2000.75\n")
    full = read_reference(tmp_path / "ortho.jpg", crs="EPSG:32617")
    monkeypatch.setenv("MLAUVV_MAX_REFERENCE_PIXELS", str(300 * 200))
    with pytest.warns(ReducedReferenceWarning, match="read at 1/2"):
        small = read_reference(tmp_path / "ortho.jpg", crs="EPSG:32617")
    assert small.image.shape == (200, 300, 3)
    # The same ground point at both resolutions: reduced pixel (i, j) covers full 2i..2i+1.
    np.testing.assert_allclose(small.pixel_to_map(10.0, 20.0), full.pixel_to_map(20.5, 40.5))


def test_a_geotiff_over_the_limit_is_read_at_an_overview(tmp_path, rng, monkeypatch):
    import tifffile

    img = rng.integers(0, 256, (400, 600), dtype=np.uint8)
    p = tmp_path / "ortho.tif"
    tags = [(33550, 12, 3, (0.5, 0.5, 0.0), False), (33922, 12, 6, (0, 0, 0, 1000, 2000, 0), False)]
    with tifffile.TiffWriter(p) as tw:
        tw.write(img, subifds=1, extratags=tags)
        tw.write(img[::4, ::4], subfiletype=1)
    monkeypatch.setenv("MLAUVV_MAX_REFERENCE_PIXELS", "20000")
    with pytest.warns(ReducedReferenceWarning, match="overview of 150x100"):
        ref = read_reference(p, crs="EPSG:32617")
    assert ref.image.shape == (100, 150)
    assert ref.transform[0] == pytest.approx(2.0)
    monkeypatch.setenv("MLAUVV_MAX_REFERENCE_PIXELS", "1000")
    with pytest.raises(ImageReadError, match="no overview within it"):
        read_reference(p, crs="EPSG:32617")


# ------------------------------------------------------------------ model files


def test_a_deeply_nested_model_file_is_refused_before_parsing(tmp_path):
    p = tmp_path / "m.json"
    p.write_text('{"format": "mlauvv-selector", "x": ' + "[" * 100_000 + "]" * 100_000 + "}")
    with pytest.raises(ModelFileError, match=r"m\.json: JSON nested 100001 deep"):
        load_model(p)


# ------------------------------------------------------------------ --scheduler


def serve(reply: bytes | None) -> tuple[str, threading.Event]:
    """A TCP listener that answers every connection with ``reply`` (None: never answers)."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen()
    done = threading.Event()

    def loop():
        srv.settimeout(0.2)
        conns = []
        while not done.is_set():
            try:
                c, _ = srv.accept()
            except TimeoutError:
                continue
            conns.append(c)
            if reply is not None:
                c.sendall(reply)
        for c in conns:
            c.close()
        srv.close()

    threading.Thread(target=loop, daemon=True).start()
    return f"tcp://127.0.0.1:{srv.getsockname()[1]}", done


@pytest.mark.parametrize(
    ("reply", "match"),
    [
        (b"HTTP/1.1 400 Bad Request\r\n\r\n", "does not speak Dask's protocol"),
        (None, "no Dask handshake within 1 s"),
    ],
    ids=["http-server", "silent-listener"],
)
def test_a_scheduler_that_is_not_dask_fails_within_the_timeout(monkeypatch, capsys, reply, match):
    from mlauvv.framework.evaluation import evaluate

    monkeypatch.setattr(evaluate, "DASK_CONNECT_TIMEOUT_S", 1.0)
    address, done = serve(reply)
    t0 = time.monotonic()
    try:
        code = main(["evaluate", "synthetic:1:small:3", "-p", "none+canny+ncc", "--scheduler",
                     address])  # fmt: skip
    finally:
        done.set()
    assert code == 2
    assert time.monotonic() - t0 < 30  # bounded by the connect timeout, not hanging
    err = capsys.readouterr().err
    assert match.replace("\\", "") in err and address in err, err


def test_json_with_nan_or_overflow_is_refused_by_the_shared_loader():
    from mlauvv.framework.core.validate import loads_json

    for text in ('{"a": NaN}', '{"a": 1e999}', "[" * 200 + "]" * 200):
        with pytest.raises(ModelFileError):
            loads_json(text, where="x.json", error=ModelFileError)
    assert loads_json(json.dumps({"a": [1, 2.5]}), where="x", error=ModelFileError) == {
        "a": [1, 2.5]
    }
