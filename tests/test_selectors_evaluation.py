"""Judging selectors: hit ratio, accumulated error, SBS / VBS / closed gap, the paper's protocol;
and the ASlib export, read back with an independent parser."""

from __future__ import annotations

import numpy as np
import pytest

from mlauvv.errors import ConfigError, DataError
from mlauvv.selectors.aslib import export_aslib
from mlauvv.selectors.evaluation import (
    accumulated_error,
    closed_gap,
    hit_ratio,
    per_class_table,
    run_protocol,
    single_best,
)
from mlauvv.selectors.targets import SelectionData
from selection_helpers import BEST, PIPELINES, make_problem

FAST = {"mlp": {"max_iter": 50}, "bayes-net": {"generations": 6, "population": 10}}


@pytest.fixture(scope="module")
def data():
    table, feats = make_problem(20, seed=4)
    return SelectionData.from_table(table).with_features(feats)


def test_measures_on_a_hand_made_case(data):
    d = data.subset([0, 1])
    e = d.error_filled
    pred = np.array([d.pipelines[0], d.pipelines[2]])
    assert accumulated_error(d, pred) == pytest.approx(e[0, 0] + e[1, 2])
    assert hit_ratio(["a", "b", "c", "d"], ["a", "x", "c", "y"]) == 0.5
    assert closed_gap(100.0, 60.0, 70.0) == pytest.approx(0.75)
    assert closed_gap(100.0, 60.0, 100.0) == 0.0 and closed_gap(100.0, 60.0, 60.0) == 1.0
    assert closed_gap(100.0, 60.0, 120.0) < 0
    assert np.isnan(closed_gap(50.0, 50.0, 50.0))


def test_single_best_uses_training_frames_only(data):
    assert single_best(data) == PIPELINES[int(np.argmin(data.cost.sum(axis=0)))]
    smooth = data.subset(np.flatnonzero(data.labels == "smooth"))
    assert single_best(smooth) == BEST["smooth"]


def test_protocol_reports_tables_2_and_3_with_baselines(data):
    rep = run_protocol(data, splits=(0.3, 0.5, 0.7), seed=1, params=FAST)
    t2 = rep.table2()
    assert set(t2) == {"mlp", "bayes-net", "single-best", "oracle", "random"}
    assert all(set(row) == {0.3, 0.5, 0.7} for row in t2.values())
    assert rep.n_val == 24  # 30 % of 20 frames in each of 4 classes
    # The problem is easy: both adaptive selectors beat SBS and near the oracle.
    for r in rep.at_split(0.7):
        if r.selector in ("mlp", "bayes-net"):
            assert r.hit_ratio > 0.9 and r.closed_gap > 0.8
            assert r.accumulated_error <= 0.85 * rep.sbs_error
    oracle = next(r for r in rep.at_split(0.7) if r.selector == "oracle")
    assert oracle.closed_gap == pytest.approx(1.0)
    sbs = next(r for r in rep.at_split(0.7) if r.selector == "single-best")
    assert sbs.closed_gap == pytest.approx(0.0)
    assert set(rep.fixed_error) == set(PIPELINES)
    assert rep.vbs_error <= min(rep.fixed_error.values())


def test_protocol_is_seeded(data):
    a, b = (run_protocol(data, splits=(0.5,), seed=3, params=FAST) for _ in range(2))
    assert [r.__dict__ for r in a.results] == [r.__dict__ for r in b.results]


def test_protocol_across_flights(data):
    table, feats = make_problem(10, seed=9)
    other = SelectionData.from_table(table).with_features(feats)
    rep = run_protocol(data, val_data=other, splits=(0.7,), params=FAST, selectors=("mlp",))
    assert rep.n_val == len(other)
    # Each table defaults its invalid-fix penalty to its own worst error; the protocol charges
    # both the larger one, so the same failure costs the same in training and validation.
    valid = other.valid.copy()
    valid[0, 0] = False
    other_inv = type(other)(**{**other.__dict__, "valid": valid}).recost(type(other.criteria)())
    worst = max(data.criteria.invalid_error_m, other_inv.criteria.invalid_error_m)
    rep = run_protocol(data, val_data=other_inv, splits=(0.7,), selectors=(), params=FAST)
    assert rep.fixed_error[other.pipelines[0]] == pytest.approx(
        other.error_filled[1:, 0].sum() + worst
    )
    with pytest.raises(DataError, match="pipelines"):
        run_protocol(data, val_data=other.subset([0]).__class__.from_table(
            table[table.pipeline != PIPELINES[0]]).with_features(feats), splits=(0.7,))  # fmt: skip


def test_validation_class_unseen_in_training_is_a_data_error(data):
    no_smooth = data.subset(np.flatnonzero(data.labels != "smooth"))
    with pytest.raises(DataError, match=r"\['smooth'\] have no frames in the training part"):
        run_protocol(no_smooth, val_data=data, splits=(0.7,), params=FAST, selectors=("mlp",))


def test_bad_protocol_settings(data):
    with pytest.raises(ConfigError):
        run_protocol(data, splits=())
    with pytest.raises(ConfigError):
        run_protocol(data, splits=(0.8,), val=0.3)


def test_table1_per_class(data):
    t1 = per_class_table(data)
    for c, best in BEST.items():
        assert min(t1, key=lambda p, c=c: t1[p][c]) == best


# -- ASlib (the round trip is in test_aslib_export.py) -------------------------------------
def test_aslib_export_needs_features(data, tmp_path):
    bare = SelectionData.from_table(make_problem(2)[0])
    with pytest.raises(DataError, match="needs features"):
        export_aslib(bare, tmp_path / "x")
    with pytest.raises(ConfigError, match="folds"):
        export_aslib(data, tmp_path / "y", folds=1)
