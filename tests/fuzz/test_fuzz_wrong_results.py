"""Readers that let wrong results through (issue #14): GPS CSVs and EXIF of flight import,
world files with rotation terms, manifests' CRS and intrinsics, run logs whose frames repeat.
Generated inputs give a valid result or one line of the project's error; the crafted inputs of
the issue are regression cases through the real CLI."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from fuzz.conftest import STATS, outcome
from fuzz.strategies import NASTY_TEXT, mutated_bytes
from mlauvv.cli import main
from mlauvv.datasets import load_flight, write_flight_folder
from mlauvv.datasets.importer import import_flight
from mlauvv.datasets.sources import ALIASES, read_gps_csv
from mlauvv.framework.runlog import topics as T
from mlauvv.framework.runlog.reader import read_run
from recording_helpers import fly_and_record, line_flight
from test_flight_folder import tiny_flight
from test_runlog_validation import rewrite

E0, N0 = 500000.0, 4100000.0


def frames_folder(root: Path, n: int = 3) -> Path:
    d = root / "data"
    (d / "frames").mkdir(parents=True)
    rng = np.random.default_rng(0)
    for i in range(n):
        img = cv2.GaussianBlur(rng.integers(0, 255, (40, 48), np.uint8), (0, 0), 2)
        cv2.imwrite(str(d / "frames" / f"img_{i:02d}.png"), img)
    return d


GOOD_CSV = "filename,timestamp,utm_e,utm_n,rel_alt_m\n" + "".join(
    f"img_{i:02d}.png,{i},{E0 + 5 * i},{N0},50\n" for i in range(3)
)
LATLON_CELLS = st.one_of(
    st.floats(-1e3, 1e3), st.sampled_from(["-583", "123", "-90", "180", "180.0001", "nan", "",
                                           "1e308", "-0", "41,03"]), NASTY_TEXT,
).map(str)  # fmt: skip


@st.composite
def gps_csvs(draw) -> bytes:
    """A GPS CSV of three frames with drawn columns, separator, names and values."""
    fields = draw(st.lists(st.sampled_from(sorted(ALIASES)), min_size=1, max_size=6, unique=True))
    header = [draw(st.sampled_from(ALIASES[f])) for f in fields]
    sep = draw(st.sampled_from([",", ",", ",", ";", "\t"]))
    lines = [sep.join(header)]
    for i in range(draw(st.integers(0, 4))):
        cells = []
        for f in fields:
            if f == "file":
                cells.append(draw(st.sampled_from([f"img_{i:02d}.png", "IMG_9.JPG", ""])))
            elif f in ("lat", "lon", "easting", "northing"):
                cells.append(draw(LATLON_CELLS).replace(sep, " ").replace("\n", " "))
            else:
                cells.append(draw(st.one_of(NASTY_TEXT, st.integers(-5, 100).map(str))))
        lines.append(sep.join(c.replace(sep, " ").replace("\n", " ") for c in cells))
    text = "\n".join(lines) + "\n"
    data = text.encode("utf-8", errors="replace")
    if draw(st.integers(0, 4)) == 0:
        data = draw(mutated_bytes(data))
    return data


GOOD_LATLON = GOOD_CSV.replace("utm_e,utm_n", "latitude,longitude").replace(f",{N0}", "")


@st.composite
def edited_csvs(draw) -> bytes:
    """A valid GPS CSV (UTM or latitude/longitude) with a few cells replaced."""
    lines = [ln.split(",") for ln in draw(st.sampled_from([GOOD_CSV, GOOD_LATLON])).splitlines()]
    if lines[0][2] == "latitude":
        for i, row in enumerate(lines[1:]):
            row[2:3] = ["41.03", f"{-83.3 + 1e-4 * i}"]
    for _ in range(draw(st.integers(0, 3))):
        r, c = draw(st.integers(1, len(lines) - 1)), draw(st.integers(0, 4))
        lines[r][c] = draw(LATLON_CELLS).replace(",", " ")
    return ("\n".join(",".join(x) for x in lines) + "\n").encode()


def test_generated_gps_csvs_through_read_and_import(tmp_path, fuzz_settings):
    d = frames_folder(tmp_path)

    @fuzz_settings
    @given(st.one_of(gps_csvs(), edited_csvs()), st.booleans())
    def run(data, named):
        (d / "gps.csv").write_bytes(data)
        for p in d.glob("flight*"):
            p.unlink()
        outcome("gps CSV", lambda: read_gps_csv(d / "gps.csv"))
        poses = d / "gps.csv" if named else None
        outcome("import", lambda: import_flight(d, poses=poses, calibrate_pairs=0, force=True))

    run()


@pytest.fixture(scope="module")
def flight(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("flight") / "f"
    write_flight_folder(tiny_flight(np.random.default_rng(0)), out)
    return out


TERMS = st.one_of(st.floats(-2.0, 2.0), st.sampled_from([0.0, 0.5, -0.5, 1e-12, 1e6, -1e-6]))


def test_world_files_with_rotation_terms_load_north_up_or_are_refused(flight, tmp_path,
                                                                      fuzz_settings):  # fmt: skip
    f = tmp_path / "f"
    shutil.copytree(flight, f)
    pgw = f / "reference" / "reference.pgw"
    c, n = 500000.25, 4100079.75

    @fuzz_settings
    @given(TERMS, TERMS, TERMS, TERMS)
    def run(a, d, b, e):
        pgw.write_text("\n".join(repr(v) for v in (a, d, b, e, c, n)) + "\n")

        def load():
            ref = load_flight(f).reference
            assert ref.is_north_up and ref.image.shape[:2] == ref.valid.shape

        outcome("rotated ref", load)

    run()


CAMERA = st.fixed_dictionaries(
    {"cx": st.one_of(st.floats(-200, 200), st.sampled_from([23.5, 21.0, 47.5, 95.5])),
     "cy": st.one_of(st.floats(-200, 200), st.sampled_from([15.25, 14.0, 31.5, 63.5]))},
    optional={"size": st.sampled_from([(48, 32), (96, 64), (48, 48), (24, 16), (1, 100_000)]),
              "crs": st.one_of(NASTY_TEXT, st.sampled_from(["EPSG:32617", "EPSG:4326",
                                                            "EPSG:26917", "+proj=utm +zone=17"]))},
)  # fmt: skip


def test_generated_intrinsics_and_crs_in_manifests(flight, tmp_path, fuzz_settings):
    f = tmp_path / "f"
    shutil.copytree(flight, f)
    good = (f / "flight.toml").read_text()

    @fuzz_settings
    @given(CAMERA)
    def run(cam):
        text = good.replace("cx = 23.5", f"cx = {cam['cx']!r}").replace(
            "cy = 15.25", f"cy = {cam['cy']!r}"
        )
        if "size" in cam:
            w, h = cam["size"]
            text = text.replace("[camera]\n", f"[camera]\nwidth = {w}\nheight = {h}\n")
        if "crs" in cam:
            text = text.replace('crs = "EPSG:32617"', f"crs = {cam['crs']!r}", 1)
        (f / "flight.toml").write_text(text)
        outcome("intrinsics", lambda: load_flight(f))

    run()


@pytest.fixture(scope="module")
def run_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("run") / "run.mcap"
    fly_and_record(path, line_flight(4))
    return path


def test_run_logs_with_edited_frame_numbers_and_times(run_file, tmp_path, fuzz_settings):
    values = st.one_of(st.integers(0, 6), st.floats(-10, 10, allow_nan=False))

    @fuzz_settings
    @given(st.lists(st.tuples(st.integers(0, 3), st.sampled_from(["frame", "timestamp"]),
                              values), min_size=1, max_size=3))  # fmt: skip
    def run(edits):
        def msg(topic, m):
            for seq, key, v in edits:
                if topic == T.FRAME.topic and m["seq"] == seq:
                    m = {**m, key: int(v) if key == "frame" else float(v)}
            return m

        bad = rewrite(run_file, tmp_path / "bad.mcap", message=msg)
        outcome("edited run", lambda: read_run(bad))

    run()


# ------------------------------------------------------------------ crafted cases of #14

CRAFTED_CSVS = {
    "lon-583": (GOOD_CSV.replace("utm_e,utm_n", "latitude,longitude").replace(
        f"{E0 + 5},{N0}", "41.0,-583").replace(f"{E0},{N0}", "41.0,-83.3").replace(
        f"{E0 + 10},{N0}", "41.0,-83.3"), "longitude -583 is outside"),
    "lat-123": (GOOD_CSV.replace("utm_e,utm_n", "latitude,longitude").replace(
        f"{E0 + 5},{N0}", "123,-83.3").replace(f"{E0},{N0}", "41.0,-83.3").replace(
        f"{E0 + 10},{N0}", "41.0,-83.3"), "latitude 123 is outside"),
    "semicolons": (GOOD_CSV.replace(",", ";"), "separates its columns with semicolons"),
    "binary": ("\x00\x01\x02PK\x03\x04", "is binary, not text"),
    "empty": ("", "is empty"),
    "no-file-column": (GOOD_CSV.replace("filename,", "").replace(".png,", ".png;"),
                       "no file-name column"),
    "unmatched": (GOOD_CSV.replace("img_", "IMG_"), "names no frame found"),
}  # fmt: skip


@pytest.mark.parametrize("crafted", sorted(CRAFTED_CSVS))
def test_crafted_csvs_of_the_issue_are_one_line(tmp_path, capsys, crafted):
    text, words = CRAFTED_CSVS[crafted]
    d = frames_folder(tmp_path)
    (d / "gps.csv").write_text(text)
    _crafted(capsys, ["flight", "import", str(d), "--calibrate-pairs", "0"], words)


@pytest.mark.parametrize(
    ("crafted", "words"),
    [
        ("crs-not-a-crs", "crs 'not a crs at all': unknown coordinate system"),
        ("cx-of-twice-the-size", "intrinsics for another image size"),
        ("broken-link-frame", "(a broken link)"),
        ("fifo-frame", "(a FIFO)"),
    ],
)
def test_crafted_flights_of_the_issue_are_one_line(flight, tmp_path, capsys, crafted, words):
    f = tmp_path / "f"
    shutil.copytree(flight, f)
    m = f / "flight.toml"
    if crafted == "crs-not-a-crs":
        m.write_text(m.read_text().replace('crs = "EPSG:32617"', 'crs = "not a crs at all"', 1))
    elif crafted == "cx-of-twice-the-size":
        m.write_text(
            m.read_text().replace("cx = 23.5", "cx = 47.5").replace("cy = 15.25", "cy = 31.5")
        )
    elif crafted == "broken-link-frame":
        (f / "frames" / "000009.png").symlink_to(f / "frames" / "gone.png")
    else:
        os.mkfifo(f / "frames" / "000009.png")
    _crafted(capsys, ["flight", "info", str(f)], words)


def test_crafted_flipped_reference_passes_info_and_flies(flight, tmp_path, capsys):
    f = tmp_path / "f"
    shutil.copytree(flight, f)
    ref = cv2.imread(str(f / "reference" / "reference.png"), cv2.IMREAD_UNCHANGED)
    cv2.imwrite(str(f / "reference" / "reference.png"), ref[:, ::-1])
    valid = cv2.imread(str(f / "reference" / "valid.png"), cv2.IMREAD_UNCHANGED)
    cv2.imwrite(str(f / "reference" / "valid.png"), valid[:, ::-1])
    (f / "reference" / "reference.pgw").write_text("-0.5\n0\n0\n-0.5\n500099.75\n4100079.75\n")
    STATS["cli crafted: tried"] += 1
    assert main(["flight", "info", str(f)]) == 0
    assert np.array_equal(load_flight(f).reference.image, load_flight(flight).reference.image)
    STATS["cli crafted: valid"] += 1


def _crafted(capsys, argv: list[str], words: str) -> None:
    STATS["cli crafted: tried"] += 1
    capsys.readouterr()
    code = main(argv)
    err = [ln for ln in capsys.readouterr().err.strip().splitlines() if ln]
    assert code == 2 and len(err) == 1 and words in err[0], (code, err)
    STATS["cli crafted: refused"] += 1
