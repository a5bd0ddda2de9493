"""Outputs never clobber: temp file + rename, --force, inputs refused, locks (issue #14, item 1)."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

from mlauvv.cli import main
from mlauvv.datasets import write_flight_folder
from mlauvv.datasets.flightsource import parse_flight_source
from mlauvv.errors import ConfigError, RecordingError
from mlauvv.framework.core import safeio
from mlauvv.framework.runlog.reader import read_run
from mlauvv.framework.runlog.writer import RunWriter

FLIGHT = "synthetic:1:small:6"


def digest(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith((".part", ".lock")))


@pytest.fixture(scope="module")
def flight_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("flight") / "f"
    write_flight_folder(parse_flight_source(FLIGHT).open(), out)
    return out


def test_an_existing_output_needs_force_and_is_kept_without_it(tmp_path, capsys):
    run = tmp_path / "run.mcap"
    assert main(["fly", FLIGHT, "--particles", "100", "--out", str(run)]) == 0
    before = digest(run)
    capsys.readouterr()
    assert main(["fly", FLIGHT, "--particles", "100", "--seed", "1", "--out", str(run)]) == 2
    err = capsys.readouterr().err
    assert f"--out {run} exists; pass --force" in err
    assert digest(run) == before
    assert main(["fly", FLIGHT, "--particles", "100", "--seed", "1", "--out", str(run),
                 "--force"]) == 0  # fmt: skip
    assert digest(run) != before and read_run(run).seed == 1
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize(
    ("target", "culprit"),
    [
        ("poses.csv", "poses.csv"),
        ("flight.toml", "flight.toml"),
        ("frames/000000.png", "000000.png"),
        # the default plot beside it would be reference.png, the orthophoto
        ("reference/reference.mcap", "reference.png"),
        ("reference/reference.pgw", "reference.pgw"),
    ],
)
def test_an_output_that_is_an_input_is_refused_up_front_even_with_force(
    flight_dir, target, culprit, capsys
):
    before = {p: digest(p) for p in flight_dir.rglob("*") if p.is_file()}
    code = main(["fly", str(flight_dir), "--out", str(flight_dir / target), "--force"])
    assert code == 2
    err = capsys.readouterr().err
    assert "one of this run's inputs" in err and culprit in err
    assert {p: digest(p) for p in flight_dir.rglob("*") if p.is_file()} == before


def test_an_input_reached_through_a_link_is_refused(flight_dir, tmp_path):
    link = tmp_path / "alias.csv"
    link.symlink_to(flight_dir / "poses.csv")
    with pytest.raises(ConfigError, match="inputs"):
        safeio.check_outputs({"--out": link}, inputs=[flight_dir / "poses.csv"], force=True)


def test_two_outputs_of_one_run_cannot_share_a_file(tmp_path, capsys):
    # --out run.png puts the default plot (beside --out, .png) on the run log itself.
    assert main(["fly", FLIGHT, "--out", str(tmp_path / "run.png")]) == 2
    assert "two outputs cannot share a file" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_a_failed_run_leaves_the_previous_file_and_no_temporary(tmp_path):
    run = tmp_path / "run.mcap"
    run.write_bytes(b"the previous good log")
    with pytest.raises(RuntimeError, match="boom"):
        with RunWriter(run, metadata={"seed": 0}) as w:
            assert w._out.tmp.exists() and w._out.tmp.parent == tmp_path
            raise RuntimeError("boom")
    assert run.read_bytes() == b"the previous good log"
    assert leftovers(tmp_path) == []


def test_a_write_error_without_a_file_name_names_the_output(tmp_path):
    run = tmp_path / "run.mcap"
    with pytest.raises(RecordingError, match=r"run\.mcap: No space left"):
        with RunWriter(run, metadata={"seed": 0}):
            raise OSError(28, "No space left on device")
    assert not run.exists() and leftovers(tmp_path) == []


def test_a_second_process_cannot_claim_an_output_being_written(tmp_path, capsys):
    run = tmp_path / "run.mcap"
    holder = subprocess.Popen(
        [sys.executable, "-c", "import time; time.sleep(60)"], stdout=subprocess.DEVNULL
    )
    try:
        (tmp_path / "run.mcap.lock").write_text(str(holder.pid))
        assert main(["fly", FLIGHT, "--out", str(run)]) == 2
        err = capsys.readouterr().err
        assert f"being written by another run (process {holder.pid}" in err
        assert not run.exists()
    finally:
        holder.kill()
        holder.wait()
    # The holder is gone: its lock is stale and taken over.
    assert main(["fly", FLIGHT, "--particles", "100", "--out", str(run)]) == 0
    assert run.exists() and leftovers(tmp_path) == []


def test_claims_inside_one_process_nest(tmp_path):
    t = tmp_path / "a.csv"
    with safeio.claim_outputs([t]):
        with safeio.atomic_path(t) as tmp:
            tmp.write_text("x")
        assert (tmp_path / "a.csv.lock").exists()
    assert t.read_text() == "x" and leftovers(tmp_path) == []


def test_mlp_train_needs_an_out_and_never_writes_the_shipped_weights(tmp_path, capsys):
    from mlauvv.backends.weights import shipped_weights_path

    shipped = Path(shipped_weights_path())
    before = digest(shipped)
    assert main(["mlp", "train", "--hidden", "4", "--max-epochs", "2"]) == 2
    assert "--out" in capsys.readouterr().err
    assert main(["mlp", "train", "--hidden", "4", "--max-epochs", "2", "--out", str(shipped),
                 "--force"]) == 2  # fmt: skip
    assert "shipped" in capsys.readouterr().err
    assert digest(shipped) == before


def test_atomic_path_keeps_the_target_when_the_writer_fails(tmp_path):
    t = tmp_path / "table.csv"
    t.write_text("old")
    with pytest.raises(ValueError):
        with safeio.atomic_path(t) as tmp:
            tmp.write_text("half")
            raise ValueError
    assert t.read_text() == "old" and leftovers(tmp_path) == []
    assert os.listdir(tmp_path) == ["table.csv"]
