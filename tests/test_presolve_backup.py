"""The backup slot (the selector's runner-up for B seconds after the features): PAR10 by hand
on the tiny scenario, the budget search on training choices, the selectors' runner-ups, model
files that keep it, and bad ones."""

from __future__ import annotations

import json

import numpy as np
import pytest

from aslib_helpers import write_tiny
from mlauvv.errors import ConfigError, ModelFileError
from mlauvv.selectors.aslib_model import train_scenario_model
from mlauvv.selectors.aslib_read import read_scenario
from mlauvv.selectors.costsensitive import (
    KNNSelector,
    PairwiseRFSelector,
    RegressionRFSelector,
    top_two,
)
from mlauvv.selectors.foldeval import evaluate_scenario, ranked_columns, schedule_for
from mlauvv.selectors.persistence import load_model, save_model
from mlauvv.selectors.presolve import Schedule, Slot
from mlauvv.selectors.scenario import Scenario


@pytest.fixture
def tiny(tmp_path):
    # cutoff 10 (PAR10 100); cost [[2, 5], [100, 3], [100, 9.5], [100, 1]]; feature cost
    # [1.5, 1.5, 1.5, 1.0]; i4 presolved by feature step 'base' at 1.0 (see aslib_helpers).
    return read_scenario(write_tiny(tmp_path / "tiny"))


ROWS = np.arange(4)
B, A = np.ones(4, dtype=np.int64), np.zeros(4, dtype=np.int64)


def test_backup_par10_by_hand(tiny):
    s = Schedule(backup=2.5)
    # i1: the runner-up A solves in 2 <= 2.5 after the features: 1.5 + 2 = 3.5. i2: A fails
    # within 2.5, then B: 1.5 + 2.5 + 3 = 7. i3: 1.5 + 2.5 + 9.5 > 10 -> 100. i4: its feature
    # step presolved it at 1.0, before any algorithm ran.
    np.testing.assert_allclose(tiny.charged(ROWS, B, schedule=s, runner_up=A), [3.5, 7, 100, 1])
    # Without features: i1 2, i2 2.5 + 3, i3 12 > 10 -> 100, i4 A crashes: 2.5 + B's 1.
    np.testing.assert_allclose(
        tiny.charged(ROWS, B, features=False, schedule=s, runner_up=A), [2, 5.5, 100, 3.5]
    )
    # With a static slot first (B for 1 s, which solves i4): each unsolved pays 1 more.
    both = Schedule((Slot("B", 1.0),), backup=2.5)
    np.testing.assert_allclose(tiny.charged(ROWS, B, schedule=both, runner_up=A), [4.5, 8, 100, 1])
    # A runner-up equal to the choice runs nothing: the same as no backup.
    np.testing.assert_array_equal(
        tiny.charged(ROWS, B, schedule=s, runner_up=B), tiny.charged(ROWS, B)
    )


def test_a_backup_needs_a_runner_up_and_room_below_the_cutoff(tiny):
    with pytest.raises(ConfigError, match="runner-up"):
        tiny.charged(ROWS, B, schedule=Schedule(backup=1.0))
    with pytest.raises(ConfigError, match="cutoff"):
        tiny.charged(ROWS, B, schedule=Schedule((Slot("A", 4.0),), backup=6.0), runner_up=A)
    with pytest.raises(ConfigError, match="backup must be seconds"):
        Schedule(backup=float("nan"))
    assert Schedule(backup=3.0).describe() == "none; runner-up 3 s" and Schedule(backup=3.0)


def _scenario(cost: np.ndarray) -> Scenario:
    n = cost.shape[0]
    return Scenario(
        scenario_id="s", instances=[f"i{i}" for i in range(n)], algorithms=["a", "b"],
        performance=cost, ok=cost < 100, X=np.zeros((n, 1)), feature_names=["f"],
        folds=np.arange(n) % 2 + 1, cutoff=100.0,
    )  # fmt: skip


