"""Training targets from a performance table: criteria, per-class and per-frame targets, splits."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from mlauvv.errors import ConfigError, DataError
from mlauvv.framework.evaluation.performance import PerformanceTable
from mlauvv.selectors.targets import (
    Criteria,
    SelectionData,
    class_best,
    make_targets,
    per_frame_targets,
    split_frames,
)
from selection_helpers import BEST, CLASSES, FEATURES, PIPELINES, make_problem


def _row(frame, pipeline, error, runtime=10.0, label="road", valid=True):
    return {
        "frame": frame, "frame_name": f"f{frame}", "pipeline": pipeline, "label": label,
        "error_m": error if valid else float("nan"), "runtime_ms": runtime,
        "confidence": 1.0, "valid": valid, "reason": "" if valid else "no peak",
    }  # fmt: skip


def _tiny():
    """Two road frames, one smooth frame; pipelines A (slow, accurate) and B (fast)."""
    rows = [
        _row(0, "A", 1.0, 100.0), _row(0, "B", 3.0, 10.0),
        _row(1, "A", 5.0, 100.0), _row(1, "B", 2.0, 10.0),
        _row(2, "A", 4.0, 100.0, "smooth"), _row(2, "B", 9.0, 10.0, "smooth"),
    ]  # fmt: skip
    return pd.DataFrame(rows)


def test_per_frame_target_is_each_frames_least_error():
    d = SelectionData.from_table(_tiny())
    assert per_frame_targets(d).tolist() == ["A", "B", "A"]


def test_per_class_target_is_the_least_accumulated_error_of_the_class():
    d = SelectionData.from_table(_tiny())
    # road: A 1+5=6, B 3+2=5 -> B (although A wins frame 0); smooth: A.
    assert class_best(d) == {"road": "B", "smooth": "A"}
    y, cmap = make_targets(d, "class")
    assert y.tolist() == ["B", "B", "A"] and cmap == {"road": "B", "smooth": "A"}


def test_criteria_weights_trade_error_against_runtime():
    crit = Criteria.parse("error=1,time_ms=0.05")
    assert (crit.error, crit.time_ms) == (1.0, 0.05)
    d = SelectionData.from_table(_tiny(), crit)
    # A costs error + 5, B error + 0.5: frame 0 A 6.0 vs B 3.5 -> B; frame 2 A 9 vs B 9.5 -> A.
    np.testing.assert_allclose(d.cost[0], [6.0, 3.5])
    assert per_frame_targets(d).tolist() == ["B", "B", "A"]
    assert make_targets(d, "class")[1] == {"road": "B", "smooth": "A"}
    # Heavier weight on time: B everywhere.
    d2 = d.recost(Criteria.parse("error=1,time_ms=1"))
    assert per_frame_targets(d2).tolist() == ["B", "B", "B"]
    assert str(crit) == "error=1,time_ms=0.05"


@pytest.mark.parametrize(
    "text", ["error", "speed=1", "error=x", "error=1,error_m=2", "error=-1", "error=0,time_ms=0"]
)
def test_bad_criteria_are_config_errors(text):
    with pytest.raises(ConfigError):
        Criteria.parse(text)


def test_invalid_fix_is_charged_the_worst_error_of_the_table():
    df = _tiny()
    df.loc[(df.frame == 1) & (df.pipeline == "B"), ["valid", "error_m", "reason"]] = [
        False, np.nan, "no peak"
    ]  # fmt: skip
    d = SelectionData.from_table(df)
    assert d.criteria.invalid_error_m == 9.0
    assert d.cost[1].tolist() == [5.0, 9.0]
    assert not d.valid[1, 1] and np.isnan(d.error[1, 1])
    d2 = SelectionData.from_table(df, Criteria(invalid_error_m=100.0))
    assert d2.cost[1, 1] == 100.0


def test_performance_table_object_and_its_csv_are_read_alike(tmp_path):
    table = PerformanceTable.from_rows(_tiny().to_dict("records"))
    path = table.save_csv(tmp_path / "perf.csv")
    a, b = SelectionData.from_table(table), SelectionData.from_table(path)
    np.testing.assert_array_equal(a.cost, b.cost)
    assert a.pipelines == b.pipelines == ("A", "B")
    assert a.labels.tolist() == b.labels.tolist() == ["road", "road", "smooth"]


def test_helper_problem_has_the_constructed_best_pipelines():
    table, _ = make_problem(20)
    d = SelectionData.from_table(table)
    assert d.pipelines == PIPELINES
    assert class_best(d) == BEST


def test_split_is_stratified_disjoint_and_seeded():
    labels = np.repeat(np.array(CLASSES), 20)
    tr, va = split_frames(labels, train=0.5, val=0.3, rng=np.random.default_rng(3))
    assert not set(tr) & set(va)
    assert len(va) == 4 * 6 and len(tr) == 4 * 10
    for c in CLASSES:
        assert (labels[va] == c).sum() == 6
    tr2, va2 = split_frames(labels, train=0.5, val=0.3, rng=np.random.default_rng(3))
    assert tr.tolist() == tr2.tolist() and va.tolist() == va2.tolist()
    with pytest.raises(ConfigError):
        split_frames(labels, train=0.8, val=0.3, rng=np.random.default_rng(0))


# -- bad input -------------------------------------------------------------------------------
def test_empty_table_is_a_data_error(tmp_path):
    path = PerformanceTable.empty().save_csv(tmp_path / "empty.csv")
    with pytest.raises(DataError, match="empty"):
        SelectionData.from_table(path)
    with pytest.raises(DataError, match="empty"):
        SelectionData.from_table(_tiny().iloc[:0])


def test_frame_missing_a_pipeline_is_named_or_dropped_on_request():
    df = _tiny()
    df = df[~((df.frame == 1) & (df.pipeline == "A"))]
    with pytest.raises(DataError, match=r"frame 1 has no row for \['A'\]"):
        SelectionData.from_table(df)
    d = SelectionData.from_table(df, drop_incomplete=True)
    assert d.frames.tolist() == [0, 2]


def test_class_without_frames_is_a_data_error():
    d = SelectionData.from_table(_tiny())
    with pytest.raises(DataError, match=r"\['building'\] have no frames"):
        class_best(d, classes=["road", "smooth", "building"])


def test_unlabelled_frames_need_per_frame_targets():
    df = _tiny()
    df.loc[df.frame == 2, "label"] = ""
    d = SelectionData.from_table(df)
    with pytest.raises(DataError, match="no land-cover label.*--target frame"):
        make_targets(d, "class")
    assert make_targets(d, "frame")[0].tolist() == ["A", "B", "A"]
    with pytest.raises(ConfigError, match="unknown target"):
        make_targets(d, "pixel")


def test_missing_column_and_unreadable_file_are_data_errors(tmp_path):
    with pytest.raises(DataError, match="missing columns"):
        SelectionData.from_table(_tiny().drop(columns=["runtime_ms"]))
    with pytest.raises(DataError, match="no such file"):
        SelectionData.from_table(tmp_path / "absent.csv")
    bad = tmp_path / "bad.csv"
    bad.write_bytes(b"\xff\xfe garbage")
    with pytest.raises(DataError):
        SelectionData.from_table(bad)


def test_features_of_another_flight_or_missing_frames_are_refused():
    table, feats = make_problem(5)
    d = SelectionData.from_table(table)
    with pytest.raises(DataError, match="no features for frames"):
        d.with_features(feats[feats.frame != 3])
    other = feats.copy()
    other.loc[0, "frame_name"] = "elsewhere"
    with pytest.raises(DataError, match="another flight"):
        d.with_features(other)
    # Same names, other labels: e.g. a synthetic flight re-rendered by a newer world version.
    relabelled = feats.assign(label=d.labels.copy())
    assert d.with_features(relabelled).feature_names == tuple(FEATURES)
    relabelled.loc[2, "label"] = "smooth" if d.labels[2] != "smooth" else "road"
    with pytest.raises(DataError, match=r"1 frame\(s\) disagree on the label, e.g. frame 2"):
        d.with_features(relabelled)
