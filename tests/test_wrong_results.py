"""Issue #14, "wrong results let through": values outside the world, CRSs PROJ does not know,
intrinsics of another image size, rotated or flipped references, all-faulted runs, replay of
edited logs, import blaming the wrong thing, odd entries among frames, disk-full errors.

Each case is one line from the project's error hierarchy naming its culprit (or, for a rotated
reference, a correct north-up reference instead of a refusal).
"""

from __future__ import annotations

import errno
import json
import os
import re
import warnings
from pathlib import Path

import cv2
import numpy as np
import pytest

from mlauvv.cli import main
from mlauvv.datasets import load_flight, write_flight_folder
from mlauvv.datasets.exif import read_exif_pose
from mlauvv.datasets.importer import import_flight
from mlauvv.datasets.manifest import read_manifest
from mlauvv.datasets.sources import read_gps_csv
from mlauvv.errors import DataError, GeoreferenceError, ImageReadError, RecordingError
from mlauvv.framework.core import safeio
from mlauvv.framework.core.types import ReferenceMap
from mlauvv.framework.runlog import topics as T
from mlauvv.framework.runlog.reader import read_run
from recording_helpers import fly_and_record, line_flight
from test_flight_folder import edit, tiny_flight
from test_flight_import import synthetic_folder
from test_runlog_validation import rewrite


def one_line(capsys, argv: list[str]) -> str:
    """Run the CLI expecting exit 2 and exactly one ``error:`` line on stderr; that line."""
    capsys.readouterr()
    code = main(argv)
    err = [ln for ln in capsys.readouterr().err.strip().splitlines() if ln]
    assert code == 2 and len(err) == 1 and err[0].startswith("error: "), (code, err)
    return err[0]


@pytest.fixture
def folder(tmp_path, rng) -> Path:
    write_flight_folder(tiny_flight(rng), tmp_path / "f")
    return tmp_path / "f"


# ------------------------------------------------------------------ 1. latitude / longitude


def test_latitude_longitude_outside_the_world_are_refused_not_wrapped():
    from mlauvv.framework.core.geo import check_latlon

    check_latlon(-90.0, 180.0, where="x")
    for lat, lon, what in ((123.0, 0.0, "latitude 123"), (0.0, -583.0, "longitude -583")):
        with pytest.raises(ValueError, match=rf"row 7: {what} is outside"):
            check_latlon(lat, lon, where="row 7")


@pytest.mark.parametrize(("column", "value"), [("longitude", "-583"), ("latitude", "123")])
def test_a_gps_csv_with_a_longitude_of_minus_583_names_file_line_and_value(
    tmp_path, rng, capsys, column, value
):
    rows = ["image,time,latitude,longitude,agl"]
    rows += [f"img_{i:02d}.png,{i},41.03,-83.30,60" for i in range(3)]
    cells = rows[2].split(",")
    cells[2 if column == "latitude" else 3] = value
    rows[2] = ",".join(cells)
    d = synthetic_folder(tmp_path, rng, n=3, csv_text="\n".join(rows) + "\n")
    with pytest.raises(DataError, match=rf"gps.csv line 3, column '{column}': {column} {value} "):
        read_gps_csv(d / "gps.csv")
    line = one_line(capsys, ["flight", "import", str(d), "--calibrate-pairs", "0"])
    assert f"gps.csv line 3, column '{column}': {column} {value} is outside" in line


def test_exif_gps_latitude_of_123_is_refused_naming_the_image(tmp_path):
    from PIL import Image

    p = tmp_path / "a.jpg"
    exif = Image.Exif()
    exif.get_ifd(0x8825).update({1: "N", 2: (123.0, 0.0, 0.0), 3: "W", 4: (83.0, 0.0, 0.0)})
    Image.fromarray(np.zeros((8, 8, 3), np.uint8)).save(p, exif=exif.tobytes())
    with pytest.raises(ImageReadError, match=rf"{p}: EXIF GPS: latitude 123 is outside"):
        read_exif_pose(p)


# ------------------------------------------------------------------ 2. coordinate systems


@pytest.mark.parametrize(
    ("old", "new", "key"),
    [
        ('crs = "EPSG:32617"', 'crs = "not a crs at all"', "crs 'not a crs at all'"),
        ('crs = "EPSG:32617"\nvalid', 'crs = "EPSG:99999999"\nvalid', "[reference] crs"),
    ],
)
def test_a_crs_pyproj_does_not_know_is_refused_at_load_naming_the_key(
    folder, capsys, old, new, key
):
    edit(folder / "flight.toml", old, new)
    with pytest.raises(GeoreferenceError, match=rf"manifest .*flight.toml: {re.escape(key)}"):
        read_manifest(folder)
    assert key in one_line(capsys, ["flight", "info", str(folder)])


