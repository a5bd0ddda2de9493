"""Performance mapping: every pipeline on every frame -> a ``PerformanceTable`` that is the same
whatever the parallelism, saved and re-read as CSV with validation, summarised as Table 1."""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import pytest

from matching_helpers import small_flight
from mlauvv.datasets.flightsource import (
    FactoryFlightSource,
    FolderFlightSource,
    SyntheticFlightSource,
    parse_flight_source,
)
from mlauvv.errors import ConfigError, DataError, InputError, UnknownPluginError
from mlauvv.framework.evaluation.evaluate import evaluate_flight, prior_for
from mlauvv.framework.evaluation.performance import (
    COLUMNS,
    REQUIRED_COLUMNS,
    PerformanceTable,
    class_summary,
)

PIPES = ["none+canny+ncc", "average+sobel+ncc"]


@pytest.fixture(scope="module")
def source() -> FactoryFlightSource:
    return FactoryFlightSource(functools.partial(small_flight, 0, 6), name="small-0-6")


@pytest.fixture(scope="module")
def serial(source) -> PerformanceTable:
    return evaluate_flight(source, PIPES, seed=3, n_workers=1)


def row(**over):
    base = dict(
        frame=0,
        frame_name="f0",
        pipeline="none+canny+ncc",
        label="road",
        error_m=1.5,
        runtime_ms=2.0,
        confidence=12.0,
        valid=True,
        reason="",
    )
    base.update(over)
    return base


# -- evaluation -------------------------------------------------------------------------------
def test_one_row_per_frame_and_pipeline_in_frame_then_pipeline_order(serial):
    assert len(serial) == 6 * len(PIPES)
    assert serial["frame"].tolist() == [f for f in range(6) for _ in PIPES]
    assert serial["pipeline"].tolist() == PIPES * 6
    assert serial.pipelines() == PIPES
    classes = ["building", "crossroad", "road", "smooth"]
    assert serial["label"].tolist()[:: len(PIPES)] == [*classes, *classes[:2]]


def test_errors_are_small_on_a_textured_flight_and_valid(serial):
    assert serial["valid"].all()
    assert np.nanmax(serial["error_m"]) < 0.5  # one reference pixel
    assert (serial["runtime_ms"] > 0).all() and (serial["confidence"] > 0).all()


def test_cpu_time_and_innovation_are_recorded(serial, source):
    flight = source.open()
    assert (serial["cpu_ms"] > 0).all()
    # The innovation is the fix's distance from the prior it searched around: with errors
    # under a pixel it is the prior's own offset from the truth, up to that error.
    for i in range(len(serial)):
        rec = flight.records[int(serial["frame"][i])]
        off = np.hypot(*(prior_for(rec, 3, 20.0) - np.asarray(rec.position)))
        assert abs(serial["innovation_m"][i] - off) <= serial["error_m"][i] + 1e-9


def test_prior_is_ground_truth_plus_a_seeded_offset_shared_by_the_pipelines_of_a_frame():
    rec = small_flight(0, 2).records[1]
    a, b = prior_for(rec, 3, 20.0), prior_for(rec, 3, 20.0)
    np.testing.assert_array_equal(a, b)
    assert 0 < np.hypot(*(a - np.asarray(rec.position))) <= 20.0
    assert not np.array_equal(a, prior_for(rec, 4, 20.0))
    offsets = [np.hypot(*(prior_for(r, 0, 20.0) - r.position)) for r in small_flight(0, 40).records]
    assert max(offsets) <= 20.0 and np.mean(offsets) == pytest.approx(2 / 3 * 20.0, rel=0.2)


def test_the_table_is_identical_in_batches_and_on_local_processes(source, serial):
    batched = evaluate_flight(source, PIPES, seed=3, n_workers=1, batch_size=4)
    parallel = evaluate_flight(source, PIPES, seed=3, n_workers=2, batch_size=2)
    assert serial.equals(batched) and serial.equals(parallel)
    assert not serial.equals(evaluate_flight(source, PIPES, seed=4, n_workers=1))


def test_the_table_is_identical_on_a_dask_local_cluster(source, serial):
    distributed = pytest.importorskip("dask.distributed")
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        by_client = evaluate_flight(source, PIPES, seed=3, scheduler=client, batch_size=2)
        by_address = evaluate_flight(source, PIPES, seed=3, scheduler=cluster.scheduler_address)
    assert serial.equals(by_client) and serial.equals(by_address)


