"""Selection in flight order: context from the previous choice only, fallback schedules, and
leave-one-flight-out judging that never fits on the judged flight."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from mlauvv.errors import ConfigError, DataError
from mlauvv.framework.evaluation.performance import PerformanceTable
from mlauvv.selectors.sequential import (
    NO_STATE,
    Outcomes,
    Schedule,
    augmented,
    run_sequential,
    state_names,
    state_vector,
)
from mlauvv.selectors.sequential_eval import FALLBACKS, PLAIN, fit_expected, lofo_sequential
from mlauvv.selectors.targets import Criteria, SelectionData


def _out(valid, conf, inn, time=None) -> Outcomes:
    valid = np.asarray(valid, bool)
    return Outcomes(
        valid,
        np.asarray(conf, float),
        np.asarray(inn, float),
        np.ones(valid.shape) if time is None else np.asarray(time, float),
    )


def test_state_vector_holds_the_outcome_of_the_candidate_that_ran():
    out = _out([[True, False]], [[7.0, 2.0]], [[3.0, np.nan]])
    assert state_vector(out, 0, 0).tolist() == [1.0, 0.0, 1.0, 7.0, 3.0]
    v = state_vector(out, 0, 1)
    assert v[:3].tolist() == [0.0, 1.0, 0.0] and v[3] == 2.0 and v[4] > 1e5  # no fix: far
    assert state_vector(out, 0, NO_STATE).tolist() == [0.0, 0.0, 0.0, -1.0, -1.0]
    assert len(state_names(["a", "b"])) == 5


def test_augmented_rows_are_each_frame_once_per_possible_previous_choice():
    X = np.arange(5.0)[:, None]
    cost = np.arange(10.0).reshape(5, 2)
    out = _out(np.ones((5, 2)), np.arange(10.0).reshape(5, 2), np.zeros((5, 2)))
    groups = np.array(["a", "a", "a", "b", "b"], dtype=object)
    Xa, ca = augmented(X, cost, out, groups)
    # a: 1 + 2 + 2 rows, b: 1 + 2 rows
    assert Xa.shape == (8, 1 + 5) and ca.shape == (8, 2)
    assert Xa[:, 0].tolist() == [0, 1, 1, 2, 2, 3, 4, 4]
    assert Xa[0, 1:].tolist() == state_vector(out, 0, NO_STATE).tolist()
    assert Xa[2, 1:].tolist() == state_vector(out, 0, 1).tolist()  # row 1 after candidate 1 ran
    assert Xa[5, 1:].tolist() == state_vector(out, 3, NO_STATE).tolist()  # b starts afresh
    np.testing.assert_array_equal(ca[1], cost[1])
    with pytest.raises(DataError, match="consecutive"):
        augmented(X, cost, out, np.array(["a", "b", "a", "b", "b"], dtype=object))


def _sticky(X, S):
    """Expected cost that prefers the candidate that ran before when its fix was accepted
    (innovation under 10 m), else the other one; candidate 0 on a first frame."""
    e = np.tile([0.0, 1.0], (X.shape[0], 1))
    prev1 = S[:, 1] == 1
    good = S[:, 2] == 1
    good &= S[:, 4] < 10
    flip = (prev1 & good) | (~prev1 & (S[:, 0] == 1) & ~good)
    e[flip] = [1.0, 0.0]
    return e


def test_only_the_chosen_pipelines_outcome_reaches_the_next_choice():
    n = 6
    inn = np.array([[1, 50], [30, 1], [30, 2], [2, 30], [2, 30], [2, 30]], float)
    out = _out(np.ones((n, 2)), np.ones((n, 2)), inn)
    err = inn.copy()
    groups = np.full(n, "f", dtype=object)
    res = run_sequential(_sticky, np.zeros((n, 1)), out, err, groups)
    # 0 holds at t0; at t1 it slips (30 m) so t2 switches to 1, which holds at t2; ...
    assert res.used.tolist() == [0, 0, 1, 1, 0, 0]
    assert res.runs.tolist() == [1] * n and res.error.tolist() == [1, 30, 2, 30, 2, 2]
    # Changing the outcome of the candidates that did not run changes nothing.
    other = inn.copy()
    for r, j in enumerate(res.used):
        other[r, 1 - j] = 999.0
    again = run_sequential(_sticky, np.zeros((n, 1)), _out(np.ones((n, 2)), np.ones((n, 2)), other),
                           err, groups)  # fmt: skip
    assert again.used.tolist() == res.used.tolist()


def test_a_fallback_runs_the_next_candidate_when_the_gate_refuses_and_charges_both():
    inn = np.array([[40.0, 5.0], [3.0, 5.0], [40.0, 60.0], [np.nan, 5.0]])
    valid = np.array([[True, True], [True, True], [True, True], [False, True]])
    out = _out(valid, np.ones((4, 2)), inn, time=[[10, 2]] * 4)
    err = np.array([[41.0, 4.0], [2.0, 6.0], [39.0, 61.0], [500.0, 4.0]])
    first = lambda X, S: np.tile([0.0, 1.0], (X.shape[0], 1))  # noqa: E731
    groups = np.full(4, "f", dtype=object)
    res = run_sequential(first, np.zeros((4, 1)), out, err, groups, Schedule(2, 25.0))
    assert res.used.tolist() == [1, 0, 0, 1]  # frame 2: both refused, the nearer fix is used
    assert res.runs.tolist() == [2, 1, 2, 2]
    assert res.time.tolist() == [12, 10, 12, 12]
    assert res.error.tolist() == [4.0, 2.0, 39.0, 4.0]
    assert res.cost(1.0, 0.5).tolist() == [10.0, 7.0, 45.0, 10.0]
    plain = run_sequential(first, np.zeros((4, 1)), out, err, groups, Schedule(1))
    assert plain.used.tolist() == [0, 0, 0, 0] and plain.time.tolist() == [10] * 4


def test_bad_schedules_and_outcomes_are_refused():
    with pytest.raises(ConfigError, match="tries"):
        Schedule(0)
    with pytest.raises(ConfigError, match="gate"):
        Schedule(2, 0.0)
    with pytest.raises(DataError, match="shape"):
        Outcomes(np.ones((2, 2), bool), np.ones((2, 3)), np.ones((2, 2)), np.ones((2, 2)))
    with pytest.raises(ConfigError, match="choose one of"):
        fit_expected("nope", np.zeros((2, 1)), np.zeros((2, 2)), _out(*[np.ones((2, 2))] * 3),
                     np.array(["a", "a"], dtype=object))  # fmt: skip


def test_leave_one_flight_out_never_fits_on_the_judged_flight():
    # Flight "odd" is the only one where candidate 1 is ruinous; with "odd" in the training
    # set the mean cost would rank 0 first. Judged on "odd", a single best fitted without it
    # must still pick 1 and pay for it.
    names = ["odd", "b", "c", "d"]
    cost = np.vstack([np.tile([5.0, 100.0], (10, 1))] + [np.tile([6.0, 5.0], (10, 1))] * 3)
    groups = np.repeat(np.array(names, dtype=object), 10)
    out = _out(np.ones(cost.shape), np.ones(cost.shape), np.ones(cost.shape))
    got = lofo_sequential("single-best", np.zeros((40, 1)), cost, cost, out, groups,
                          weights=(1.0, 0.0), schedules={"select": PLAIN})  # fmt: skip
    res, picks = got["select"]
    assert res.used[:10].tolist() == [1] * 10 and res.error[:10].sum() == 1000.0
    # Each of the others is judged by a fit that includes "odd", which ranks 0 first.
    assert res.used[10:].tolist() == [0] * 30 and len(picks) == 4
    # With fallbacks to choose from (all innovations 1 m: every fix accepted), the same.
    both = lofo_sequential("single-best", np.zeros((40, 1)), cost, cost, out, groups,
                           weights=(1.0, 0.0), schedules={"select": PLAIN, "fb": FALLBACKS})  # fmt: skip
    assert both["fb"][0].used.tolist() == res.used.tolist()


def test_lock_rf_with_context_learns_that_a_slip_persists():
    # Two candidates; a flight alternates stretches where 0 or 1 locks. Frame features say
    # nothing; only the previous outcome does: after 0 slipped (innovation 40 m), 1 holds.
    rng = np.random.default_rng(0)
    rows, names = [], []
    for f in range(4):
        regime = 0
        for t in range(30):
            if t % 10 == 0 and t:
                regime = 1 - regime
            e = np.where(np.arange(2) == regime, 1.0, 40.0)
            rows.append(e)
            names.append(f"f{f}")
    err = np.asarray(rows)
    groups = np.array(names, dtype=object)
    out = _out(np.ones(err.shape), np.ones(err.shape), err + rng.uniform(0, 2, err.shape))
    X = rng.normal(size=(err.shape[0], 2))
    small = [{"n_estimators": 20}]
    ctx, plain = (
        lofo_sequential(kind, X, err, err, out, groups, weights=(1.0, 0.0),
                        schedules={"select": PLAIN}, grid=small)["select"][0].error.sum()
        for kind in ("lock-rf+prev", "lock-rf")
    )  # fmt: skip
    # Without context about half the frames are lost; with it (trained on 3 short flights, so
    # not the 2 slips a flight of a perfect rule) well under that.
    assert ctx < 0.6 * plain


def test_selection_data_charges_the_cpu_time_column_when_asked():
    rows = []
    for f in range(2):
        for p, wall, cpu in (("a+b+c", 10.0, 2.0), ("d+e+f", 5.0, 4.0)):
            rows.append(dict(frame=f, frame_name=f"f{f}", pipeline=p, label="", error_m=1.0,
                             runtime_ms=wall, confidence=1.0, valid=True, reason="",
                             cpu_ms=cpu, innovation_m=1.0))  # fmt: skip
    table = PerformanceTable.from_rows(rows)
    crit = Criteria.parse("error=0,time_ms=1")
    wall = SelectionData.from_table(table, crit)
    cpu = SelectionData.from_table(table, crit, time_column="cpu_ms")
    assert wall.cost[0].tolist() == [10.0, 5.0] and cpu.cost[0].tolist() == [2.0, 4.0]
    with pytest.raises(ConfigError, match="time column"):
        SelectionData.from_table(table, crit, time_column="gpu_ms")
    old = pd.DataFrame(rows).drop(columns=["cpu_ms", "innovation_m"])
    with pytest.raises(DataError, match="no column 'cpu_ms'"):
        SelectionData.from_table(old, crit, time_column="cpu_ms")