def test_import_refuses_a_crs_option_pyproj_does_not_know(tmp_path, rng):
    d = synthetic_folder(tmp_path, rng, n=3)
    with pytest.raises(GeoreferenceError, match=r"--crs 'EPSG:99999999': .*crs not found"):
        import_flight(d, crs="EPSG:99999999", calibrate_pairs=0)


# ------------------------------------------------------------------ 3. intrinsics


def test_intrinsics_for_twice_the_frame_size_are_refused(folder, capsys):
    # The frames are 48x32; cx, cy of a 96x64 camera put the principal point at the corner.
    edit(folder / "flight.toml", "cx = 23.5", "cx = 47.5")
    with pytest.raises(DataError, match=r"\[camera\] cx = 47.5 is 24 px from the centre of frames "
                                        r"of 48x32 .*intrinsics for another image size"):  # fmt: skip
        load_flight(folder)
    assert "intrinsics for another image size" in one_line(capsys, ["flight", "info", str(folder)])


def test_intrinsics_with_their_stated_size_are_scaled_by_the_resize_rule(folder):
    text = (folder / "flight.toml").read_text()
    text = text.replace("fx = 400.0", "fx = 800.0").replace("fy = 401.5", "fy = 803.0")
    text = text.replace("cx = 23.5", "cx = 47.5").replace("cy = 15.25", "cy = 31.0")
    (folder / "flight.toml").write_text(text.replace("[camera]\n", "[camera]\nwidth = 96\n"
                                                                   "height = 64\n"))  # fmt: skip
    cam = load_flight(folder).records[0].camera
    assert (cam.width, cam.height) == (48, 32)
    assert (cam.fx, cam.fy, cam.cx, cam.cy) == pytest.approx((400.0, 401.5, 23.5, 15.25))


def test_intrinsics_stated_for_another_aspect_ratio_are_refused(folder):
    edit(folder / "flight.toml", "[camera]\n", "[camera]\nwidth = 48\nheight = 48\n")
    edit(folder / "flight.toml", "cy = 15.25", "cy = 23.5")
    with pytest.raises(DataError, match=r"for 48x48 images but a frame is 48x32, another aspect"):
        load_flight(folder)


# ------------------------------------------------------------------ 4. rotated references


def _write_reference(folder: Path, image: np.ndarray, valid: np.ndarray, t) -> None:
    cv2.imwrite(str(folder / "reference" / "reference.png"), image)
    cv2.imwrite(str(folder / "reference" / "valid.png"), np.where(valid, 255, 0).astype(np.uint8))
    (folder / "reference" / "reference.pgw").write_text("\n".join(repr(float(v)) for v in t))


@pytest.mark.parametrize("how", ["flip-x", "flip-y", "rot90"])
def test_flipped_or_quarter_turned_references_load_north_up_pixel_for_pixel(folder, how):
    from mlauvv.framework.core.georef import NorthUpWarning

    ref = load_flight(folder).reference
    a, d, b, e, c, f = ref.transform
    h, w = ref.shape
    img, val = ref.image, ref.valid
    if how == "flip-x":  # negative x scale
        _write_reference(folder, img[:, ::-1], val[:, ::-1], (-a, d, b, e, c + a * (w - 1), f))
    elif how == "flip-y":  # positive y scale
        _write_reference(folder, img[::-1], val[::-1], (a, d, b, -e, c, f + e * (h - 1)))
    else:  # rotation terms only: R[i, j] = I[j, w - 1 - i]
        _write_reference(folder, np.rot90(img), np.rot90(val), (0.0, e, -a, 0.0,
                                                                 c + a * (w - 1), f))  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NorthUpWarning)
        back = load_flight(folder).reference
    assert back.is_north_up and back.shape == ref.shape
    assert np.allclose(back.transform, ref.transform, rtol=0, atol=1e-6)
    assert np.array_equal(back.image, ref.image) and np.array_equal(back.valid, ref.valid)


