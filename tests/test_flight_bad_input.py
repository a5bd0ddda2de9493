"""Issue #2's bad-input list: each gives ONE clear message naming the culprit.

Every case is checked through the Python API (the exception type and its message) and, for the
file ones, through the CLI: exit code 2, a single ``error: ...`` line on stderr, no traceback.
"""

from __future__ import annotations

import re
import textwrap
from pathlib import Path

import cv2
import numpy as np
import pytest

from cli_helpers import one_error_line
from mlauvv.cli import main
from mlauvv.datasets import load_flight, write_flight_folder
from mlauvv.datasets.folder import PosesOutsideReferenceWarning, check_frames
from mlauvv.datasets.importer import import_flight
from mlauvv.errors import (
    DataError,
    GeoreferenceError,
    ImageReadError,
    InputError,
    PluginError,
    UnknownPluginError,
)
from mlauvv.framework.core.hookspecs import hookimpl
from mlauvv.framework.core.registry import build_registries, registries, reset_registries
from mlauvv.framework.evaluation.pipeline import Pipeline
from test_flight_folder import H, W, edit, tiny_flight


@pytest.fixture
def folder(tmp_path, rng) -> Path:
    """A valid 5-frame flight folder (gray PNG frames, poses.csv, world-filed reference)."""
    write_flight_folder(tiny_flight(rng), tmp_path / "f")
    return tmp_path / "f"


def cli_error(capsys, *argv: str) -> str:
    return one_error_line(capsys, argv)


def info_error(capsys, folder: Path) -> str:
    return cli_error(capsys, "flight", "info", str(folder))


# --- missing manifest or frame file ----------------------------------------------------------


def test_missing_folder_and_manifest(tmp_path, capsys):
    with pytest.raises(DataError, match=rf"flight folder not found: {re.escape(str(tmp_path))}/x"):
        load_flight(tmp_path / "x")
    assert f"flight folder not found: {tmp_path}/x" in info_error(capsys, tmp_path / "x")
    msg = rf"no flight manifest: {re.escape(str(tmp_path))}/flight\.toml does not exist"
    with pytest.raises(DataError, match=msg):
        load_flight(tmp_path)
    assert re.search(msg, info_error(capsys, tmp_path))


def test_missing_frame_file_listed_in_the_manifest(folder, capsys):
    files = ", ".join(f'"frames/{i:06d}.png"' for i in range(5))
    edit(folder / "flight.toml", 'glob = "frames/*.png"', f"files = [{files}]")
    (folder / "frames" / "000002.png").unlink()
    msg = rf"frame file not found: {re.escape(str(folder))}/frames/000002\.png"
    with pytest.raises(ImageReadError, match=msg):
        load_flight(folder)
    assert re.search(msg, info_error(capsys, folder))


def test_missing_frame_file_of_a_glob_is_named_by_its_pose_row(folder, capsys):
    (folder / "frames" / "000002.png").unlink()
    msg = r"4 frames but 5 poses .*poses for unknown frame\(s\) frames/000002\.png \(line 4\)"
    with pytest.raises(DataError, match=msg):
        load_flight(folder)
    assert re.search(msg, info_error(capsys, folder))


# --- unreadable or corrupt image -------------------------------------------------------------


