"""SIGINT, SIGTERM and SIGKILL sent to the real CLI at several moments (issue #14, item 2).

Each run is a subprocess of ``mlauvv``; the test waits for a moment visible on disk (the
output's lock, its temporary file, a number of frames written) and then signals. What is left
is checked: exit 130/143 and one line naming what was kept, a complete MCAP (with summary) that
``read_run`` opens without a warning, no temporary or lock file, and a previous file untouched.
SIGKILL cannot be caught: the temporary file stays and reads back up to its last complete frame.
"""

from __future__ import annotations

import hashlib
import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest
from mcap.reader import make_reader

from mlauvv.framework.runlog.reader import RecordingWarning, read_run

SRC = Path(__file__).resolve().parents[1] / "src"
FLIGHT = "synthetic:1:small:170"
pytestmark = pytest.mark.skipif(os.name != "posix", reason="POSIX signals")


def start(args: list[str], tmp: Path) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": f"{SRC}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    return subprocess.Popen(
        [sys.executable, "-c", "import sys; from mlauvv.cli import main; sys.exit(main())", *args],
        env=env,
        stdout=open(tmp / "stdout.txt", "w"),  # closed with the process
        stderr=open(tmp / "stderr.txt", "w"),
        cwd=tmp,
    )


def wait_for(proc: subprocess.Popen, ready, timeout: float = 240.0) -> None:
    t0 = time.monotonic()
    while not ready():
        if proc.poll() is not None:
            pytest.fail(f"the run ended (rc {proc.returncode}) before the moment to signal")
        if time.monotonic() - t0 > timeout:
            proc.kill()
            pytest.fail("the moment to signal never came")
        time.sleep(0.05)


def part_files(folder: Path) -> list[Path]:
    return sorted(folder.glob(".*.part"))


def frames_written(folder: Path) -> int:
    """Complete frames in the temporary run log (each frame ends its own MCAP chunk)."""
    parts = part_files(folder)
    return _count(parts[0]) if parts else -1


def _count(p: Path) -> int:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            return len(read_run(p))
        except Exception:  # being written; not readable yet
            return 0


MOMENTS = {
    # the output is claimed (flight loaded) but no frame is flown yet
    "claimed": lambda d: (d / "run.mcap.lock").exists(),
    "first frames": lambda d: frames_written(d) >= 1,
    "mid-run": lambda d: frames_written(d) >= 25,
}


def digest(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


@pytest.mark.parametrize("moment", list(MOMENTS))
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_sigint_and_sigterm_keep_a_complete_log_and_say_where(tmp_path, sig, moment):
    proc = start(["fly", FLIGHT, "--particles", "200", "--out", "run.mcap"], tmp_path)
    wait_for(proc, lambda: MOMENTS[moment](tmp_path))
    proc.send_signal(sig)
    rc = proc.wait(timeout=240)
    err = (tmp_path / "stderr.txt").read_text()
    assert rc == 128 + sig, err
    assert "Traceback" not in err
    last = err.strip().splitlines()[-1]
    name = signal.Signals(sig).name
    assert last.startswith(f"interrupted by {name}: stopped after frame "), last
    n = int(last.split("stopped after frame ")[1].split()[0])
    assert f"kept run log run.mcap ({n} complete frames, readable)" in last
    with warnings.catch_warnings():
        warnings.simplefilter("error", RecordingWarning)
        run = read_run(tmp_path / "run.mcap")
    assert len(run) == n and not run.truncated and 1 <= n < 170
    with open(tmp_path / "run.mcap", "rb") as fh:
        assert make_reader(fh).get_summary() is not None  # closed with its summary
    assert (tmp_path / "run.png").exists()
    assert part_files(tmp_path) == [] and list(tmp_path.glob("*.lock")) == []


def test_an_interrupted_run_over_an_existing_log_keeps_both(tmp_path):
    old = tmp_path / "run.mcap"
    old.write_bytes(b"a previous run")
    proc = start(["fly", FLIGHT, "--out", "run.mcap", "--force"], tmp_path)
    wait_for(proc, lambda: frames_written(tmp_path) >= 3)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=240) == 130
    assert old.read_bytes() == b"a previous run"
    last = (tmp_path / "stderr.txt").read_text().strip().splitlines()[-1]
    assert "kept run log run.interrupted.mcap" in last
    assert len(read_run(tmp_path / "run.interrupted.mcap")) >= 3