def test_a_reference_rotated_30_degrees_is_resampled_north_up_where_it_has_data():
    from mlauvv.framework.core.georef import NorthUpWarning, north_up

    yy, xx = np.mgrid[0:300, 0:400]
    img = (127 + 60 * np.sin(xx / 17.0) + 60 * np.cos(yy / 23.0)).astype(np.uint8)
    th = np.radians(30)
    g = 0.5
    t = (g * np.cos(th), g * np.sin(th), g * np.sin(th), -g * np.cos(th), 1000.0, 2000.0)
    rot = ReferenceMap(img, t, "EPSG:32617", None, "rot.png")
    with pytest.warns(
        NorthUpWarning, match=r"rot.png is rotated \(x axis 30.0 deg from east.*resampled north-up"
    ):
        up = north_up(rot)
    assert up.is_north_up and up.gsd == pytest.approx(g) and up.crs == "EPSG:32617"
    assert 0.4 < up.valid.mean() < 0.8  # the rotated image's corners are no-data
    # Every valid north-up pixel shows what the rotated file shows at the same map point.
    rows, cols = np.nonzero(up.valid)
    pick = np.random.default_rng(0).choice(len(rows), 500, replace=False)
    e, n = up.pixel_to_map(cols[pick], rows[pick])
    c0, r0 = rot.map_to_pixel(e, n)
    inside = (c0 > 1) & (c0 < 398) & (r0 > 1) & (r0 < 298)
    want = cv2.remap(img.astype(np.float32), c0[inside].astype(np.float32)[None],
                     r0[inside].astype(np.float32)[None], cv2.INTER_LINEAR)[0]  # fmt: skip
    got = up.image[rows[pick][inside], cols[pick][inside]].astype(np.float32)
    assert inside.sum() > 400 and np.abs(got - want).max() <= 2


@pytest.mark.parametrize(
    ("terms", "words"),
    [
        ((0.0, 0.5, -1e-06, 1e6), "stretched or sheared pixels"),  # found by the fuzz suite:
        ((0.0, 1e-12, 1e6, 0.0), "stretched or sheared pixels"),  # a warp of 1e8 x 1 px crashed
        ((0.5, 0.0, 0.4, -0.5), "stretched or sheared pixels"),
    ],
)
def test_world_files_no_resampling_can_honour_are_refused_in_one_line(terms, words):
    from mlauvv.framework.core.georef import north_up

    ref = ReferenceMap(np.zeros((160, 200), np.uint8), (*terms, 5e5, 4.1e6), None, None, "r.png")
    with pytest.raises(GeoreferenceError, match=rf"reference r.png: world file terms .*{words}"):
        north_up(ref)


def test_fly_exits_2_with_one_line_when_every_frame_faulted(tmp_path, capsys, monkeypatch):
    from mlauvv.framework.evaluation import localize
    from mlauvv.framework.evaluation.pipeline import Pipeline

    def refuse(pipeline, frame, reference, prior=None, **kw):
        raise GeoreferenceError("reference mem: template matching needs a north-up reference")

    # Whichever way the navigator asks for a fix, the matching faults (as it did on every frame
    # of a rotated reference before references were brought north-up at load).
    monkeypatch.setattr(localize, "locate", refuse)
    monkeypatch.setattr(Pipeline, "locate", refuse)
    out = tmp_path / "run.mcap"
    line = one_line(capsys, ["fly", "synthetic:1:small:3", "--out", str(out)])
    assert "fly: every frame (3) faulted, no result (first: frame 0 fix" in line
    assert "needs a north-up reference" in line and f"run log {out} is kept" in line
    assert len(read_run(out)) == 3


# ------------------------------------------------------------------ 5. replay of edited logs


@pytest.fixture(scope="module")
def run_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("run") / "run.mcap"
    fly_and_record(path, line_flight(5))
    return path


@pytest.mark.parametrize(
    ("edit_msg", "words"),
    [
        (lambda t, m: {**m, "frame": 0} if t == T.FRAME.topic else m,
         r"/frame seq 1: frame 0 was already logged as seq 0"),
        (lambda t, m: {**m, "timestamp": 100.0 - m["seq"]} if t == T.FRAME.topic else m,
         r"/frame seq 1: timestamp 99 s does not come after seq 0's 100 s"),
    ],
)  # fmt: skip
def test_replay_refuses_a_log_whose_frames_repeat_or_go_back(run_file, tmp_path, edit_msg, words):
    bad = rewrite(run_file, tmp_path / "bad.mcap", message=edit_msg)
    with pytest.raises(RecordingError, match=words):
        read_run(bad)


def test_replay_names_the_file_when_logged_fuser_parameters_break_the_fuser(
    run_file, tmp_path, capsys
):
    def md(m):
        fuser = json.loads(m["fuser"])
        fuser["params"]["bogus"] = 1
        return {**m, "fuser": json.dumps(fuser)}

    bad = rewrite(run_file, tmp_path / "bad.mcap", metadata=md)
    line = one_line(capsys, ["replay", str(bad), "--q", "1.5"])
    assert f"{bad}: cannot re-fuse with 'nextpf' and the logged parameters" in line
    assert "bogus" in line


# ------------------------------------------------------------------ 6. import: the true cause


