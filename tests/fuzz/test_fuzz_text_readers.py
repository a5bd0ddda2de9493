"""Manifests, poses CSVs and world files: generated and mutated inputs."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from fuzz.conftest import outcome
from fuzz.strategies import NASTY_TEXT, mutated_bytes
from mlauvv.datasets import load_flight, write_flight_folder
from mlauvv.datasets.manifest import read_manifest
from mlauvv.datasets.poses import read_poses_csv
from mlauvv.framework.core.georef import read_world_file
from test_flight_folder import tiny_flight


@pytest.fixture(scope="module")
def flight(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("flight") / "f"
    write_flight_folder(tiny_flight(np.random.default_rng(0)), out)
    return out


@pytest.fixture
def scratch(flight, tmp_path) -> Path:
    dst = tmp_path / "f"
    shutil.copytree(flight, dst)
    return dst


def test_mutated_manifests(scratch, flight, fuzz_settings):
    good = (flight / "flight.toml").read_bytes()

    @fuzz_settings
    @given(mutated_bytes(good))
    def run(data):
        (scratch / "flight.toml").write_bytes(data)
        if outcome("manifest", lambda: read_manifest(scratch)) == "valid":
            outcome("flight folder", lambda: load_flight(scratch))

    run()


TOML_KEYS = st.sampled_from(
    ["format", "version", "name", "crs", "glob", "files", "width", "height", "gray", "csv", "fx",
     "fy", "cx", "cy", "focal_mm", "sensor_width_mm", "sensor_height_mm", "image", "valid", "x"]
)  # fmt: skip
TOML_VALUES = st.one_of(
    st.integers(-(2**70), 2**70).map(str), st.floats(allow_nan=True).map(repr),
    NASTY_TEXT.map(lambda s: '"' + s.replace("\\", "").replace('"', "").replace("\x00", "") + '"'),
    st.sampled_from(["true", "[]", "[1, 2]", '["a"]', "{}", "[[[[[[]]]]]]", "1979-05-27"]),
)  # fmt: skip


@st.composite
def manifests(draw) -> str:
    lines = []
    for section in draw(st.lists(st.sampled_from(["", "frames", "poses", "camera", "reference",
                                                  "metadata", "other"]), max_size=6)):  # fmt: skip
        if section:
            lines.append(f"[{section}]")
        for _ in range(draw(st.integers(0, 5))):
            lines.append(f"{draw(TOML_KEYS)} = {draw(TOML_VALUES)}")
    return "\n".join(lines) + "\n"


def test_generated_manifests(scratch, fuzz_settings):
    @fuzz_settings
    @given(manifests())
    def run(text):
        (scratch / "flight.toml").write_text(text)
        outcome("manifest", lambda: read_manifest(scratch))

    run()


CELLS = st.one_of(
    NASTY_TEXT, st.floats(allow_nan=True).map(repr), st.integers(-(2**70), 2**70).map(str),
    st.sampled_from(["1718000000", "1718000000123", "1718000000123456789", "60000", "1e9"]),
)  # fmt: skip


def test_mutated_poses(scratch, flight, fuzz_settings):
    good = (flight / "poses.csv").read_text().splitlines()
    header = good[0].split(",")

    @fuzz_settings
    @given(st.data())
    def run(data):
        lines = [line.split(",") for line in good]
        for _ in range(data.draw(st.integers(1, 4))):
            r = data.draw(st.integers(0, len(lines) - 1))
            c = data.draw(st.integers(0, len(header) - 1))
            if c < len(lines[r]):
                lines[r][c] = data.draw(CELLS).replace(",", ";").replace("\n", " ")
        text = "\n".join(",".join(x) for x in lines) + "\n"
        if data.draw(st.booleans()):
            text = data.draw(mutated_bytes(text.encode())).decode("latin-1")
        (scratch / "poses.csv").write_text(text, encoding="latin-1")
        outcome("poses CSV", lambda: read_poses_csv(scratch / "poses.csv"))
        outcome("flight folder", lambda: load_flight(scratch))

    run()


def test_generated_world_files(tmp_path, fuzz_settings):
    p = tmp_path / "ref.pgw"

    @fuzz_settings
    @given(st.lists(CELLS, max_size=9), st.sampled_from(["\n", "\r\n", " ", "\t"]))
    def run(values, sep):
        p.write_text(sep.join(v.replace("\n", " ") for v in values), encoding="utf-8",
                     errors="replace")  # fmt: skip
        outcome("world file", lambda: read_world_file(p))

    run()


def test_random_bytes_as_text_files(tmp_path, fuzz_settings):
    @fuzz_settings
    @given(st.binary(max_size=300))
    def run(data):
        for name, what, read in (("flight.toml", "manifest", read_manifest),
                                 ("poses.csv", "poses CSV", read_poses_csv),
                                 ("x.pgw", "world file", read_world_file)):  # fmt: skip
            p = tmp_path / name
            p.write_bytes(data)
            outcome(what, lambda p=p, read=read: read(p))

    run()