def test_the_backup_budget_is_chosen_where_it_pays_and_none_where_not():
    # 'a' is chosen everywhere; on 5 of 40 instances it times out where 'b' solves in 8 s
    # (beyond any static slot's 2 s): a backup of >= 8 s (of at most 15 % of the cutoff)
    # rescues them at ~8 s on each of the other 35 (gain 5 x ~990).
    cost = np.full((40, 2), 50.0)
    cost[:5, 0], cost[:5, 1] = 1000.0, 8.0
    scen, rows, a, b = _scenario(cost), np.arange(40), np.zeros(40, int), np.ones(40, int)
    s = schedule_for(scen, rows, a, features=False, runner_up=b)
    assert 8 <= s.backup <= 15 and not s.slots
    assert scen.charged(rows, a, schedule=s, runner_up=b).mean() < scen.cost[:, 0].mean()
    # Where the runner-up never solves sooner, no backup (and no runner-up: none tried).
    cost[:5, 1] = 1000.0
    scen = _scenario(cost)
    assert schedule_for(scen, rows, a, features=False, runner_up=b).backup == 0
    assert schedule_for(scen, rows, a, features=False).backup == 0


def test_top_two_and_the_selectors_runner_ups():
    assert [c.tolist() for c in top_two(np.array([[0.1, 0.7, 0.2], [0.5, 0.5, 0.0]]))] == [
        [1, 0],
        [2, 1],
    ]
    first, second = top_two(np.array([[1.0], [2.0]]))
    assert first.tolist() == second.tolist() == [0, 0]
    rng = np.random.default_rng(1)
    X = rng.normal(size=(50, 3))
    cost = np.column_stack([10 + 5 * X[:, 0], 10 - 5 * X[:, 0], np.full(50, 12.0)])
    y = np.array(["a", "b", "c"])[cost.argmin(1)]
    for cls in (PairwiseRFSelector, RegressionRFSelector, KNNSelector):
        sel = cls(tune=False).fit(X, y, costs=cost, candidates=["a", "b", "c"])
        assert sel.oob_runner_up_.shape == (50,)
        assert np.all(sel.oob_runner_up_ != sel.oob_choice_), cls.__name__


def test_ranked_columns_follow_predict_proba(tiny):
    m = train_scenario_model(tiny, "knn", presolve=False, params={"n_neighbors": 2, "tune": False})
    X = np.nan_to_num(tiny.X)
    first, second = ranked_columns(m.selector, tiny, ROWS, X)
    p = m.selector.predict_proba(X)
    np.testing.assert_array_equal(first, p.argmax(1))
    np.testing.assert_array_equal(second, 1 - first)  # two algorithms: the other one


def test_evaluation_reports_backups_and_model_files_keep_them(tiny, tmp_path):
    rep = evaluate_scenario(tiny, ["knn"], presolve="on", params={"knn": {"tune": False}})
    (row,) = rep.scores
    assert row.selector == "knn+presolve" and len(row.backups) == 2
    assert rep.to_dict()["selectors"]["knn+presolve"]["backups"] == row.backups
    off = evaluate_scenario(tiny, ["knn"], presolve="on", backup=False,
                            params={"knn": {"tune": False}})  # fmt: skip
    assert off.scores[0].backups == [0.0, 0.0]
    m = train_scenario_model(tiny, "knn", params={"n_neighbors": 1, "tune": False})
    m.schedule = Schedule((Slot("A", 2.5),), backup=3.0)
    path = save_model(m, tmp_path / "m.json")
    back = load_model(path, check_pipelines=False)
    assert back.schedule == m.schedule
    doc = json.loads(path.read_text())
    assert doc["backup"] == 3.0
    for bad, match in [("3", "'backup' must be seconds"), (-1, "'backup' must be seconds"),
                       (8.0, "'schedule' and 'backup' take 10.5 s")]:  # fmt: skip
        doc["backup"] = bad
        path.write_text(json.dumps(doc))
        with pytest.raises(ModelFileError, match=match) as exc:
            load_model(path, check_pipelines=False)
        assert str(path) in str(exc.value) and "\n" not in str(exc.value)


def test_the_kind_of_schedule_is_judged_on_held_out_training_rows():
    # One instance of 40 is rescued by an 8 s backup: chosen and judged on the same rows it
    # pays (990 s against 39 x 8), but a backup found without that instance never pays on it.
    cost = np.full((40, 2), 50.0)
    cost[:1, 0], cost[:1, 1] = 1000.0, 8.0
    scen, rows, a, b = _scenario(cost), np.arange(40), np.zeros(40, int), np.ones(40, int)
    assert schedule_for(scen, rows, a, features=False, runner_up=b, check_folds=0).backup >= 8
    assert not schedule_for(scen, rows, a, features=False, runner_up=b)