def test_progress_reports_every_frame(source):
    seen = []
    evaluate_flight(
        source, PIPES[:1], n_workers=1, batch_size=4, progress=lambda d, t: seen.append((d, t))
    )
    assert seen == [(4, 6), (6, 6)]


def test_a_frame_subset_keeps_its_priors(source, serial):
    sub = evaluate_flight(source, PIPES, seed=3, n_workers=1, frames=[1, 4])
    keep = np.isin(serial["frame"], [1, 4])
    np.testing.assert_array_equal(sub["error_m"], serial["error_m"][keep])


def test_invalid_fixes_are_rows_with_nan_error_and_a_reason(source):
    table = evaluate_flight(source, PIPES[:1], n_workers=1, window_m=20.0)  # frame > window
    assert not table["valid"].any()
    assert np.isnan(table["error_m"]).all()
    assert all("larger than the" in r for r in table["reason"])


def test_frames_without_ground_truth_are_refused():
    fl = small_flight(0, 3)
    recs = list(fl.records)
    recs[1] = dataclasses.replace(recs[1], position=None)
    with pytest.raises(DataError, match="frame 1 .*no ground-truth position"):
        evaluate_flight(fl.with_records(recs), PIPES, n_workers=1)


def test_a_missing_heading_stops_the_run_before_it_starts():
    fl = small_flight(0, 3)
    recs = [dataclasses.replace(r, heading=None) if r.index == 2 else r for r in fl.records]
    with pytest.raises(InputError, match="frame 2 .*heading prior missing"):
        evaluate_flight(fl.with_records(recs), PIPES, n_workers=1)


def test_a_flight_without_reference_is_refused():
    fl = small_flight(0, 2)
    fl.reference = None
    with pytest.raises(DataError, match="no reference"):
        evaluate_flight(fl, PIPES, n_workers=1)


def test_unknown_pipeline_and_bad_options_are_refused(source):
    with pytest.raises(UnknownPluginError, match="laplace"):
        evaluate_flight(source, ["gauss+laplace+ncc"], n_workers=1)
    with pytest.raises(ConfigError, match="prior offset"):
        evaluate_flight(source, PIPES, prior_offset_m=math.nan, n_workers=1)
    with pytest.raises(ConfigError, match="workers"):
        evaluate_flight(source, PIPES, n_workers=0)
    with pytest.raises(ConfigError, match="batch size"):
        evaluate_flight(source, PIPES, n_workers=1, batch_size=0)


def test_a_flight_workers_cannot_reopen_runs_serially_with_a_warning(serial):
    fl = small_flight(0, 6)  # a Flight object: no source tells workers how to re-open it
    with pytest.warns(UserWarning, match="running serially"):
        table = evaluate_flight(fl, PIPES, seed=3, n_workers=2)
    assert table.equals(serial)
    with pytest.raises(ConfigError, match="Dask cluster needs a flight source"):
        evaluate_flight(fl, PIPES, scheduler="tcp://127.0.0.1:1")


def test_flight_sources_parse_from_the_command_line_form():
    assert parse_flight_source("synthetic:7") == SyntheticFlightSource(7)
    assert parse_flight_source("synthetic:7:city:40") == SyntheticFlightSource(7, "city", 40)
    assert parse_flight_source("/data/f1") == FolderFlightSource("/data/f1")
    for bad in ("synthetic:", "synthetic:x", "synthetic:1:default:0", "synthetic:1:a:b:c"):
        with pytest.raises(ConfigError, match="synthetic"):
            parse_flight_source(bad)


# -- the table ---------------------------------------------------------------------------------
def test_csv_round_trip_is_exact(tmp_path, serial):
    extra = PerformanceTable.from_rows(
        [
            row(
                frame=99,
                error_m=math.nan,
                valid=False,
                reason='no "edges", at all',
                confidence=math.nan,
            ),
            row(frame=100, frame_name="name, with comma", label="", runtime_ms=math.nan),
        ]
    )
    table = PerformanceTable.concat([serial, extra])
    path = table.save_csv(tmp_path / "t.csv")
    back = PerformanceTable.load_csv(path)
    assert back.equals(table, ignore=())
    assert path.read_text().splitlines()[0] == ",".join(COLUMNS)


def test_csv_columns_may_come_in_any_order(tmp_path):
    path = tmp_path / "t.csv"
    r = row(cpu_ms=1.25, innovation_m=7.0)
    cols = list(reversed(COLUMNS))
    path.write_text(",".join(cols) + "\n" + ",".join(str(r[c]).lower() for c in cols) + "\n")
    assert PerformanceTable.load_csv(path).equals(PerformanceTable.from_rows([r]), ignore=())


