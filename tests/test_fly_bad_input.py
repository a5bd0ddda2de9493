"""Issue #11's bad input through ``mlauvv fly``: each flies, or fails with one line naming the cause.

Covered elsewhere: a flight with no heading column and one with empty heading cells fly
(tests/test_navigation_state.py, API and CLI), a reference with no texture is one line (same
file), and the navigator's own errors for the cases below (same file). Here: the command line.
"""

from __future__ import annotations

import csv
from pathlib import Path

import cv2
import numpy as np
import pytest

from cli_helpers import one_error_line as one_line_error
from mlauvv.cli import main
from mlauvv.datasets.folder import load_flight, write_flight_folder
from mlauvv.datasets.synthetic import render_flight
from mlauvv.framework.runlog.writer import read_run


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    """A 3-frame synthetic flight folder (60 m, a 43 x 35 m footprint, 0.5 m/px reference)."""
    out = tmp_path_factory.mktemp("flight") / "f"
    write_flight_folder(render_flight(seed=3, preset="small", n_frames=3), out)
    return out


def copy_with_reference(src: Path, dst: Path, half_w: float, half_h: float) -> tuple[int, int]:
    """``src`` copied to ``dst`` with its reference cropped to ``2 half_w x 2 half_h`` metres
    around the track's centre (world file rewritten); the crop's ``(width, height)`` in px."""
    import shutil

    shutil.copytree(src, dst)
    ref = load_flight(dst).reference
    g, t = ref.gsd, ref.transform
    centre = load_flight(dst).positions().mean(axis=0)
    west0, north0 = t[4] - g / 2, t[5] + g / 2
    c0 = int((centre[0] - half_w - west0) / g)
    r0 = int((north0 - centre[1] - half_h) / g)
    w, h = round(2 * half_w / g), round(2 * half_h / g)
    png = dst / "reference" / "reference.png"
    img = cv2.imread(str(png), cv2.IMREAD_UNCHANGED)
    cv2.imwrite(str(png), img[r0 : r0 + h, c0 : c0 + w])
    west, north = west0 + c0 * g, north0 - r0 * g
    world = (g, 0.0, 0.0, -g, west + g / 2, north - g / 2)
    png.with_suffix(".pgw").write_text("\n".join(repr(v) for v in world) + "\n")
    return w, h


def test_a_frame_whose_footprint_exceeds_the_whole_reference_is_one_line(folder, tmp_path, capsys):
    copy_with_reference(folder, tmp_path / "tiny", 20.0, 15.0)  # 40 x 30 m < 43 x 35 m
    line = one_line_error(capsys, ["fly", tmp_path / "tiny", "--out", tmp_path / "r.mcap"])
    assert "frame 0" in line and "more than the whole 40 x 30 m reference" in line
    assert "reference.png" in line
    assert not (tmp_path / "r.mcap").exists()


@pytest.mark.parametrize("window", [None, "5000"])
def test_a_reference_smaller_than_the_search_window_flies_with_the_window_clipped(
    folder, tmp_path, capsys, window
):
    # An 80 x 64 m reference: the state's window (footprint + margins) and a forced 5 km one
    # both exceed it; every fix searches the whole reference instead.
    w, h = copy_with_reference(folder, tmp_path / "small", 40.0, 32.0)
    run = tmp_path / "run.mcap"
    extra = [] if window is None else ["--window-m", window]
    argv = ["fly", tmp_path / "small", "--particles", "300", "--out", run, *extra]
    assert main([str(a) for a in argv]) == 0, capsys.readouterr().err
    log = read_run(run)
    assert len(log) == 3
    assert all(f.valid for f in log.fixes), [f.reason for f in log.fixes]
    boxes = np.array([f.extras["window"] for f in log.fixes])  # x0, y0, x1, y1 (px)
    assert np.all(boxes[:, :2] >= 0) and np.all(boxes[:, 2] <= w) and np.all(boxes[:, 3] <= h)
    if window is not None:
        assert np.all(boxes == [0, 0, w, h])  # the forced window is the whole reference
    else:  # the state's window (80 m, clipped at the reference's longer side) spans its height
        assert np.all(boxes[:, 3] - boxes[:, 1] == h)
    err = np.hypot(*(log.estimate - log.truth).T)
    assert np.all(err < 5.0), err


def test_a_nan_heading_cell_is_one_line_naming_line_column_and_the_way_out(
    folder, tmp_path, capsys
):
    import shutil

    shutil.copytree(folder, tmp_path / "nan")
    poses = tmp_path / "nan" / "poses.csv"
    rows = list(csv.reader(poses.open()))
    rows[2][rows[0].index("heading")] = "NaN"
    with poses.open("w", newline="") as fh:
        csv.writer(fh).writerows(rows)
    line = one_line_error(capsys, ["fly", tmp_path / "nan", "--out", tmp_path / "r.mcap"])
    assert "poses.csv line 3, column 'heading': 'NaN' is not a finite number" in line
    assert "leave the cell empty where the heading is unknown" in line
    # The way out works: the same flight with that cell empty flies.
    rows[2][rows[0].index("heading")] = ""
    with poses.open("w", newline="") as fh:
        csv.writer(fh).writerows(rows)
    argv = ["fly", tmp_path / "nan", "--particles", "300", "--out", tmp_path / "r.mcap"]
    assert main([str(a) for a in argv]) == 0
    assert load_flight(tmp_path / "nan").records[1].heading is None


def test_a_turned_footprint_larger_than_the_reference_flies_and_the_log_says_why_no_fix(
    folder, tmp_path, capsys
):
    # A 60 x 40 m reference holds the 43 x 35 m footprint north-up, not turned to the flight's
    # heading (about 286 deg): the run completes on VO and every frame says why it has no fix.
    copy_with_reference(folder, tmp_path / "narrow", 30.0, 20.0)
    run = tmp_path / "run.mcap"
    argv = ["fly", tmp_path / "narrow", "--particles", "300", "--out", run]
    assert main([str(a) for a in argv]) == 0, capsys.readouterr().err
    out = capsys.readouterr().out
    assert "frames without a CV fix: 3" in out
    log = read_run(run)
    assert len(log) == 3 and not any(f.valid for f in log.fixes)
    assert all("larger than the whole reference" in f.reason for f in log.fixes)