def test_a_second_signal_stops_at_once_and_still_closes_the_log(tmp_path):
    proc = start(["fly", FLIGHT, "--out", "run.mcap"], tmp_path)
    wait_for(proc, lambda: frames_written(tmp_path) >= 2)
    proc.send_signal(signal.SIGINT)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=240) == 130
    err = (tmp_path / "stderr.txt").read_text()
    assert "Traceback" not in err
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RecordingWarning)
        assert len(read_run(tmp_path / "run.mcap")) >= 2
    assert part_files(tmp_path) == []


def test_sigkill_leaves_a_temporary_file_that_reads_back_and_the_old_log(tmp_path):
    old = tmp_path / "run.mcap"
    old.write_bytes(b"a previous run")
    before = digest(old)
    proc = start(["fly", FLIGHT, "--out", "run.mcap", "--force"], tmp_path)
    wait_for(proc, lambda: frames_written(tmp_path) >= 10)
    proc.kill()
    assert proc.wait(timeout=60) == -signal.SIGKILL
    assert digest(old) == before
    (part,) = part_files(tmp_path)
    with pytest.warns(RecordingWarning, match="recovered"):
        run = read_run(part)
    assert len(run) >= 10 and run.truncated
    # Every frame flushed before the kill is there, in order.
    assert run.seqs == list(range(len(run)))
    # The killed run's lock is stale: the next run takes it over and says where the partial
    # file is; that file stays.
    assert main_ok(["fly", "synthetic:1:small:4", "--out", "run.mcap", "--force"], tmp_path)
    err = (tmp_path / "stderr.txt").read_text()
    assert f"warning: run.mcap: a run (process {proc.pid}) was killed" in err
    assert f"partial output is kept as .run.mcap.{proc.pid}.part" in err
    assert part.exists() and len(read_run(tmp_path / "run.mcap")) == 4


def main_ok(args: list[str], tmp: Path) -> bool:
    proc = start(args, tmp)
    return proc.wait(timeout=240) == 0


@pytest.mark.parametrize(
    ("args", "ready", "what"),
    [
        (
            ["evaluate", "synthetic:1:small:170", "-p", "paper", "--workers", "1",
             "--batch-size", "4", "--out", "t.csv"],
            lambda d: (d / "t.csv.lock").exists(),
            "kept table t.csv",
        ),
        (
            ["flight", "render", "--frames", "1443", "--out", "f"],
            lambda d: len(list(d.glob(".f.*.part/frames/*.png"))) >= 3,
            "kept flight f/flight.toml",
        ),
        (
            ["land", "synthetic:frames=60", "--quiet", "--out", "l.mcap"],
            lambda d: (d / "l.mcap.lock").exists(),
            "kept log l.mcap",
        ),
    ],
    ids=["evaluate", "flight-render", "land"],
)  # fmt: skip
def test_other_commands_stop_after_a_whole_frame_and_keep_it(tmp_path, args, ready, what):
    # Each job runs for several seconds even on a fast machine, so the signal lands mid-run.
    proc = start(args, tmp_path)
    wait_for(proc, lambda: ready(tmp_path))
    time.sleep(0.5)
    proc.send_signal(signal.SIGTERM)
    rc = proc.wait(timeout=240)
    err = (tmp_path / "stderr.txt").read_text()
    assert rc == 143, err
    assert "Traceback" not in err
    assert what in err.strip().splitlines()[-1]
    assert part_files(tmp_path) == [] and list(tmp_path.glob("*.lock")) == []
    if args[0] == "evaluate":
        from mlauvv.framework.evaluation.performance import PerformanceTable

        t = PerformanceTable.load_csv(tmp_path / "t.csv")
        assert len(t) >= 1 and len(t) < 170 * 9
    elif args[0] == "flight":
        from mlauvv.datasets import load_flight

        fl = load_flight(tmp_path / "f")
        assert 3 <= len(fl.records) < 1443
        assert fl[len(fl.records) - 1].image is not None
    else:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            with open(tmp_path / "l.mcap", "rb") as fh:
                assert make_reader(fh).get_summary() is not None