def test_a_table_from_before_the_optional_columns_reads_them_as_nan(tmp_path):
    path = tmp_path / "old.csv"
    r = row()
    cols = list(REQUIRED_COLUMNS)
    path.write_text(",".join(cols) + "\n" + ",".join(str(r[c]).lower() for c in cols) + "\n")
    t = PerformanceTable.load_csv(path)
    assert np.isnan(t["cpu_ms"]).all() and np.isnan(t["innovation_m"]).all()
    assert t.equals(PerformanceTable.from_rows([r]), ignore=())
    with pytest.raises(DataError, match="cpu_ms must be >= 0"):
        PerformanceTable.from_rows([row(cpu_ms=-1.0)])


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda h, r: (h[:-1], r[:-1]), "missing \\['reason'\\]"),
        (lambda h, r: ([*h, "extra"], [*r, "1"]), "unknown \\['extra'\\]"),
        (lambda h, r: (h, ["x", *r[1:]]), "line 2, column 'frame': expected an integer"),
        (lambda h, r: (h, [*r[:4], "far", *r[5:]]), "column 'error_m': expected a number"),
        (lambda h, r: (h, [*r[:7], "maybe", *r[8:]]), "column 'valid': expected true/false"),
        (lambda h, r: (h, [*r[:4], "nan", *r[5:]]), "row 1: a valid row needs a finite error_m"),
        (lambda h, r: (h, [*r[:7], "false", ""]), "row 1: an invalid row needs a reason"),
        (lambda h, r: (h, r[:3]), "line 2: 3 fields, expected 9"),
    ],
)
def test_csv_validation_names_file_line_and_column(tmp_path, edit, message):
    r = row()
    header, fields = edit(
        list(REQUIRED_COLUMNS),
        [str(r[c]).lower() if c == "valid" else str(r[c]) for c in REQUIRED_COLUMNS],
    )
    path = tmp_path / "bad.csv"
    path.write_text(",".join(header) + "\n" + ",".join(fields) + "\n")
    with pytest.raises(DataError, match=message) as err:
        PerformanceTable.load_csv(path)
    assert str(path) in str(err.value)


def test_csv_missing_empty_or_duplicate_rows_are_refused(tmp_path):
    with pytest.raises(DataError, match="no such file"):
        PerformanceTable.load_csv(tmp_path / "none.csv")
    (tmp_path / "empty.csv").write_text("")
    with pytest.raises(DataError, match="empty file"):
        PerformanceTable.load_csv(tmp_path / "empty.csv")
    with pytest.raises(
        DataError, match="row 2: frame 0 with pipeline 'none\\+canny\\+ncc' repeats row 1"
    ):
        PerformanceTable.from_rows([row(), row()])


def test_error_matrix_for_selectors(serial):
    frames, pipes, err = serial.matrix("error_m")
    assert frames.tolist() == list(range(6)) and pipes == PIPES and err.shape == (6, 2)
    assert err[2, 1] == serial["error_m"][5]


def test_class_summary_is_table_1_accumulated_error_per_class():
    rows = [
        row(frame=0, label="road", pipeline="a+b+c", error_m=1.0),
        row(frame=1, label="road", pipeline="a+b+c", error_m=2.0),
        row(frame=2, label="smooth", pipeline="a+b+c", error_m=math.nan, valid=False, reason="r"),
        row(frame=0, label="road", pipeline="d+e+f", error_m=0.5, runtime_ms=4.0),
        row(frame=1, label="road", pipeline="d+e+f", error_m=0.5, runtime_ms=6.0),
        row(frame=2, label="smooth", pipeline="d+e+f", error_m=9.0, runtime_ms=5.0),
    ]
    s = class_summary(PerformanceTable.from_rows(rows))
    assert s.classes == ["road", "smooth"] and s.frames_per_class == {"road": 2, "smooth": 1}
    assert s.accumulated["a+b+c"] == {"road": 3.0, "smooth": 0.0}
    assert s.invalid["a+b+c"] == {"road": 0, "smooth": 1} and s.n_invalid["a+b+c"] == 1
    assert s.mean_error["d+e+f"] == pytest.approx(10 / 3) and s.mean_runtime_ms["d+e+f"] == 5.0
    # A pipeline with no fix on a class does not win it by summing nothing.
    assert s.best_per_class() == {"road": "d+e+f", "smooth": "d+e+f"}