@pytest.mark.parametrize(
    ("damage", "why", "why_decoded"),
    [
        (lambda b: b"not an image at all", "corrupt or not a supported image", None),
        (lambda b: b"", "empty", None),
        # The header survives: the header check sees the missing end, decoding fails outright.
        (lambda b: b[: len(b) // 2], "truncated", "corrupt or not a supported image"),
    ],
    ids=["garbage", "empty", "truncated"],
)
def test_corrupt_frame_is_named(folder, capsys, damage, why, why_decoded):
    bad = folder / "frames" / "000001.png"
    bad.write_bytes(damage(bad.read_bytes()))
    msg = rf"image file is {why}: {re.escape(str(bad))}"
    flight = load_flight(folder)  # lazy: nothing decoded yet
    with pytest.raises(ImageReadError, match=rf"is {why_decoded or why}: {re.escape(str(bad))}"):
        _ = flight[1].image
    with pytest.raises(ImageReadError, match=msg):
        check_frames(flight)
    assert re.search(msg, info_error(capsys, folder))


# --- frame size differs from the manifest ----------------------------------------------------


def test_frame_of_another_size(folder, capsys, rng):
    odd = folder / "frames" / "000003.png"
    cv2.imwrite(str(odd), rng.integers(0, 256, (H + 2, W), dtype=np.uint8))
    msg = rf"frame 3 \({re.escape(str(odd))}\) is {W}x{H + 2} but the manifest says {W}x{H}"
    with pytest.raises(ImageReadError, match=msg):
        check_frames(load_flight(folder))
    assert re.search(msg, info_error(capsys, folder))


# --- non-monotonic timestamps ----------------------------------------------------------------


def test_non_monotonic_timestamps(folder, capsys):
    edit(folder / "poses.csv", "frames/000002.png,1.1,", "frames/000002.png,0.3,")
    msg = r"poses CSV poses\.csv: timestamps must increase in frame order: line 3 \(shot-1\)"
    with pytest.raises(DataError, match=msg):
        load_flight(folder)
    assert re.search(msg, info_error(capsys, folder))


# --- NaN or non-numeric positions ------------------------------------------------------------


@pytest.mark.parametrize(
    ("value", "column", "why"),
    [
        ("nan", "easting", "'nan' is not a finite number"),
        ("inf", "northing", "'inf' is not a finite number"),
        ("12a", "northing", "not a number: '12a'"),
    ],
)
def test_bad_position_cell(folder, capsys, value, column, why):
    csv = folder / "poses.csv"
    lines = csv.read_text().splitlines()
    header = lines[0].split(",")
    cells = lines[2].split(",")
    cells[header.index(column)] = value
    lines[2] = ",".join(cells)
    csv.write_text("\n".join(lines) + "\n")
    msg = rf"poses CSV poses\.csv line 3, column '{column}': {re.escape(why)}"
    with pytest.raises(DataError, match=msg):
        load_flight(folder)
    assert re.search(msg, info_error(capsys, folder))


def test_bad_position_cell_in_an_imported_gps_csv(tmp_path, capsys):
    d = tmp_path / "d"
    d.mkdir()
    cv2.imwrite(str(d / "a.png"), np.zeros((8, 8), np.uint8))
    (d / "gps.csv").write_text("file,time,lat,lon,rel_alt\na.png,0,41.0,nan,50\n")
    msg = r"gps\.csv line 2, column 'lon': 'nan' is not a finite number"
    with pytest.raises(DataError, match=msg):
        import_flight(d, poses="gps.csv")
    assert re.search(msg, cli_error(capsys, "flight", "import", str(d), "--poses", "gps.csv"))
    assert re.search(msg, cli_error(capsys, "flight", "import", str(d)))  # found, not skipped


# --- reference without georeference ----------------------------------------------------------


def test_reference_without_georeference(folder, capsys):
    (folder / "reference" / "reference.pgw").unlink()
    img = folder / "reference" / "reference.png"
    msg = rf"reference image {re.escape(str(img))} has no georeference"
    with pytest.raises(GeoreferenceError, match=msg):
        load_flight(folder)
    assert re.search(msg, info_error(capsys, folder))
    # The same when import is pointed at it.
    (folder / "flight.toml").unlink()
    with pytest.raises(GeoreferenceError, match=msg):
        import_flight(folder, reference=img, calibrate_pairs=0)
    assert re.search(
        msg, cli_error(capsys, "flight", "import", str(folder), "--reference", str(img))
    )


# --- poses outside the reference: a warning with the count -----------------------------------


def test_poses_outside_the_reference_warn_with_the_count(folder, capsys):
    csv = folder / "poses.csv"
    csv.write_text(csv.read_text().replace("500037.3", "400037.3").replace("500044.6", "400044.6"))
    with pytest.warns(
        PosesOutsideReferenceWarning, match=r"flight tiny: 2 of 4 poses fall outside"
    ):
        load_flight(folder)
    capsys.readouterr()
    assert main(["flight", "info", str(folder)]) == 0  # a warning, not an error
    out = capsys.readouterr().out
    assert re.search(r"warning: flight tiny: 2 of 4 poses fall outside the reference", out)
    assert re.search(r"poses inside reference\s*│\s*2 of 4", out)


# --- plugins: unknown name, object lacking its role method -----------------------------------


def test_unknown_plugin_name_lists_the_valid_ones(capsys):
    with pytest.raises(UnknownPluginError) as err:
        Pipeline.from_spec("gauss+nosuch+ncc", registries())
    assert str(err.value).startswith("unknown edges plugin 'nosuch'; valid names: ")
    assert "canny" in str(err.value) and "sobel" in str(err.value)
    line = cli_error(capsys, "evaluate", "synthetic:1", "--pipelines", "gauss+nosuch+ncc")
    assert line.startswith("error: unknown edges plugin 'nosuch'; valid names: ")


class _NoApply:
    """A would-be filter with the wrong method name."""

    def run(self, image):
        return image


def test_plugin_lacking_its_role_method_is_named_when_registered_and_when_created():
    class Plug:
        @hookimpl
        def mlauvv_register(self, registrar):
            registrar.add("filters", "broken", _NoApply, "lacks apply")

    with pytest.raises(PluginError, match=r"'broken'.*lacks the role method 'apply'"):
        build_registries(load_entrypoints=False, extra_plugins=[("plug", Plug())])

    class Sneaky:
        @hookimpl
        def mlauvv_register(self, registrar):
            registrar.add("edges", "sneaky", lambda: object(), "returns a bare object")

    regs = build_registries(load_entrypoints=False, extra_plugins=[("sneaky", Sneaky())])
    with pytest.raises(PluginError, match=r"'sneaky'.*lacks the role method 'extract'"):
        regs.edges.create("sneaky")


def test_third_party_plugin_lacking_its_role_method_fails_the_cli_with_one_line(
    tmp_path, capsys, monkeypatch
):
    site = tmp_path / "site"
    (site / "noapply").mkdir(parents=True)
    (site / "noapply" / "__init__.py").write_text(
        textwrap.dedent(
            """
            from mlauvv import hookimpl

            class NoApply:
                def run(self, image):
                    return image

            @hookimpl
            def mlauvv_register(registrar):
                registrar.add("filters", "noapply", NoApply, "lacks apply")
            """
        )
    )
    dist = site / "noapply-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: noapply\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[mlauvv]\nnoapply = noapply\n")
    monkeypatch.syspath_prepend(str(site))
    reset_registries()  # the CLI builds them afresh and finds the plugin's entry point
    try:
        line = cli_error(capsys, "plugins")
    finally:
        monkeypatch.undo()
        reset_registries()  # later tests must not see the broken plugin
    assert "'noapply'" in line and "lacks the role method 'apply'" in line


# --- import: what detection cannot fix -------------------------------------------------------


def test_import_of_a_folder_without_frames_or_with_bad_options(tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    msg = rf"no frames found in {re.escape(str(empty))}"
    with pytest.raises(DataError, match=msg):
        import_flight(empty)
    assert re.search(msg, cli_error(capsys, "flight", "import", str(empty)))
    assert "is not a folder" in cli_error(capsys, "flight", "import", str(tmp_path / "nope"))
    cv2.imwrite(str(empty / "a.png"), np.zeros((8, 8), np.uint8))
    line = cli_error(capsys, "flight", "import", str(empty), "--poses", "missing.csv")
    assert "poses CSV not found: missing.csv" in line
    line = cli_error(capsys, "flight", "import", str(empty), "--sensor-mm", "wide")
    assert "--sensor-mm must be WIDTHxHEIGHT or WIDTH in mm, got 'wide'" in line
    with pytest.raises(InputError, match="--crs must look like EPSG:32617, got 'utm17'"):
        import_flight(empty, crs="utm17")
    (empty / "gps.csv").write_text("file,time,easting,northing,rel_alt\na.png,0,1,2,50\n")
    blocked = empty / "a.png" / "flight.toml"  # a folder that cannot be made: like read-only data
    line = cli_error(capsys, "flight", "import", str(empty), "--out", str(blocked))
    assert f"cannot write {blocked}: " in line and "--out" in line
