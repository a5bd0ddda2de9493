"""``mlauvv flight import``: detection of common layouts, the manifest it writes, real data.

Nothing here writes into the data folders: real-data imports use ``--out`` (``out=``) in a
temporary directory, and the default in-place import runs on a temporary folder of symlinks.
"""

from __future__ import annotations

import csv
import re
import tomllib
import warnings
from pathlib import Path

import cv2
import numpy as np
import pytest

from mlauvv.cli import main
from mlauvv.datasets import load_flight
from mlauvv.datasets.importer import FlightImportWarning, import_flight
from mlauvv.datasets.sources import read_gps_csv
from mlauvv.datasets.track import (
    PairMotion,
    chain_headings,
    heading_prior,
    measure_pair_motion,
    track_headings,
)
from mlauvv.errors import DataError
from mlauvv.framework.core.geo import latlon_to_utm, utm_to_latlon, utm_zone

GSD = 0.1  # m/px of the synthetic ground
E0, N0 = 500000.0, 4100000.0  # map position of ground pixel (0, 0)


def ground(rng: np.random.Generator, size: int = 400) -> np.ndarray:
    """Smooth random texture with features at several scales (SIFT finds plenty)."""
    img = np.zeros((size, size), float)
    for k in (3, 9, 25):
        noise = rng.normal(0, 1, (size, size))
        img += cv2.GaussianBlur(noise, (0, 0), k / 3) * k
    img = (img - img.min()) / (img.max() - img.min()) * 255
    return img.astype(np.uint8)


