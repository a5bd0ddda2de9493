"""``mlauvv evaluate``: a flight folder in, the paper's Table 1 out, the PerformanceTable saved;
the same table as the library call whatever the options say about parallelism."""

from __future__ import annotations

import csv
import dataclasses
import re

import pytest

from mlauvv.cli import main
from mlauvv.datasets.folder import load_flight, write_flight_folder
from mlauvv.datasets.synthetic import render_flight
from mlauvv.framework.evaluation.evaluate import evaluate_flight
from mlauvv.framework.evaluation.performance import COLUMNS, PerformanceTable

PIPES = ["none+canny+ncc", "average+sobel+ncc"]


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """Six frames spread over the small synthetic flight (more than one land-cover class)."""
    fl = render_flight(seed=0, preset="small")
    picked = fl.records[:: len(fl) // 6][:6]
    assert len({r.label for r in picked}) > 1
    out = tmp_path_factory.mktemp("flight")
    write_flight_folder(fl.with_records(picked), out)
    return out


def evaluate(capsys, *args: str) -> tuple[int, str, str]:
    code = main(["evaluate", *map(str, args)])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def run_table(capsys, folder, tmp_path, *options: str) -> PerformanceTable:
    out = tmp_path / "table.csv"
    code, _, err = evaluate(
        capsys, folder, "-p", ",".join(PIPES), "--out", out, "--force", *options
    )
    assert code == 0, err
    return PerformanceTable.load_csv(out)


def test_prints_table_1_and_writes_the_performance_table(capsys, folder, tmp_path):
    out = tmp_path / "perf.csv"
    code, stdout, err = evaluate(
        capsys, folder, "-p", ",".join(PIPES), "--out", out, "--workers", "1", "--seed", "3"
    )
    assert code == 0, err
    flight = load_flight(folder)
    classes = {r.label for r in flight.records}
    lines = stdout.splitlines()
    header = lines[: next(i for i, line in enumerate(lines) if line.startswith("┡"))]

    def column(text: str) -> int:  # header cells span lines; their columns line up
        return next(line.index(text) for line in header if text in line)

    # Per-class accumulated errors first, then mean error and runtime per pipeline.
    for c in classes:
        assert column(c) < column("mean err (m)") < column("runtime (ms)")
    rows = [line.split("│") for line in lines if line.startswith("│")]
    assert [[c.strip() for c in r[1:5]] for r in rows] == [
        ["1", "none", "canny", "ncc"],
        ["2", "average", "sobel", "ncc"],
    ]
    assert all(f"best for {c}:" in stdout for c in classes)
    with out.open(newline="", encoding="utf-8") as fh:
        assert tuple(next(csv.reader(fh))) == COLUMNS
    table = PerformanceTable.load_csv(out)
    assert len(table) == len(flight) * len(PIPES)
    assert set(table["label"]) == classes
    assert table.equals(evaluate_flight(flight, PIPES, seed=3, n_workers=1))


@pytest.mark.parametrize(
    ("options", "kwargs"),
    [
        (["--seed", "7"], {"seed": 7}),
        (["--prior-offset-m", "45"], {"prior_offset_m": 45.0}),
        (["--window", "150"], {"window_m": 150.0}),
        (["--heading-sigma-deg", "5"], {"heading_sigma_deg": 5.0}),
    ],
)
def test_options_reach_the_evaluation(capsys, folder, tmp_path, options, kwargs):
    table = run_table(capsys, folder, tmp_path, "--workers", "1", *options)
    flight = load_flight(folder)
    assert table.equals(evaluate_flight(flight, PIPES, n_workers=1, **kwargs))
    # ... and they matter: the defaults give another table on this flight.
    assert not table.equals(evaluate_flight(flight, PIPES, n_workers=1))


def test_limit_and_stride_pick_frames(capsys, folder, tmp_path):
    table = run_table(capsys, folder, tmp_path, "--workers", "1", "--stride", "2", "--limit", "2")
    indices = [r.index for r in load_flight(folder).records]
    assert table.frames().tolist() == [indices[0], indices[2]]


def test_batches_and_a_dask_cluster_give_the_same_table(capsys, folder, tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    serial = run_table(capsys, folder, tmp_path, "--workers", "1")
    batched = run_table(capsys, folder, tmp_path, "--workers", "1", "--batch-size", "4")
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=False,
        protocol="tcp://",
        host="127.0.0.1",
        dashboard_address=None,
    ) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tcp://")
        on_dask = run_table(capsys, folder, tmp_path, "--scheduler", address, "--batch-size", "2")
    assert serial.equals(batched) and serial.equals(on_dask)


def test_a_synthetic_flight_can_be_named_instead_of_a_folder(capsys, tmp_path):
    out = tmp_path / "syn.csv"
    code, stdout, err = evaluate(
        capsys, "synthetic:0:small:3", "-p", "none+sobel+ncc", "--workers", "1", "--out", out
    )
    assert code == 0, err
    assert len(PerformanceTable.load_csv(out)) == 3 and "mean err (m)" in stdout


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["-p", "gauss+prewitt+ncc"], r"unknown edges plugin 'prewitt'.*canny"),
        (["-p", "fancy"], "unknown pipeline or preset 'fancy'"),
        (["-p", "gauss+canny"], "three '\\+'-separated names"),
        (["--workers", "0"], "workers must be >= 1"),
        (["--batch-size", "0"], "batch size must be >= 1"),
        (["--limit", "0"], "--limit must be >= 1"),
        (["--stride", "0"], "--stride must be >= 1"),
        (["--prior-offset-m", "-1"], "prior offset must be >= 0"),
        (["--window", "0"], "search window must be > 0"),
        (["--heading-sigma-deg", "-1"], "heading sigma must be >= 0 degrees"),
        (["--heading-sigma-deg", "nan"], "heading sigma must be >= 0 degrees"),
    ],
)
def test_bad_options_are_one_line_errors_with_exit_code_2(capsys, folder, args, message):
    code, stdout, err = evaluate(capsys, folder, *args)
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and err.startswith("error:")
    assert stdout.strip() == ""  # no table for a refused run
    assert re.search(message, " ".join(err.split())), err


