"""The ASlib reader on a tiny hand-written scenario (numbers worked out in aslib_helpers), its
bad inputs, and the fold evaluation's PAR10 / SBS / VBS / closed gap against hand values."""

from __future__ import annotations

import numpy as np
import pytest

from aslib_helpers import RUNS, RUNS_HEAD, VALUES, write_tiny
from mlauvv.errors import DataError
from mlauvv.selectors.aslib_read import read_scenario
from mlauvv.selectors.foldeval import closed_gap, evaluate_scenario


@pytest.fixture
def tiny(tmp_path):
    return read_scenario(write_tiny(tmp_path / "tiny"))


def test_par10_recomputed_from_runstatus(tiny):
    assert tiny.algorithms == ["A", "B"] and tiny.instances == ["i1", "i2", "i3", "i4"]
    assert tiny.cutoff == 10.0 and tiny.penalty == 100.0  # quoted '10' in description.txt
    # Timeouts stored as the cutoff (i2) or as 10x (i3) and a crash (i4) all cost 100.
    np.testing.assert_array_equal(tiny.cost, [[2, 5], [100, 3], [100, 9.5], [100, 1]])


def test_feature_steps_closure_costs_and_presolved(tiny):
    # default_steps [extra] requires base; 'unused' (f3, cost 100) is neither read nor charged.
    assert tiny.used_steps == ["base", "extra"] and tiny.feature_names == ["f1", "f2"]
    assert np.isnan(tiny.X[2, 1]) and tiny.X[3, 0] == 3.0
    np.testing.assert_array_equal(tiny.feature_cost, [1.5, 1.5, 1.5, 1.0])  # '?' charges 0
    np.testing.assert_array_equal(np.isfinite(tiny.presolved_cost), [False, False, False, True])
    assert tiny.presolved_cost[3] == 1.0  # solved by step base at base's cost


def test_charged_costs_by_hand(tiny):
    rows, best = np.arange(4), np.array([0, 1, 1, 1])
    # i1 2+1.5; i2 3+1.5; i3 9.5+1.5 > cutoff -> 100; i4 presolved at 1.
    np.testing.assert_allclose(tiny.charged(rows, best), [3.5, 4.5, 100, 1])
    np.testing.assert_allclose(tiny.charged(rows, best, features=False), [2, 3, 9.5, 1])
    assert tiny.solved(rows, tiny.charged(rows, best)).tolist() == [True, True, False, True]


def test_sbs_vbs_and_closed_gap_by_hand(tiny):
    rep = evaluate_scenario(tiny, ["single-best", "oracle"])
    # mean PAR10: A (2+100+100+100)/4 = 75.5, B (5+3+9.5+1)/4 = 4.625; VBS 15.5/4 = 3.875
    assert rep.sbs == "B" and rep.sbs_cost == pytest.approx(4.625)
    assert rep.vbs_cost == pytest.approx(3.875) and rep.vbs_solved == 4 and rep.sbs_solved == 4
    by = {s.selector: s for s in rep.scores}
    # Both folds' training halves pick B, so single-best equals the SBS: gap 0.
    assert by["single-best"].cost == pytest.approx(4.625) and by["single-best"].closed_gap == 0
    assert by["oracle"].closed_gap == pytest.approx(1.0)
    # A feature-using selector choosing like the oracle: (3.5 + 4.5 + 100 + 1) / 4 = 27.25.
    assert closed_gap(4.625, 3.875, 27.25) == pytest.approx(-22.625 / 0.75)


def test_folds_read_and_each_fold_held_out(tiny):
    assert tiny.folds.tolist() == [1, 1, 2, 2]
    rep = evaluate_scenario(tiny, ["knn"], params={"knn": {"n_neighbors": 1, "tune": False}})
    assert rep.n_folds == 2 and sum(rep.scores[0].choices.values()) == 4


def test_quality_scenario_maximize(tmp_path):
    desc = (
        "scenario_id: q\nperformance_measures: [accuracy]\nmaximize: true\n"
        "performance_type: solution_quality\nalgorithm_cutoff_time: '?'\n"
        "feature_steps: {all: [f1, f2, f3]}\n"
    )
    head = RUNS_HEAD.replace("runtime NUMERIC", "accuracy NUMERIC")
    runs = [r.replace(",timeout", ",ok").replace("i4,1,A,4,", "i4,1,A,?,") for r in RUNS]
    root = write_tiny(tmp_path / "q", description=desc, runs=head + "\n".join(runs) + "\n")
    q = read_scenario(root)
    assert not q.runtime and q.maximize and q.cutoff is None
    assert q.feature_names == ["f1", "f2", "f3"]  # spec-1 style step -> [features]
    # Negated for maximize; the crash without a value (i4, A) is charged the worst value, -1.
    np.testing.assert_array_equal(q.cost[:, 0], [-2, -10, -100, -1])
    assert q.feature_cost.tolist() == [0, 0, 0, 0]  # no feature costs in quality scenarios
    assert np.isnan(q.presolved_cost).all()


