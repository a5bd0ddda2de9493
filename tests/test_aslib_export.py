"""ASlib export to the current spec, round-tripped: export -> read gives the same table, and an
independent reader (liac-arff + PyYAML + the spec's rules) accepts every file."""

from __future__ import annotations

import arff
import numpy as np
import pytest
import yaml

from mlauvv.selectors.aslib import export_aslib
from mlauvv.selectors.aslib_read import read_scenario
from mlauvv.selectors.targets import SelectionData
from selection_helpers import make_problem

SPEC_KEYS = {
    "scenario_id", "performance_measures", "maximize", "performance_type",
    "algorithm_cutoff_time", "algorithm_cutoff_memory", "features_cutoff_time",
    "features_cutoff_memory", "metainfo_algorithms", "features_deterministic",
    "features_stochastic", "number_of_feature_steps", "default_steps", "feature_steps",
}  # fmt: skip
RUNSTATUS = {"ok", "timeout", "memout", "not_applicable", "crash", "other"}


@pytest.fixture(scope="module")
def data():
    table, feats = make_problem(12, seed=3)
    d = SelectionData.from_table(table).with_features(feats)
    valid = d.valid.copy()
    valid[0, 1] = False  # one invalid fix
    names = d.frame_names.astype(object)
    names[1] = "it's, a frame"  # quoting
    d = type(d)(**{**d.__dict__, "valid": valid, "frame_names": names})
    return d.recost(d.criteria)


def _load(path):
    with open(path, encoding="utf-8") as fh:
        return arff.load(fh)


def test_independent_reader_accepts_the_export(data, tmp_path):
    out = export_aslib(data, tmp_path / "s", scenario_id="yes", folds=3)
    desc = yaml.safe_load((out / "description.txt").read_text())
    assert SPEC_KEYS <= set(desc)
    assert desc["scenario_id"] == "yes"  # a string, not YAML's True
    assert set(desc["metainfo_algorithms"]) == set(data.pipelines)
    n_meas = len(desc["performance_measures"])
    assert len(desc["maximize"]) == len(desc["performance_type"]) == n_meas
    assert set(desc["default_steps"]) <= set(desc["feature_steps"])
    provided = [f for s in desc["feature_steps"].values() for f in s["provides"]]
    assert sorted(provided) == sorted(desc["features_deterministic"])
    assert (out / "readme.txt").is_file()

    runs = _load(out / "algorithm_runs.arff")
    names = [a[0] for a in runs["attributes"]]
    assert names[:3] == ["instance_id", "repetition", "algorithm"]
    assert names[-1] == "runstatus" and set(runs["attributes"][-1][1]) == RUNSTATUS
    assert names[3 : 3 + n_meas] == desc["performance_measures"]
    # The spec: no missing values in algorithm_runs; every instance x algorithm once.
    assert all(v is not None for row in runs["data"] for v in row)
    keys = {(r[0], r[2]) for r in runs["data"]}
    assert len(keys) == len(runs["data"]) == len(data) * len(data.pipelines)
    assert "it's, a frame" in {r[0] for r in runs["data"]}
    crash = [r for r in runs["data"] if r[-1] == "crash"]
    assert len(crash) == 1 and crash[0][3] == pytest.approx(data.criteria.invalid_error_m)

    feats = _load(out / "feature_values.arff")
    assert [a[0] for a in feats["attributes"]][2:] == desc["features_deterministic"]
    np.testing.assert_allclose(np.array([r[2:] for r in feats["data"]], dtype=float), data.X)
    for name in ("feature_runstatus", "feature_costs", "cv"):
        doc = _load(out / f"{name}.arff")
        assert [r[0] for r in doc["data"]] == [r[0] for r in feats["data"]]
    costs = _load(out / "feature_costs.arff")
    assert [a[0] for a in costs["attributes"]][2:] == desc["default_steps"]
    folds = [r[2] for r in _load(out / "cv.arff")["data"]]
    assert sorted(set(folds)) == [1, 2, 3]


def test_round_trip_gives_the_same_table(data, tmp_path):
    out = export_aslib(data, tmp_path / "s", scenario_id="rt", folds=4, seed=2)
    s = read_scenario(out)
    assert s.algorithms == list(data.pipelines) and not s.runtime
    assert s.feature_names == list(data.feature_names) and len(s) == len(data)
    np.testing.assert_allclose(s.cost, data.error_filled)  # invalid fix: the same penalty
    np.testing.assert_allclose(s.X, data.X)
    assert s.ok.sum() == data.valid.sum()
    assert sorted(np.unique(s.folds).tolist()) == [1, 2, 3, 4]
