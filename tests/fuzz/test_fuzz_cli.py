"""The commands on fuzzed files and options: exit 0, or exit 2 with exactly one line on stderr;
and the crafted files of issue #14 as regression cases through the real CLI."""

from __future__ import annotations

import json
import shutil
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from fuzz.conftest import STATS
from fuzz.strategies import NASTY_TEXT, mutated_bytes
from mlauvv.cli import main
from mlauvv.datasets import write_flight_folder
from recording_helpers import fly_and_record, line_flight
from test_flight_folder import tiny_flight
from test_runlog_validation import rewrite


def answer(capsys, argv: list[str], what: str) -> int:
    """Run the CLI; exit 0, or 2 with one line. Anything else (a traceback) fails."""
    STATS[f"{what}: tried"] += 1
    code = main(argv)
    err = capsys.readouterr().err.strip()
    assert code in (0, 2), (code, err)
    if code == 2:
        lines = [ln for ln in err.splitlines() if not ln.startswith("warning:")]
        assert len(lines) == 1 and lines[0].startswith("error: "), err
        STATS[f"{what}: refused"] += 1
    else:
        STATS[f"{what}: valid"] += 1
    return code


@pytest.fixture(scope="module")
def flight(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("flight") / "f"
    write_flight_folder(tiny_flight(np.random.default_rng(0)), out)
    return out


@pytest.fixture(scope="module")
def run_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("run") / "run.mcap"
    fly_and_record(path, line_flight(4))
    return path


def test_replay_of_mutated_logs(run_file, tmp_path, capsys, fuzz_settings):
    good = run_file.read_bytes()
    p = tmp_path / "bad.mcap"

    @fuzz_settings
    @given(mutated_bytes(good, max_ops=5))
    def run(data):
        p.write_bytes(data)
        answer(capsys, ["replay", str(p)], "cli replay")

    run()


def test_flight_info_of_mutated_folders(flight, tmp_path, capsys, fuzz_settings):
    scratch = tmp_path / "f"
    shutil.copytree(flight, scratch)
    files = ["flight.toml", "poses.csv", "reference/reference.pgw", "frames/000000.png"]
    good = {f: (flight / f).read_bytes() for f in files}

    @fuzz_settings
    @given(st.sampled_from(files), st.data())
    def run(name, data):
        for f, b in good.items():
            (scratch / f).write_bytes(b)
        (scratch / name).write_bytes(data.draw(mutated_bytes(good[name])))
        answer(capsys, ["flight", "info", str(scratch)], "cli flight")

    run()


OPTION_VALUES = st.one_of(NASTY_TEXT, st.integers(-(2**70), 2**70).map(str),
                          st.floats(allow_nan=True).map(repr))  # fmt: skip


def test_fly_with_fuzzed_options(tmp_path, capsys, fuzz_settings):
    options = st.sampled_from(
        [
            "--particles",
            "--q",
            "--gate-chi2",
            "--window-m",
            "--seed",
            "--min-confidence",
            "--vo",
            "--fuser",
            "--selector",
        ]
    )

    @fuzz_settings
    @given(options, OPTION_VALUES)
    def run(option, value):
        if value.startswith("-"):
            value = " " + value  # a value, not another option, for the parser
        answer(capsys, ["fly", "synthetic:1:small:2", option, value], "cli fly")

    run()


# ------------------------------------------------------------------ regression cases of #14


def png_header(w: int, h: int) -> bytes:
    chunk = b"IHDR" + struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n" + struct.pack(">I", 13) + chunk + struct.pack(">I", zlib.crc32(chunk))
    )


@pytest.mark.parametrize(
    ("crafted", "words"),
    [
        ("png-100k", "100000x100000"),
        ("fx-1e308", "fx = 1e+308 is not plausible"),
        ("altitude-60km", "60000 m above ground is not plausible"),
        ("toml-deep", "nested 3000 deep"),
        ("times-mixed-zones", "mix those with a time zone and those without"),
    ],
)
def test_crafted_flights_of_the_issue_are_one_line(flight, tmp_path, capsys, crafted, words):
    f = tmp_path / "f"
    shutil.copytree(flight, f)
    m, poses = f / "flight.toml", f / "poses.csv"
    if crafted == "png-100k":
        (f / "frames" / "000001.png").write_bytes(png_header(100_000, 100_000) + bytes(64))
        argv = ["flight", "info", str(f)]
    else:
        if crafted == "fx-1e308":
            m.write_text(m.read_text().replace("fx = 400.0", "fx = 1e308"))
        elif crafted == "altitude-60km":
            lines = poses.read_text().splitlines()
            col = lines[0].split(",").index("altitude")
            cells = lines[1].split(",")
            cells[col] = "60000"
            poses.write_text("\n".join([lines[0], ",".join(cells), *lines[2:]]) + "\n")
        elif crafted == "toml-deep":
            m.write_text(m.read_text() + "\n[metadata]\nx = " + "[" * 3000 + "]" * 3000 + "\n")
        else:
            lines = poses.read_text().splitlines()
            col = lines[0].split(",").index("time")
            out = [lines[0]]
            for i, line in enumerate(lines[1:]):
                cells = line.split(",")
                cells[col] = f"2024-06-10T09:30:0{i}" + ("+02:00" if i % 2 else "")
                out.append(",".join(cells))
            poses.write_text("\n".join(out) + "\n")
        argv = ["fly", str(f), "--out", str(tmp_path / "run.mcap")]
    STATS["cli crafted: tried"] += 1
    code = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and words in err[0], err
    STATS["cli crafted: refused"] += 1
    assert not (tmp_path / "run.mcap").exists()


@pytest.mark.parametrize(
    ("key", "value", "words"),
    [
        ("fuser", {"name": "nextpf", "params": {"n_particles": 10**12}}, "n_particles is 1000000000000"),
        ("fuser", {"name": "nextpf", "params": {"n_particles": 30_000_000}}, "n_particles is 30000000"),
        ("fuser", ["nextpf"], "fuser: ['nextpf'] is not of type 'object'"),
        ("navigator", "fast", "navigator: 'fast' is not of type 'object'"),
        ("seed", -3, "seed: -3 is less than the minimum of 0"),
    ],
)  # fmt: skip
def test_crafted_run_logs_of_the_issue_are_one_line(run_file, tmp_path, capsys, key, value, words):
    bad = rewrite(run_file, tmp_path / "bad.mcap",
                  metadata=lambda md: {**md, key: json.dumps(value)})  # fmt: skip
    for cmd in (["replay", str(bad)], ["sweep-q", str(bad), "--n", "3"]):
        STATS["cli crafted: tried"] += 1
        assert main(cmd) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and words in err[0], err
        STATS["cli crafted: refused"] += 1