IMPORT_CSVS = [
    ("semicolons", b"filename;timestamp;utm_e;utm_n;rel_alt_m\nimg_00.png;1;2;3;50\n",
     "separates its columns with semicolons"),
    ("binary", b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\x00\x01", "is binary, not text"),
    ("empty", b"", "is empty"),
    ("no file column", b"timestamp,utm_e,utm_n,rel_alt_m\n1,500010,4100000,50\n",
     "has positions but no file-name column"),
    ("unmatched names", b"filename,timestamp,utm_e,utm_n,rel_alt_m\nIMG_9.JPG,1,5e5,4.1e6,50\n",
     "names no frame found (its rows name e.g. IMG_9.JPG; the frames are e.g. img_00.png"),
]  # fmt: skip


@pytest.mark.parametrize(("case", "data", "words"), IMPORT_CSVS, ids=[c[0] for c in IMPORT_CSVS])
def test_import_names_what_is_wrong_with_the_csv_not_the_altitude(
    tmp_path, rng, capsys, case, data, words
):
    d = synthetic_folder(tmp_path, rng, n=3)
    (d / "gps.csv").write_bytes(data)
    line = one_line(capsys, ["flight", "import", str(d), "--calibrate-pairs", "0"])
    assert "gps.csv" in line and words in line and "altitude" not in line, line
    if case != "unmatched names":  # the same cause when the file is named with --poses
        words = "no file-name column" if case == "no file column" else words
        with pytest.raises(DataError, match=re.escape(words)):
            import_flight(d, poses=d / "gps.csv", calibrate_pairs=0)


def _with_reference(d: Path) -> Path:
    ref = np.random.default_rng(1).integers(0, 255, (100, 100), np.uint8)
    cv2.imwrite(str(d / "frames" / "ortho.png"), ref)
    (d / "frames" / "ortho.pgw").write_text("0.1\n0\n0\n-0.1\n500000\n4100020\n")
    return d


def test_a_frames_glob_never_takes_the_reference_as_a_frame(tmp_path, rng, capsys):
    d = _with_reference(synthetic_folder(tmp_path, rng, n=3))
    line = one_line(capsys, ["flight", "import", str(d), "--frames", "frames/ortho*.png"])
    assert "matches only the reference image (ortho.png)" in line
    res = import_flight(d, frames="frames/*.png", calibrate_pairs=0)
    assert [Path(r.source).name for r in res.flight.records] == [f"img_0{i}.png" for i in range(3)]
    assert any("left out the georeferenced image(s) ortho.png" in w for w in res.warnings)


def _odd_entries(frames: Path) -> None:
    (frames / "img_50.png").symlink_to(frames / "gone.png")
    os.mkfifo(frames / "img_51.png")
    (frames / "img_52.png").mkdir()


def test_broken_links_fifos_and_folders_among_frames_are_named(tmp_path, rng, folder):
    d = synthetic_folder(tmp_path, rng, n=3)
    _odd_entries(d / "frames")
    with pytest.raises(ImageReadError, match=r"3 match\(es\) are not image files: img_50.png "
                       r"\(a broken link\), img_51.png \(a FIFO\), img_52.png \(a folder\)"):  # fmt: skip
        import_flight(d, frames="frames/*.png", calibrate_pairs=0)
    res = import_flight(d, calibrate_pairs=0)  # found by walking: warned, one line each
    for name, what in (("img_50", "a broken link"), ("img_51", "a FIFO"), ("img_52", "a folder")):
        assert any(f"{name}.png is {what}, not a frame" in w for w in res.warnings), res.warnings
    _odd_entries(folder / "frames")  # and at load, through the manifest's glob
    with pytest.raises(ImageReadError, match=r"\[frames\] glob 'frames/\*.png': 3 match"):
        load_flight(folder)


# ------------------------------------------------------------------ 7. disk full


def test_a_full_disk_is_named_with_the_output_and_the_old_file_stays(tmp_path):
    target = tmp_path / "table.csv"
    target.write_text("old\n")
    with pytest.raises(DataError, match=rf"cannot write {re.escape(str(target))}: No space left "
                                        r"on device; .*what was there is untouched"):  # fmt: skip
        with safeio.atomic_path(target) as tmp:
            tmp.write_text("new, half")
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    assert target.read_text() == "old\n" and sorted(tmp_path.iterdir()) == [target]
    with pytest.raises(FileNotFoundError):  # not a disk error: as it was
        with safeio.atomic_path(target):
            raise FileNotFoundError(errno.ENOENT, "gone", "x")


def test_a_disk_full_at_the_final_sync_of_a_real_writer_names_the_path(tmp_path, monkeypatch):
    from mlauvv.backends.weights import default_network, save_network

    target = tmp_path / "w.json"

    def full(_fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(safeio.os, "fsync", full)
    with pytest.raises(DataError, match=rf"cannot write {re.escape(str(target))}: No space"):
        save_network(default_network(), target)
    assert not target.exists() and list(tmp_path.iterdir()) == []
