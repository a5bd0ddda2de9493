"""Flight tables as scenarios: one fold per flight, one penalty for an invalid fix everywhere."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mlauvv.errors import DataError
from mlauvv.selectors.foldeval import evaluate_scenario
from mlauvv.selectors.scenario import flights_scenario
from mlauvv.selectors.targets import SelectionData
from selection_helpers import make_problem


def _flight(seed, n=6):
    table, feats = make_problem(n, seed=seed)
    return SelectionData.from_table(table).with_features(feats)


def test_one_fold_per_flight_and_a_common_penalty():
    a, b = _flight(1), _flight(2)
    b = b.recost(replace(b.criteria, invalid_error_m=a.criteria.invalid_error_m + 50))
    s = flights_scenario([a, b], ["A", "B"])
    assert s.folds.tolist() == [1] * len(a) + [2] * len(b)
    assert s.instances[0].startswith("A:") and s.instances[-1].startswith("B:")
    pen = b.criteria.invalid_error_m
    # Every invalid fix costs the larger penalty in both flights.
    valid = np.vstack([a.valid, b.valid])
    assert np.all(s.extras["error_m"][~valid] == pen)
    np.testing.assert_allclose(s.cost, s.extras["error_m"])  # criteria error=1
    rep = evaluate_scenario(s, ["single-best", "oracle"])
    # Judged on flight B, single-best was chosen on flight A only (and vice versa).
    a_best = int(np.argmin(s.cost[s.folds == 1].sum(axis=0)))
    b_best = int(np.argmin(s.cost[s.folds == 2].sum(axis=0)))
    want = (s.cost[s.folds == 2, a_best].sum() + s.cost[s.folds == 1, b_best].sum()) / len(s)
    assert rep.scores[0].cost == pytest.approx(want)


def test_flights_must_agree():
    a = _flight(1)
    with pytest.raises(DataError, match="at least 2 flights"):
        flights_scenario([a], ["A"])
    c = SelectionData.from_table(make_problem(4, seed=3)[0])
    with pytest.raises(DataError, match="features missing"):
        flights_scenario([a, c], ["A", "C"])
