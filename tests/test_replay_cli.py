"""``mlauvv replay`` and ``mlauvv sweep-q`` on runs recorded by driving the navigator."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from mlauvv.cli import main
from mlauvv.cli.replay_cmd import sweep, sweep_values
from mlauvv.framework.core.metrics import ErrorStats
from mlauvv.framework.navigation.replay import refuse_run
from mlauvv.framework.runlog.writer import RecordingWarning, RunWriter, read_run
from recording_helpers import fly_and_record, line_flight


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("replay") / "run.mcap"
    steps = fly_and_record(path, line_flight(8), chunk_size=1024)
    return path, steps


def cli(capsys, *args) -> tuple[int, str, str]:
    code = main([str(a) for a in args])
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def _row(out: str, label: str) -> list[str]:
    line = next(ln for ln in out.splitlines() if label in ln)
    return re.findall(r"\d+\.\d+", line.split(label, 1)[1])


def test_replay_without_options_rescores_the_log(capsys, run_file):
    path, steps = run_file
    code, out, err = cli(capsys, "replay", path)
    assert code == 0, err
    assert "8 frames" in out and "VO alone" in out and "CV alone" in out
    truth = np.array([s.truth for s in steps])
    fused = ErrorStats.of(np.array([s.estimate for s in steps]), truth)
    assert _row(out, "logged: nextpf")[1:4] == [
        f"{fused.mean:.2f}",
        f"{fused.median:.2f}",
        f"{fused.max:.2f}",
    ]
    assert "replayed" not in out
    q1 = ErrorStats.of(refuse_run(read_run(path), params={"q": 1.0}), truth)
    assert _row(out, "nextpf q=1 (re-fused)")[0] == f"{q1.mean:.2f}"


def test_replay_with_the_logged_seed_says_it_reproduces_exactly(capsys, run_file):
    path, _ = run_file
    code, out, _ = cli(capsys, "replay", path, "--seed", 3)
    assert code == 0
    assert "reproduces the logged estimates exactly" in out


def test_replay_with_other_parameters_adds_a_row(capsys, run_file):
    path, _ = run_file
    code, out, err = cli(capsys, "replay", path, "--q", 1.5, "--particles", 300)
    assert code == 0, err
    assert "replayed: nextpf(q=1.5, n_particles=300) seed 3" in out
    run = read_run(path)
    est = refuse_run(run, params={"q": 1.5, "n_particles": 300})
    mean = ErrorStats.of(est, run.truth).mean
    assert _row(out, "replayed: nextpf")[1] == f"{mean:.2f}"
    code, out, _ = cli(capsys, "replay", path, "--fuser", "kalman")
    assert code == 0 and "replayed: kalman seed 3" in out
    code, out, _ = cli(capsys, "replay", path, "--gate-chi2", 0)
    assert code == 0 and "seed 3 gate off" in out
    est = refuse_run(run, gate_chi2=None)
    assert _row(out, "gate off")[0] == f"{ErrorStats.of(est, run.truth).mean:.2f}"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--q", "3"], "q must be in [0, 3)"),
        (["--fuser", "kalman", "--q", "2"], "--q applies to the 'nextpf' fuser"),
        (["--fuser", "kalman", "--particles", "9"], "--particles applies to particle"),
        (["--particles", "1"], "--particles must be >= 2"),
        (["--fuser", "magic"], "unknown fusers plugin 'magic'"),
        (["--gate-chi2", "-1"], "--gate-chi2 must be >= 0"),
    ],
)
def test_replay_refuses_bad_options(capsys, run_file, args, message):
    path, _ = run_file
    code, _, err = cli(capsys, "replay", path, *args)
    assert code == 2
    assert message in " ".join(err.split())


def test_replay_of_files_that_are_not_runs(capsys, tmp_path):
    text = tmp_path / "poses.csv"
    text.write_text("a,b\n1,2\n")
    code, _, err = cli(capsys, "replay", text)
    assert code == 2 and "poses.csv: not an MCAP file" in " ".join(err.split())
    empty = tmp_path / "empty.mcap"
    with RunWriter(empty, metadata={"seed": 0}):
        pass
    code, _, err = cli(capsys, "replay", empty)
    assert code == 2 and "no complete frame" in err


def test_replay_of_a_single_frame_run(capsys, tmp_path):
    path = tmp_path / "one.mcap"
    fly_and_record(path, line_flight(1))
    code, out, err = cli(capsys, "replay", path, "--seed", 3)
    assert code == 0, err
    assert "1 frames" in out and "reproduces the logged estimates exactly" in out


def test_replay_of_a_truncated_run_warns_and_scores_what_is_left(capsys, run_file, tmp_path):
    path, _ = run_file
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[: int(path.stat().st_size * 0.7)])
    with pytest.warns(RecordingWarning, match="cut.mcap"):
        code, out, err = cli(capsys, "replay", cut, "--seed", 3)
    assert code == 0, err
    assert "(truncated)" in out and "reproduces the logged estimates exactly" in out


def test_sweep_q_prints_best_q_and_plots(capsys, run_file, tmp_path):
    path, _ = run_file
    png = tmp_path / "sweep.png"
    code, out, err = cli(capsys, "sweep-q", path, "--n", 6, "--plot", png)
    assert code == 0, err
    run = read_run(path)
    qs = sweep_values(6)
    np.testing.assert_allclose(qs, [0.25, 0.75, 1.25, 1.75, 2.25, 2.75])
    errs = sweep(run, qs)
    best = int(np.argmin(errs))
    assert f"best q* = {qs[best]:.3f}: mean error {errs[best]:.3f} m" in out
    at1 = ErrorStats.of(refuse_run(run, params={"q": 1.0}), run.truth).mean
    assert f"q = 1 (Gaussian PF): mean error {at1:.3f} m" in out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_sweep_q_refuses_bad_input(capsys, run_file, tmp_path):
    path, steps = run_file
    code, _, err = cli(capsys, "sweep-q", path, "--n", 0)
    assert code == 2 and "--n must be in [1, 10000]" in err
    blind = tmp_path / "blind.mcap"
    with RunWriter(blind, metadata=read_run(path).metadata) as w:
        for i, s in enumerate(steps):
            w.write_step(i, None, dataclasses.replace(s, truth=None), start=steps[0].truth)
    code, _, err = cli(capsys, "sweep-q", blind, "--n", 3)
    assert code == 2 and "no ground truth" in err


def test_sweep_q_keeps_an_existing_plot_without_force(capsys, run_file, tmp_path):
    path, _ = run_file
    png = tmp_path / "old.png"
    png.write_bytes(b"keep me")
    code, _, err = cli(capsys, "sweep-q", path, "--n", 3, "--plot", png)
    assert code == 2 and "--force" in err and str(png) in err
    assert png.read_bytes() == b"keep me"
    code, _, err = cli(capsys, "sweep-q", path, "--n", 3, "--plot", png, "--force")
    assert code == 0, err
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