def synthetic_folder(
    tmp_path: Path, rng: np.random.Generator, *, n: int = 6, heading: int = 0, csv_text=None
) -> Path:
    """Frames cropped from one ground along an eastward track, and a GPS CSV (UTM, rel. alt)."""
    g = ground(rng)
    d = tmp_path / "data"
    (d / "frames").mkdir(parents=True)
    rows = ["filename,timestamp,utm_e,utm_n,rel_alt_m"]
    for i in range(n):
        col, row = 60 + 30 * i, 150  # top-left of a 120x90 crop, moving east
        crop = g[row : row + 90, col : col + 120]
        crop = np.rot90(crop, k=heading // 90)  # heading 90: the image top looks east
        cv2.imwrite(str(d / "frames" / f"img_{i:02d}.png"), np.ascontiguousarray(crop))
        e = E0 + (col + 59.5) * GSD
        nn = N0 - (row + 44.5) * GSD
        rows.append(f"img_{i:02d}.png,{10.0 + 2.0 * i},{e},{nn},50")
    (d / "gps.csv").write_text(csv_text or "\n".join(rows) + "\n")
    return d


def read_toml(path: Path) -> dict:
    return tomllib.loads(path.read_text())


# --- synthetic layouts (no data needed) ------------------------------------------------------


def test_frames_and_gps_csv_are_detected_and_the_manifest_says_where_everything_came_from(
    tmp_path, rng
):
    d = synthetic_folder(tmp_path, rng)
    with pytest.warns(FlightImportWarning, match="camera focal length and sensor size unknown"):
        res = import_flight(d, calibrate_pairs=0)
    assert res.manifest == d / "flight.toml" and res.poses_csv == d / "flight_poses.csv"
    doc = read_toml(res.manifest)
    assert doc["frames"] == {"glob": "frames/*.png", "width": 120, "height": 90}
    assert doc["poses"]["csv"] == "flight_poses.csv"
    assert doc["poses"]["altitude_source"] == "relative altitude (above take-off) of the data"
    assert "GPS track direction of travel" in doc["poses"]["heading_source"]
    assert doc["metadata"]["pose_source"].startswith("gps.csv")
    assert "default" in doc["metadata"]["camera_source"]
    flight = load_flight(d)
    assert len(flight) == 6 and flight.reference is None
    assert np.allclose(flight.timestamps(), 10.0 + 2.0 * np.arange(6))
    assert flight.records[0].position == pytest.approx((E0 + 119.5 * GSD, N0 - 194.5 * GSD))
    assert all(r.altitude == 50 for r in flight.records)
    assert all(r.heading == pytest.approx(90.0) for r in flight.records)  # flying east


def test_frames_in_the_folder_itself_and_a_geotiff_reference(tmp_path, rng):
    import tifffile

    d = tmp_path / "flat"
    d.mkdir()
    ortho = rng.integers(0, 256, (200, 300, 3), dtype=np.uint8)
    scale = (33550, "d", 3, (0.5, 0.5, 0.0), False)  # ModelPixelScale: 0.5 m/px
    tie = (33922, "d", 6, (0, 0, 0, E0, N0 + 100.0, 0), False)  # ModelTiepoint: top-left corner
    tifffile.imwrite(d / "ortho.tif", ortho, photometric="rgb", extratags=[scale, tie])
    for i in range(3):
        cv2.imwrite(str(d / f"f{i}.png"), np.full((20, 30), 50 * i, np.uint8))
    (d / "log.csv").write_text(
        "file,time,easting,northing,agl\n"
        + "".join(f"f{i}.png,{i},{E0 + 10 + 5 * i},{N0 + 50},60\n" for i in range(3))
    )
    res = import_flight(d, crs="EPSG:32617", calibrate_pairs=0)  # the TIFF has no CRS key
    doc = read_toml(res.manifest)
    assert doc["frames"]["glob"] == "*.png"
    assert doc["reference"] == {"image": "ortho.tif", "crs": "EPSG:32617"}
    ref = res.flight.reference
    assert ref.crs == "EPSG:32617" and ref.extent() == (E0, N0, E0 + 150.0, N0 + 100.0)
    assert ref.contains(*res.flight.positions().T).all()


def test_frames_alone_need_an_altitude_and_give_a_flight_without_positions(tmp_path):
    d = tmp_path / "bare"
    d.mkdir()
    for i in range(3):
        cv2.imwrite(str(d / f"{i}.png"), np.full((10, 12), 40 * i, np.uint8))
    with pytest.raises(DataError, match="altitude above ground unknown.*pass --altitude METRES"):
        import_flight(d)
    with pytest.warns(FlightImportWarning, match="the flight has no positions"):
        res = import_flight(d, altitude=50.0)
    assert res.notes["pose_source"].startswith("none") and res.notes["heading_source"] == "none"
    assert np.isnan(res.flight.positions()).all() and res.flight.records[2].timestamp == 2.0
    assert "heading_source" not in read_toml(res.manifest)["poses"]


def test_options_override_detection(tmp_path, rng):
    d = synthetic_folder(tmp_path, rng)
    res = import_flight(
        d,
        focal_mm=8.0,
        sensor_mm=(6.4, None),
        altitude=75.0,
        interval=0.5,
        crs="EPSG:32617",
        frames="frames/img_0[0-3].png",
        calibrate_pairs=0,
    )
    cam = res.flight.records[0].camera
    assert cam.fx == pytest.approx(8.0 / 6.4 * 120) and cam.fy == pytest.approx(cam.fx)
    assert len(res.flight) == 4 and res.flight.crs == "EPSG:32617"
    assert np.allclose(res.flight.timestamps(), [0, 0.5, 1.0, 1.5])
    assert {r.altitude for r in res.flight.records} == {75.0}
    assert any("2 pose row(s) name no frame" in w for w in res.warnings)


def test_an_existing_manifest_is_kept_unless_forced(tmp_path, rng):
    d = synthetic_folder(tmp_path, rng)
    import_flight(d, calibrate_pairs=0, altitude=40.0)
    with pytest.raises(DataError, match=r"flight\.toml already exists; pass --force"):
        import_flight(d, calibrate_pairs=0)
    import_flight(d, calibrate_pairs=0, altitude=41.0, force=True)
    assert load_flight(d).records[0].altitude == 41.0


def test_out_writes_the_manifest_elsewhere_with_paths_into_the_data(tmp_path, rng):
    d = synthetic_folder(tmp_path, rng)
    before = sorted(p.name for p in d.rglob("*"))
    res = import_flight(d, out=tmp_path / "elsewhere", calibrate_pairs=0)
    assert sorted(p.name for p in d.rglob("*")) == before  # nothing written into the data
    assert res.manifest == tmp_path / "elsewhere" / "flight.toml"
    glob = read_toml(res.manifest)["frames"]["glob"]
    assert Path(glob).is_absolute() and glob.endswith("/frames/*.png")
    assert len(load_flight(res.manifest)) == 6
    named = import_flight(d, out=tmp_path / "x" / "mine.toml", calibrate_pairs=0)
    assert named.poses_csv == tmp_path / "x" / "mine_poses.csv"
    rel = import_flight(d, out=tmp_path / "rel", relative=True, calibrate_pairs=0)
    assert read_toml(rel.manifest)["frames"]["glob"] == "../data/frames/*.png"
    assert len(load_flight(rel.manifest)) == 6


def test_latitude_longitude_columns_become_utm_of_their_zone(tmp_path, rng):
    lat = np.array([41.0346708, 41.0347606, 41.0348986])
    lon = np.array([-83.3057253, -83.3054654, -83.305212])
    text = "image,time,latitude,longitude,agl\n" + "".join(
        f"img_{i:02d}.png,{i},{float(a)!r},{float(o)!r},60\n"
        for i, (a, o) in enumerate(zip(lat, lon, strict=True))
    )
    d = synthetic_folder(tmp_path, rng, n=3, csv_text=text)
    res = import_flight(d, calibrate_pairs=0)
    assert res.flight.crs == "EPSG:32617"  # zone 17 north, found from the positions
    e, n = latlon_to_utm(lat, lon, zone=17, north=True)
    pos = res.flight.positions()
    assert np.allclose(pos, np.c_[e, n], atol=1e-6)
    # Seneca's CSV gives the first of these in UTM 17N as computed by PROJ.
    assert pos[0] == pytest.approx((306179.301, 4545166.96), abs=0.01)


def test_utm_of_another_zone_is_converted_from_latitude_longitude_or_refused(tmp_path, rng):
    text = (
        "file,time,lat,lon,utm_epsg,utm_e,utm_n,rel_alt\n"
        "img_00.png,0,41.0346708,-83.3057253,32616,811111.0,4550000.0,60\n"
        "img_01.png,1,41.0347606,-83.3054654,32616,811133.0,4550010.0,60\n"
    )
    d = synthetic_folder(tmp_path, rng, n=2, csv_text=text)
    res = import_flight(d, crs="EPSG:32617", calibrate_pairs=0)  # the flight's zone wins
    assert res.flight.records[0].position == pytest.approx((306179.301, 4545166.96), abs=0.01)
    assert res.notes["positions"] == "latitude/longitude converted to EPSG:32617"
    (d / "gps.csv").write_text(text.replace("41.0347606,-83.3054654", ","))
    with pytest.raises(
        DataError,
        match=r"gps\.csv line 3: position is in EPSG:32616 but the flight is in EPSG:32617",
    ):
        import_flight(d, crs="EPSG:32617", calibrate_pairs=0, force=True)


def test_utm_zone_rules_and_the_inverse_projection_round_trip():
    assert utm_zone(41.03, -83.30) == 17 and utm_zone(46.84, -91.99) == 15
    assert utm_zone(60.0, 5.0) == 32 and utm_zone(78.0, 15.0) == 33  # Norway, Svalbard
    lat = np.array([41.0346708, -33.9, 0.5, 70.2])
    lon = np.array([-83.3057253, 18.4, 2.9, 25.1])
    for la, lo in zip(lat, lon, strict=True):
        zone, north = utm_zone(la, lo), la >= 0
        e, n = latlon_to_utm(la, lo, zone=zone, north=north)
        back = utm_to_latlon(e, n, zone=zone, north=north)
        assert back == pytest.approx((la, lo), abs=1e-9)  # ~0.1 mm


def test_timestamps_order_the_frames_and_equal_ones_are_named(tmp_path, rng):
    rows = ["file,time,easting,northing,rel_alt"]
    times = [3, 1, 2, 4]  # capture order differs from name order
    rows += [f"img_{i:02d}.png,{t},{E0 + 3 * t},{N0},50" for i, t in enumerate(times)]
    d = synthetic_folder(tmp_path, rng, n=4, csv_text="\n".join(rows) + "\n")
    res = import_flight(d, calibrate_pairs=0)
    assert [r.name for r in res.flight.records] == ["img_01", "img_02", "img_00", "img_03"]
    assert "files" in read_toml(res.manifest)["frames"]
    (d / "gps.csv").write_text((d / "gps.csv").read_text().replace(",2,", ",1,"))
    with pytest.raises(DataError, match=r"img_01\.png and img_02\.png share the timestamp 1 s"):
        import_flight(d, calibrate_pairs=0, force=True)


def test_bad_cells_of_the_gps_csv_name_line_and_column(tmp_path, rng):
    text = "file,time,easting,northing,rel_alt\nimg_00.png,0,nan,4100000,50\n"
    d = synthetic_folder(tmp_path, rng, n=1, csv_text=text)
    with pytest.raises(
        DataError, match=r"gps\.csv line 2, column 'easting': 'nan' is not a finite number"
    ):
        import_flight(d, poses="gps.csv")


def test_image_motion_calibrates_height_and_corrects_the_track_heading(tmp_path, rng):
    # The camera looks east while the track goes east: heading 90, no correction needed...
    d = synthetic_folder(tmp_path, rng, n=6, heading=90)
    csv_path = d / "gps.csv"
    csv_path.write_text(csv_path.read_text().replace(",50\n", ",\n"))  # no relative altitude
    res = import_flight(d, focal_mm=6.0, sensor_mm=(12.0, None), calibrate_pairs=5)
    # ...height = GSD x focal in px = 0.1 m x (6 / 12 x 90 px) on the rotated 90x120 frames.
    assert {r.camera.width for r in res.flight.records} == {90}
    assert np.median([r.altitude for r in res.flight.records]) == pytest.approx(4.5, rel=0.02)
    assert "calibrated from image motion" in res.notes["altitude_source"]
    headings = [r.heading for r in res.flight.records]
    assert np.allclose(headings, 90.0, atol=1.5)
    # The camera looks north while flying east: the track says 90, image motion corrects to 0.
    d0 = synthetic_folder(tmp_path / "b", rng, n=6, heading=0)
    res0 = import_flight(d0, focal_mm=6.0, sensor_mm=(12.0, None), calibrate_pairs=5)
    h0 = np.array([r.heading for r in res0.flight.records])
    assert np.all(np.abs((h0 + 180) % 360 - 180) < 1.5)
    assert re.search(
        r"corrected by image motion \(offset [+-]0\.\d deg from 5 frame pairs, 6 frame\(s\) "
        r"turned by quarter turns\)",
        res0.notes["heading_source"],
    )


def test_pair_motion_measures_gsd_and_heading_of_a_known_shift(tmp_path, rng):
    d = synthetic_folder(tmp_path, rng, n=3, heading=270)
    paths = sorted((d / "frames").glob("*.png"))
    pos = np.array([[E0 + 30 * i * GSD, N0] for i in range(3)])
    pairs = measure_pair_motion(paths, pos, min_baseline_m=1.0)
    assert len(pairs) == 2
    for p in pairs:
        assert p.gsd == pytest.approx(GSD, rel=0.01)
        assert p.heading == pytest.approx(270.0, abs=1.0) and p.track == pytest.approx(90.0)
        assert p.turn == pytest.approx(0.0, abs=0.5)


def test_pair_motion_measures_the_turn_between_frames(tmp_path, rng):
    g = ground(rng)
    centre = (200.0, 200.0)
    paths = []
    for k, heading in enumerate((10.0, 40.0)):
        # A camera heading psi sees the ground rotated by -psi: its image top looks at psi.
        m = cv2.getRotationMatrix2D(centre, heading, 1.0)
        view = cv2.warpAffine(g, m, g.shape[::-1])[140:260, 130 + 20 * k : 230 + 20 * k]
        paths.append(tmp_path / f"v{k}.png")
        cv2.imwrite(str(paths[-1]), view)
    pos = np.array([[E0, N0], [E0 + 2.0, N0]])
    (pair,) = measure_pair_motion(paths, pos, min_baseline_m=0.1)
    assert pair.turn == pytest.approx(30.0, abs=0.5)  # turned clockwise by 30 deg


def test_track_headings_follow_the_direction_of_travel_and_skip_hovering():
    corner = [[0, 0], [0, 10], [0, 20], [0, 30], [10, 30], [20, 30], [30, 30], [30, 30.1]]
    h = track_headings(np.array(corner, float))
    assert h[1] == pytest.approx(0.0) and h[5] == pytest.approx(90.0)  # north, then east
    assert h[3] == pytest.approx(45.0)  # mid-turn
    assert np.isnan(track_headings(np.array([[0, 0], [0.1, 0], [0.2, 0]]))).all()  # hovering


def test_heading_prior_takes_a_yaw_column_and_corrects_quarter_turns_by_image_motion():
    yaw = [45.0, 44.0, 46.0, -135.0, -134.0, -136.0]
    pos = np.zeros((6, 2))
    # Image motion says the camera kept looking north-east on the frames logged at -135.
    pairs = [PairMotion(i, i + 1, 0.03, 43.0, 45.0, 50) for i in range(5)]
    out, source, corr = heading_prior(yaw, "gimbal_yaw of the data", pos, pairs)
    assert np.allclose(out, [43, 42, 44, 43, 44, 42], atol=1e-9)
    assert source.startswith("gimbal_yaw of the data corrected by image motion (offset -2.0")
    assert "3 frame(s) turned by quarter turns" in source and corr.pairs == 5
    out, source, corr = heading_prior(yaw, "yaw", pos, [])
    assert corr is None and "not checked" in source and out[3] == 225.0


def test_chained_headings_follow_the_image_rotation_and_keep_the_base_level():
    truth = np.array([50.0, 62.0, 48.0, 180.0, 300.0, 10.0, 20.0])  # yawing, then a turn
    base = truth + np.array([9.0, -12.0, 4.0, 70.0, -60.0, 0.0, 0.0])  # a track lags in turns
    turns = np.diff(truth)
    turns = (turns + 180.0) % 360.0 - 180.0
    pairs = [PairMotion(i, i + 1, 0.1, 0.0, 0.0, 30, turn=t) for i, t in enumerate(turns[:4])]
    out, chained = chain_headings(base, pairs)
    assert chained == 5
    err = (out[:5] - truth[:5] + 180.0) % 360.0 - 180.0
    assert np.allclose(err, err[0]) and abs(err[0]) <= 9.0  # one level: the base's median
    assert np.array_equal(out[5:], base[5:])  # outside the run: the base


def test_import_can_chain_headings_through_every_pair(tmp_path, rng):
    d = synthetic_folder(tmp_path, rng, n=5, heading=90)
    res = import_flight(d, focal_mm=6.0, sensor_mm=(12.0, None), chain=True)
    assert res.notes["heading_source"].endswith("chained through image rotation on 5 frames")
    assert np.allclose([r.heading for r in res.flight.records], 90.0, atol=1.5)


def test_exif_gps_is_used_when_there_is_no_csv(tmp_path):
    from PIL import Image

    d = tmp_path / "exif"
    d.mkdir()
    for i in range(3):
        img = Image.fromarray(np.full((30, 40, 3), 40 * i + 20, np.uint8))
        exif = Image.Exif()
        gps = exif.get_ifd(0x8825)
        gps.update({1: "N", 2: (41.0, 2.0, 4.8 + i), 3: "W", 4: (83.0, 18.0, 20.6), 6: 290.0})
        ex = exif.get_ifd(0x8769)
        ex.update({36867: f"2013:06:04 13:37:{29 + 6 * i:02d}", 37386: 4.3})
        exif[0x0110] = "Canon PowerShot ELPH 300 HS"
        img.save(d / f"IMG_{i}.jpg", exif=exif.tobytes())
    res = import_flight(d, altitude=60.0, calibrate_pairs=0)
    assert res.notes["pose_source"] == "EXIF GPS of the frames"
    assert res.flight.crs == "EPSG:32617"
    assert np.allclose(res.flight.timestamps(), [0, 6, 12])
    lat = 41 + 2 / 60 + (4.8 + np.arange(3)) / 3600
    e, n = latlon_to_utm(lat, -(83 + 18 / 60 + 20.6 / 3600), zone=17)
    assert np.allclose(res.flight.positions(), np.c_[e, n])
    assert res.flight.records[0].camera.fx == pytest.approx(4.3 / 6.17 * 40)


# --- real data (skips without ../shared/data) ------------------------------------------------


def link_copy(src: Path, dst: Path, names: list[str]) -> None:
    for name in names:
        (dst / name).parent.mkdir(parents=True, exist_ok=True)
        (dst / name).symlink_to(src / name)


def test_seneca_imports_with_only_out_and_info_summarises_it(data_dir, tmp_path, capsys):
    seneca = data_dir / "seneca"
    before = sorted(str(p) for p in seneca.rglob("*"))
    out = tmp_path / "seneca-flight"
    # --calibrate-pairs 6 keeps the test fast; the default (48) is what a user gets.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rc = main(["flight", "import", str(seneca), "--out", str(out), "--calibrate-pairs", "6"])
    assert rc == 0
    assert sorted(str(p) for p in seneca.rglob("*")) == before
    doc = read_toml(out / "flight.toml")
    assert doc["frames"]["glob"] == f"{seneca}/frames_900/*.jpg"
    assert doc["reference"]["image"].startswith(str(seneca / "reference"))
    assert "GPS track" in doc["poses"]["heading_source"]
    with pytest.warns(UserWarning, match=r"1 of 167 poses fall outside"):
        flight = load_flight(out)
    assert len(flight) == 167 and flight.crs == "EPSG:32617"
    first = flight[0]
    assert first.image.shape == (675, 900, 3)
    assert first.camera.fx == pytest.approx(4.3 / 6.17 * 900)
    alt = np.array([r.altitude for r in flight.records])
    assert 35 < np.median(alt) < 80  # notes.txt: ~55-65 m above ground
    inside = flight.reference.contains(*flight.positions().T)
    assert inside.sum() >= 160
    capsys.readouterr()
    assert main(["flight", "info", str(out)]) == 0
    text = capsys.readouterr().out
    assert "167" in text and "EPSG:32617" in text and "166 of 167" in text


def test_brighton_imports_without_a_reference(data_dir, tmp_path, capsys):
    brighton = data_dir / "brighton"
    rc = main(["flight", "import", str(brighton), "--out", str(tmp_path), "--calibrate-pairs", "0"])
    assert rc == 0
    flight = load_flight(tmp_path)
    assert len(flight) == 18 and flight.reference is None and flight.crs == "EPSG:32615"
    assert flight.records[0].heading == 45.0 and flight.records[0].altitude == pytest.approx(39.8)
    assert flight.metadata["heading_source"].startswith("gimbal_yaw")
    rows, _ = read_gps_csv(brighton / "frames_gps.csv")
    assert flight.records[5].position == (rows[5].easting, rows[5].northing)
    assert main(["flight", "info", str(tmp_path)]) == 0
    assert "reference" in capsys.readouterr().out


def test_seneca_exif_gps_matches_the_utm_of_its_csv(data_dir, tmp_path):
    # The CSV's UTM columns were computed by PROJ: utm.py must agree to well under a centimetre.
    seneca = data_dir / "seneca"
    names = [f"IMG_{i:04d}.jpg" for i in range(470, 474)]
    link_copy(seneca / "frames_900", tmp_path / "exif", names)
    res = import_flight(tmp_path / "exif", altitude=60.0, calibrate_pairs=0)
    assert res.notes["pose_source"] == "EXIF GPS of the frames"
    rows = {r.file: r for r in read_gps_csv(seneca / "frames_gps.csv")[0]}
    for rec in res.flight.records:
        row = rows[rec.name + ".jpg"]
        assert rec.position == pytest.approx((row.easting, row.northing), abs=0.005)
    assert res.flight.records[0].camera.fx == pytest.approx(4.3 / 6.17 * 900)


def test_brighton_exif_and_dji_xmp_give_position_height_and_yaw(data_dir, tmp_path):
    brighton = data_dir / "brighton"
    names = [f"DJI_00{i}.JPG" for i in (18, 19, 20)]
    link_copy(brighton / "frames_2000", tmp_path / "exif", names)
    res = import_flight(tmp_path / "exif", calibrate_pairs=0)
    assert res.notes["heading_source"].startswith("xmp:GimbalYawDegree of the data")
    rows = {r.file: r for r in read_gps_csv(brighton / "frames_gps.csv")[0]}
    for rec in res.flight.records:
        row = rows[rec.name + ".JPG"]
        assert rec.position == pytest.approx((row.easting, row.northing), abs=0.005)
        assert rec.altitude == row.rel_alt and rec.heading == row.yaw
    assert res.flight.records[0].camera.fx == pytest.approx(3.61 / 6.17 * 2000)


def test_default_import_writes_beside_the_data(data_dir, tmp_path):
    seneca = data_dir / "seneca"
    frames = [f"frames_900/IMG_{i:04d}.jpg" for i in range(470, 476)]
    ref = [f"reference/seneca_mosaic.{s}" for s in ("jpg", "jgw", "prj")]
    link_copy(seneca, tmp_path, [*frames, *ref, "frames_gps.csv"])
    res = import_flight(tmp_path, calibrate_pairs=0, altitude=60.0)
    assert res.manifest == tmp_path / "flight.toml"
    doc = read_toml(res.manifest)
    assert doc["frames"]["glob"] == "frames_900/*.jpg"  # relative: the folder can move
    assert doc["reference"]["image"] == "reference/seneca_mosaic.jpg"
    assert any("161 pose row(s) name no frame" in w for w in res.warnings)
    with open(res.poses_csv, newline="") as fh:
        assert [r["file"] for r in csv.DictReader(fh)] == [Path(f).name for f in frames]
    flight = load_flight(tmp_path)
    assert len(flight) == 6 and flight.reference.crs == "EPSG:32617"