# -- bad input: one error naming file, line and column ---------------------------------------
def test_missing_file(tmp_path):
    with pytest.raises(DataError, match=r"feature_values\.arff: no such file"):
        read_scenario(write_tiny(tmp_path / "s", values=""))


def test_unknown_runstatus_names_line_and_column(tmp_path):
    runs = RUNS_HEAD + "\n".join([*RUNS[:3], "i2,1,B,3,finished", *RUNS[4:]]) + "\n"
    with pytest.raises(DataError, match=r"algorithm_runs\.arff, line 11, column 5 \(runstatus\)"):
        read_scenario(write_tiny(tmp_path / "s", runs=runs))


def test_non_numeric_value_names_line_and_column(tmp_path):
    vals = VALUES.replace("i2,1,1.0,0.0,7", "i2,1,1.0,abc,7")
    with pytest.raises(
        DataError, match=r"feature_values\.arff, line 9, column 4 \(f2\): 'abc' is not a number"
    ):
        read_scenario(write_tiny(tmp_path / "s", values=vals))


def test_instance_missing_or_extra(tmp_path):
    vals = VALUES.replace("i4,1,3.0,1.0,7", "i9,1,3.0,1.0,7")
    with pytest.raises(DataError, match=r"feature_values\.arff, line 11, column 1.*'i9'"):
        read_scenario(write_tiny(tmp_path / "a", values=vals))
    vals = VALUES.replace("i4,1,3.0,1.0,7\n", "")
    with pytest.raises(DataError, match=r"feature_values\.arff: 1 instance.*'i4'"):
        read_scenario(write_tiny(tmp_path / "b", values=vals))


def test_bad_description(tmp_path):
    with pytest.raises(DataError, match=r"description\.txt, line 2, column \d+: not valid YAML"):
        read_scenario(write_tiny(tmp_path / "a", description="a: 1\n b: [\n"))
    bad = "scenario_id: x\nperformance_type: [runtime]\nalgorithm_cutoff_time: ten\n"
    with pytest.raises(DataError, match=r"description\.txt, line 3: algorithm_cutoff_time 'ten'"):
        read_scenario(write_tiny(tmp_path / "b", description=bad))
    bad = "scenario_id: x\ndefault_steps: [nope]\nfeature_steps:\n  all: {provides: [f1]}\n"
    with pytest.raises(DataError, match=r"line 3: step 'nope'"):
        read_scenario(write_tiny(tmp_path / "c", description=bad))


def test_oversized_or_deeply_nested_files_are_refused_before_parsing(tmp_path, monkeypatch):
    folder = write_tiny(tmp_path / "a")
    monkeypatch.setenv("MLAUVV_MAX_TEXT_BYTES", "64")
    with pytest.raises(DataError, match=r"description\.txt: \d+ bytes is over the 64-byte limit"):
        read_scenario(folder)
    monkeypatch.delenv("MLAUVV_MAX_TEXT_BYTES")
    deep = "a: " + "[" * 5000 + "]" * 5000 + "\n"
    with pytest.raises(DataError, match=r"description\.txt.*(nested too deeply|not valid YAML)"):
        read_scenario(write_tiny(tmp_path / "b", description=deep))


def test_missing_run_and_bad_fold(tmp_path):
    runs = RUNS_HEAD + "\n".join(RUNS[:-1]) + "\n"
    with pytest.raises(DataError, match=r"no run of algorithm 'B' on instance 'i4'"):
        read_scenario(write_tiny(tmp_path / "a", runs=runs))
    cv = "@RELATION cv\n@ATTRIBUTE instance_id STRING\n@ATTRIBUTE repetition NUMERIC\n"
    cv += "@ATTRIBUTE fold NUMERIC\n@DATA\ni1,1,1\ni2,1,0\ni3,1,2\ni4,1,2\n"
    with pytest.raises(DataError, match=r"cv\.arff, line 7, column 3 \(fold\)"):
        read_scenario(write_tiny(tmp_path / "b", cv=cv))


# -- the shared scenarios -----------------------------------------------------------------
# SBS (best mean PAR10 over all instances) and VBS computed by this reader; these are the
# values quoted in the report and must not drift.
REAL = {
    "SAT11-HAND": (296, 15, 50, 25589.269, 13360.664),
    "QBF-2011": (1368, 5, 46, 15330.171, 8337.099),
    "CSP-2010": (2024, 2, 86, 7201.556, 6344.251),
}


@pytest.mark.parametrize("name", sorted(REAL))
def test_shared_scenarios_sbs_vbs(data_dir, name):
    folder = data_dir / "aslib" / name
    if not folder.is_dir():
        pytest.skip(f"{folder} absent")
    s = read_scenario(folder)
    n, k, d, sbs, vbs = REAL[name]
    assert (len(s), len(s.algorithms), len(s.feature_names)) == (n, k, d)
    assert s.cost.mean(axis=0).min() == pytest.approx(sbs, abs=1e-3)
    assert s.cost.min(axis=1).mean() == pytest.approx(vbs, abs=1e-3)
    assert sorted(np.unique(s.folds).tolist()) == list(range(1, 11))
