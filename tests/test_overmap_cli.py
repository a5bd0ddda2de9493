"""``mlauvv flight render --world IMAGE --reference IMAGE2``: a flight folder that ``fly`` and
``evaluate`` read unchanged; bad inputs are one line and exit code 2; NAIP when it is here."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from cli_helpers import one_error_line as cli_error
from mlauvv.cli import main
from mlauvv.datasets import load_flight
from mlauvv.datasets.overmap import render_overmap
from mlauvv.framework.evaluation.evaluate import evaluate_flight
from test_overmap import texture

WEST, NORTH, GSD = 600000.0, 5000000.0, 1.0


def write_ortho(path: Path, img: np.ndarray, west: float = WEST, north: float = NORTH) -> Path:
    cv2.imwrite(str(path), img)
    t = (GSD, 0.0, 0.0, -GSD, west + GSD / 2, north - GSD / 2)
    path.with_suffix(".pgw").write_text("\n".join(repr(v) for v in t) + "\n")
    return path


@pytest.fixture(scope="module")
def pair(tmp_path_factory) -> tuple[Path, Path]:
    """A 640x480 m world and its 'other date': the same texture, darker and with a new patch."""
    d = tmp_path_factory.mktemp("ortho")
    img = texture(11)
    other = (0.7 * img + 30).astype(np.uint8)
    other[100:180, 200:320] = 90
    return write_ortho(d / "world.png", img), write_ortho(d / "other.png", other)


SMALL = ["--altitude", "100", "--focal", "200", "--speed", "10", "--frames", "6"]


def render(tmp_path: Path, pair, *extra: str) -> tuple[int, Path]:
    out = tmp_path / "flight"
    world, ref = str(pair[0]), str(pair[1])
    code = main(
        [
            "flight",
            "render",
            "--world",
            world,
            "--reference",
            ref,
            "--out",
            str(out),
            *SMALL,
            *extra,
        ]
    )
    return code, out


def test_render_fly_and_evaluate_a_flight_folder_end_to_end(tmp_path, pair, capsys):
    code, out = render(tmp_path, pair, "--seed", "2", "--heading-error-deg", "2")
    assert code == 0, capsys.readouterr().err
    flight = load_flight(out)
    same = render_overmap(
        pair[0],
        pair[1],
        seed=2,
        altitude=100.0,
        focal_px=200.0,
        speed=10.0,
        n_frames=6,
        heading_prior_std_deg=2.0,
    )
    assert len(flight) == 6 and flight.crs is None
    for a, b in zip(flight, same, strict=True):
        assert np.array_equal(a.image, b.image)
        assert a.position == pytest.approx(b.position) and a.heading == pytest.approx(b.heading)
        assert a.altitude == pytest.approx(b.altitude)
    # World and reference cover the same ground: the reference is the second file, whole.
    ref_file = cv2.imread(str(pair[1]), cv2.IMREAD_GRAYSCALE)
    assert np.array_equal(flight.reference.gray, ref_file)
    assert flight.reference.transform == pytest.approx((GSD, 0, 0, -GSD, WEST + 0.5, NORTH - 0.5))
    with (out / "truth.csv").open() as fh:
        truth = list(csv.DictReader(fh))
    assert [float(t["easting"]) for t in truth] == pytest.approx(flight.positions()[:, 0])
    assert {"heading", "altitude", "pitch", "roll"} <= set(truth[0])
    capsys.readouterr()
    assert main(["fly", str(out / "flight.toml"), "--particles", "300"]) == 0
    assert "VO alone" in capsys.readouterr().out
    assert main(["evaluate", str(out), "-p", "none+canny+ncc", "--workers", "1"]) == 0
    table = evaluate_flight(flight, ["none+canny+ncc"], window_m=300.0, n_workers=1)
    assert len(table) == 6


def test_no_heading_writes_no_heading_column(tmp_path, pair, capsys):
    code, out = render(tmp_path, pair, "--no-heading")
    assert code == 0, capsys.readouterr().err
    header = (out / "poses.csv").read_text().splitlines()[0].split(",")
    assert "heading" not in header and "altitude" in header
    assert all(r.heading is None for r in load_flight(out).records)


def test_the_synthetic_renderer_takes_the_same_camera_options(tmp_path, capsys):
    out = tmp_path / "syn"
    args = ["flight", "render", "--out", str(out), "--preset", "small", "--frames", "3"]
    assert main([*args, "--no-heading", "--pitch-deg", "2", "--altitude-bias", "3"]) == 0
    header = (out / "poses.csv").read_text().splitlines()[0].split(",")
    assert "heading" not in header
    truth = list(csv.DictReader((out / "truth.csv").open()))
    poses = list(csv.DictReader((out / "poses.csv").open()))
    bias = [float(p["altitude"]) - float(t["altitude"]) for p, t in zip(poses, truth, strict=True)]
    assert np.mean(bias) == pytest.approx(3.0, abs=1.5)  # plus 0.5 m default noise
    assert any(abs(float(t["pitch"])) > 0.1 for t in truth)


def test_bad_inputs_are_one_line_with_exit_code_2(tmp_path, pair, capsys):
    base = ["flight", "render", "--out", str(tmp_path / "x"), *SMALL]
    missing = tmp_path / "nope.tif"
    line = cli_error(capsys, [*base, "--world", missing, "--reference", pair[1]])
    assert "world image not found" in line and "nope.tif" in line
    bare = tmp_path / "bare.png"
    cv2.imwrite(str(bare), texture(3, (50, 50)))
    line = cli_error(capsys, [*base, "--world", pair[0], "--reference", bare])
    assert "reference image" in line and "bare.png" in line and "not georeferenced" in line
    far = write_ortho(tmp_path / "far.png", texture(5, (60, 60)), west=WEST + 10_000.0)
    line = cli_error(capsys, [*base, "--world", pair[0], "--reference", far])
    assert "do not overlap" in line and "far.png" in line
    line = cli_error(
        capsys, [*base, "--world", pair[0], "--reference", pair[1], "--altitude", "2000"]
    )
    assert "altitude 2000 m" in line and "does not fit" in line
    line = cli_error(capsys, [*base, "--world", pair[0]])
    assert "--world and --reference go together" in line
    line = cli_error(capsys, [*base, "--world", pair[0], "--reference", pair[1], "--gsd", "1"])
    assert "--gsd or --focal" in line
    line = cli_error(
        capsys, [*base, "--world", pair[0], "--reference", pair[1], "--trajectory", "spiral"]
    )
    assert "unknown trajectory 'spiral'" in line
    line = cli_error(
        capsys, [*base, "--world", pair[0], "--reference", pair[1], "--preset", "small"]
    )
    assert "--preset is for synthetic flights" in line


def naip(data_dir: Path) -> tuple[Path, Path]:
    d = data_dir / "naip"
    files = sorted(d.glob("m_*_2010*.tif")) + sorted(d.glob("m_*_2020*.tif"))
    if len(files) != 2:
        pytest.skip(f"NAIP 2010 and 2020 GeoTIFFs not found in {d}")
    return files[0], files[1]


def test_naip_flights_cross_dates_and_same_date_frames_localise_to_metres(data_dir):
    y2010, y2020 = naip(data_dir)
    fl = render_overmap(y2010, y2020, seed=1, altitude=600.0, n_frames=150)
    assert fl.crs == "EPSG:26914" and fl.reference.gsd == pytest.approx(5.0)
    assert fl.records[0].camera.gsd(600.0) == pytest.approx(2.5)  # 900 x 720 m footprint
    e0, n0, e1, n1 = fl.reference.extent()
    p = fl.positions()
    reach = 0.5 * math.hypot(900, 720)
    assert p[:, 0].min() - reach > e0 and p[:, 0].max() + reach < e1
    assert p[:, 1].min() - reach > n0 and p[:, 1].max() + reach < n1
    assert fl[0].image.shape == (288, 360)
    # The same date as frames and reference, level and without prior errors: template
    # matching finds every frame within a few metres, so the georeference is carried exactly.
    clean = render_overmap(
        y2010,
        y2010,
        seed=2,
        altitude=600.0,
        n_frames=8,
        pitch_jitter_deg=0,
        roll_jitter_deg=0,
        heading_prior_std_deg=0,
        altitude_prior_bias_m=0,
        altitude_prior_std_m=0,
    )
    table = evaluate_flight(clean, ["gauss+canny+ncc"], window_m=1300.0, n_workers=1)
    assert np.all(table["valid"]) and np.nanmax(table["error_m"]) < 5.0