def test_an_unreachable_scheduler_is_a_clear_error(capsys, folder, monkeypatch):
    pytest.importorskip("dask.distributed")
    monkeypatch.setattr("mlauvv.framework.evaluation.evaluate.DASK_CONNECT_TIMEOUT_S", 0.5)
    code, stdout, err = evaluate(capsys, folder, "-p", PIPES[0], "--scheduler", "tcp://127.0.0.1:9")
    assert code == 2 and "cannot reach the Dask scheduler 'tcp://127.0.0.1:9'" in err
    assert "mean err" not in stdout


def test_a_missing_flight_folder_is_a_clear_error(capsys, tmp_path):
    code, _, err = evaluate(capsys, tmp_path / "nowhere")
    assert code == 2 and "nowhere" in err


def test_a_frame_without_heading_prior_is_named_before_anything_runs(capsys, folder, tmp_path):
    broken = tmp_path / "broken"
    flight = load_flight(folder)
    records = list(flight.records)
    records[1] = dataclasses.replace(flight.records[1], heading=None)
    write_flight_folder(flight.with_records(records), broken)
    code, stdout, err = evaluate(capsys, broken, "-p", PIPES[0], "--workers", "1")
    assert code == 2
    assert "heading prior missing" in err and flight.records[1].name in err
    assert "mean err" not in stdout


def test_a_stated_heading_error_makes_each_fix_search_the_heading(folder):
    """Heading priors 8 deg off: taken as exact, most fixes of the small flight land 25-90 m
    away (the frame is matched turned by 8 deg); with a stated error of 4 deg (a +-12 deg
    search) every fix finds the heading back (to 4 deg of the unshifted prior) and lies within
    2 m."""
    from mlauvv.framework.evaluation.pipeline import Pipeline

    pipe = "gauss+none+gradorient"
    flight = load_flight(folder)
    off = flight.with_records(
        [dataclasses.replace(r, heading=(r.heading + 8.0) % 360.0) for r in flight.records]
    )
    exact = evaluate_flight(off, [pipe], n_workers=1, prior_offset_m=5.0)
    searched = evaluate_flight(off, [pipe], n_workers=1, prior_offset_m=5.0, heading_sigma_deg=4.0)
    assert (exact["error_m"] > 20.0).sum() >= 3
    assert searched["valid"].all() and (searched["error_m"] <= 2.0).all()
    for i, rec in enumerate(flight.records):
        m = Pipeline.from_spec(pipe).locate(
            off[i], off.reference, off[i].position, heading_sigma_deg=4.0
        )
        assert m.extras["heading_measured"]
        # rec.heading: the unshifted prior, itself about 1 deg (std) off the truth
        assert abs((m.extras["heading_deg"] - rec.heading + 180.0) % 360.0 - 180.0) <= 4.0
