"""lock-rf (choice by expected cost from P(lock)) and the by-flight folds it is tuned on."""

from __future__ import annotations

import numpy as np
import pytest

from mlauvv.errors import ConfigError, DataError
from mlauvv.selectors.lockcost import LockCostSelector, otsu_threshold
from mlauvv.selectors.multiflight import choices_by_flight, inner_flight_folds, tune_by_flight
from mlauvv.selectors.scenario import Scenario


def test_otsu_threshold_splits_the_two_modes():
    rng = np.random.default_rng(0)
    locked = rng.uniform(0.5, 2.0, 80)
    lost = rng.uniform(30.0, 300.0, 20)
    thr = otsu_threshold(np.concatenate([lost, locked]))
    assert locked.max() <= thr < lost.min()
    assert otsu_threshold(np.full(5, 3.0)) == 3.0  # one value: everything locks


def _hand_table(n: int = 20):
    """Feature x in {0, 1}; two candidates; lock = cost <= 6.

    A: locks at cost 1, fails at 200; at x=0 it locks on 18 of 20 frames, at x=1 on all.
    B: locks at cost 5, fails at 8, 12 of 20 frames at either x.
    Hand computation: E[A | x=0] = 0.9 * 1 + 0.1 * 200 = 20.9, E[B] = 0.6 * 5 + 0.4 * 8 = 6.2
    -> B, although A is the likelier to lock; E[A | x=1] = 1 < 6.2 -> A.
    """
    X = np.repeat([[0.0], [1.0]], n, axis=0)
    a = np.concatenate([np.r_[np.ones(18), [200.0, 200.0]], np.ones(n)])
    b = np.tile(np.r_[np.full(12, 5.0), np.full(8, 8.0)], 2)
    return X, np.column_stack([a, b])


def test_cost_sensitive_choice_matches_the_hand_computation():
    X, costs = _hand_table()
    sel = LockCostSelector(lock_cost=6.0, tune=False, min_samples_leaf=1, n_estimators=200)
    y = np.array(["A", "B"])[np.argmin(costs, axis=1)]
    sel.fit(X, y, costs=costs, candidates=["A", "B"])
    np.testing.assert_allclose(sel.cost_lock_, [1.0, 5.0])
    np.testing.assert_allclose(sel.cost_fail_, [200.0, 8.0])
    q = np.array([[0.0], [1.0]])
    p = sel.lock_probabilities(q)
    assert p[0, 0] > p[0, 1]  # at x=0 A is the likelier to lock ...
    e = sel.expected_costs(q)
    np.testing.assert_allclose(e[0], [20.9, 6.2], rtol=0.25)
    np.testing.assert_allclose(e[1], [1.0, 6.2], rtol=0.25, atol=2.0)
    assert sel.predict(q).tolist() == ["B", "A"]  # ... but B is the cheaper bet there


def test_a_candidate_that_always_locks_needs_no_forest():
    X, costs = _hand_table()
    costs[:, 1] = 5.0
    sel = LockCostSelector(lock_cost=6.0, tune=False).fit(
        X, np.array(["A"] * len(X)), costs=costs, candidates=["A", "B"]
    )
    assert sel.forests_[1] is None and sel.p_const_[1] == 1.0
    assert np.all(sel.lock_probabilities(X)[:, 1] == 1.0)
    with pytest.raises(ConfigError, match="lock_cost"):
        LockCostSelector(lock_cost=float("nan")).fit(X, ["A"] * len(X), costs=costs,
                                                     candidates=["A", "B"])  # fmt: skip


def _flights_scenario(n_flights=4, n=30, seed=0):
    """Frames with unique features and a random best candidate per frame: only a selector that
    saw a frame's own costs can pick its best one."""
    rng = np.random.default_rng(seed)
    rows = n_flights * n
    cost = rng.uniform(10.0, 100.0, (rows, 3))
    cost[np.arange(rows), rng.integers(0, 3, rows)] = 1.0
    folds = np.repeat(np.arange(1, n_flights + 1), n)
    X = (np.arange(rows, dtype=float) + 0.01 * rng.random(rows))[:, None]
    return Scenario(
        scenario_id="t", instances=[str(i) for i in range(rows)], algorithms=["a", "b", "c"],
        performance=cost, ok=np.ones(cost.shape, bool), X=X, feature_names=["x"], folds=folds,
        performance_type="solution_quality", measure="cost",
    )  # fmt: skip


def test_inner_folds_never_split_a_flight():
    groups = np.array(["b", "a", "c", "a", "d", "e", "b", "e"], dtype=object)
    f = inner_flight_folds(groups, 3)
    for g in set(groups):
        assert len(set(f[groups == g].tolist())) == 1
    assert set(f.tolist()) == {0, 1, 2}
    with pytest.raises(DataError, match="at least 2 flights"):
        inner_flight_folds(np.array(["a", "a"], dtype=object), 3)
    with pytest.raises(ConfigError, match="at least 2"):
        inner_flight_folds(groups, 1)


def test_leave_one_flight_out_never_trains_on_the_judged_flight():
    scen = _flights_scenario()
    rows = np.arange(len(scen))
    oracle = scen.cost.min(axis=1).mean()
    # 1-NN would find every frame itself (and its best candidate) if its flight were trained on.
    seen = choices_by_flight("knn", scen, grid=None)
    leaky_cost = oracle
    got = scen.cost[rows, seen[0]].mean()
    assert got > leaky_cost + 10.0  # far from the oracle: frames were judged unseen
    ch, used = choices_by_flight("knn", scen, grid=[{"n_neighbors": 1, "tune": False}])
    assert len(used) == 4 and all(u == {"n_neighbors": 1, "tune": False} for u in used)
    assert scen.cost[rows, ch].mean() > oracle + 10.0


def test_tuning_looks_only_at_the_training_flights():
    scen = _flights_scenario()
    tr = np.flatnonzero(scen.folds != 4)
    grid = [{"n_neighbors": 1, "tune": False}, {"n_neighbors": 25, "tune": False}]
    a = tune_by_flight("knn", scen, tr, grid)
    # Whatever flight 4 holds cannot change the pick: scramble its costs and tune again.
    scen.cost[scen.folds == 4] = scen.cost[scen.folds == 4][::-1, ::-1]
    assert tune_by_flight("knn", scen, tr, grid) == a
    with pytest.raises(ConfigError, match="empty grid"):
        tune_by_flight("knn", scen, tr, [])
