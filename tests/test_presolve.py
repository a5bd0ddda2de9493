"""Pre-solving schedules: PAR10 accounting on the tiny scenario against hand-computed values,
the schedule search, the evaluation's rows, model files with a schedule, and bad ones."""

from __future__ import annotations

import json

import numpy as np
import pytest

from aslib_helpers import write_tiny
from mlauvv.errors import ConfigError, ModelFileError
from mlauvv.selectors.aslib_model import scenario_features, train_scenario_model
from mlauvv.selectors.aslib_read import read_scenario
from mlauvv.selectors.foldeval import evaluate_scenario, predict_columns
from mlauvv.selectors.persistence import load_model, save_model
from mlauvv.selectors.presolve import Schedule, Slot, choose_schedule, uniform_schedule


@pytest.fixture
def tiny(tmp_path):
    # cutoff 10 (PAR10 100); cost [[2, 5], [100, 3], [100, 9.5], [100, 1]]; feature cost
    # [1.5, 1.5, 1.5, 1.0]; i4 presolved by feature step 'base' at 1.0 (see aslib_helpers).
    return read_scenario(write_tiny(tmp_path / "tiny"))


ROWS = np.arange(4)
B = np.array([1, 1, 1, 1])  # always algorithm B


def test_schedule_par10_by_hand(tiny):
    s = Schedule((Slot("A", 2.5), Slot("B", 1.0)))
    # i1: A solves in 2 <= 2.5 -> 2. i2: A fails, B 3 > 1; then 2.5 + 1 + 1.5 features + 3 = 8.
    # i3: 3.5 + 1.5 + 9.5 > 10 -> 100. i4: A crashes, B solves in 1 <= 1 -> 2.5 + 1 = 3.5.
    np.testing.assert_allclose(tiny.charged(ROWS, B, schedule=s), [2, 8, 100, 3.5])
    # Without features: i2 3.5 + 3 = 6.5; i3 3.5 + 9.5 = 13 > 10 -> 100.
    np.testing.assert_allclose(
        tiny.charged(ROWS, B, features=False, schedule=s), [2, 6.5, 100, 3.5]
    )
    assert tiny.charged(ROWS, B, schedule=s).mean() == pytest.approx((2 + 8 + 100 + 3.5) / 4)


def test_schedule_then_feature_presolved_and_the_cutoff_edge(tiny):
    # A for 0.5 s solves nothing: everyone pays 0.5 first. i1 0.5 + 1.5 + 5 = 7, i2 5,
    # i3 100, i4 presolved by its feature step at 0.5 + 1 = 1.5.
    s = Schedule((Slot("A", 0.5),))
    np.testing.assert_allclose(tiny.charged(ROWS, B, schedule=s), [7, 5, 100, 1.5])
    # i2 with A for 5.5 s: 5.5 + 1.5 + 3 = 10 == cutoff is still solved; 5.6 s is a timeout.
    assert tiny.charged(ROWS[1:2], B[:1], schedule=Schedule((Slot("A", 5.5),)))[0] == 10
    assert tiny.charged(ROWS[1:2], B[:1], schedule=Schedule((Slot("A", 5.6),)))[0] == 100
    # An empty schedule changes nothing.
    np.testing.assert_array_equal(tiny.charged(ROWS, B, schedule=Schedule()), tiny.charged(ROWS, B))


def test_a_schedule_reaching_the_cutoff_or_naming_a_stranger_is_refused(tiny):
    with pytest.raises(ConfigError, match="cutoff"):
        tiny.charged(ROWS, B, schedule=Schedule((Slot("A", 6.0), Slot("B", 4.0))))
    with pytest.raises(ConfigError, match="'Z'"):
        tiny.charged(ROWS, B, schedule=Schedule((Slot("Z", 1.0),)))


def _problem():
    # cutoff 1000: algorithm 0 solves instance 0 in 0.5 s, which the selector gets wrong
    # (after = penalty); algorithm 1 solves nothing within 20 s; the others cost 10 after.
    cost = np.array([[0.5, 50.0], [30.0, 40.0], [30.0, 40.0], [30.0, 40.0]])
    after = np.array([10000.0, 10.0, 10.0, 10.0])
    return cost, after


def test_uniform_search_finds_the_rescue_slot():
    cost, after = _problem()
    s = choose_schedule(cost, after, ["a", "b"], cutoff=1000.0, penalty=10000.0)
    # The smallest grid budget >= 0.5 s (1000 * 1e-4 * 200 ** (7 / 23) = 0.501 s), a alone.
    assert [x.algorithm for x in s.slots] == ["a"] and 0.5 <= s.slots[0].budget < 0.6
    assert uniform_schedule(cost, ["a", "b"], 45.0).describe() == "a 45 s, b 45 s"
    # Rescuing instance 0 saves 0.6 - 0.5 but costs the others 3 x 0.5: no schedule.
    after = np.array([0.6, 10.0, 10.0, 10.0])
    assert not choose_schedule(cost, after, ["a", "b"], cutoff=1000.0, penalty=1e4)


def test_greedy_search_and_bad_search_options():
    cost, after = _problem()
    s = choose_schedule(cost, after, ["a", "b"], cutoff=1000.0, penalty=1e4, search="greedy")
    assert [x.algorithm for x in s.slots] == ["a"] and 0.5 <= s.slots[0].budget < 1.0
    with pytest.raises(ConfigError, match="uniform or greedy"):
        choose_schedule(cost, after, ["a", "b"], cutoff=1000.0, penalty=1e4, search="mip")
    with pytest.raises(ConfigError, match="max_share"):
        choose_schedule(cost, after, ["a", "b"], cutoff=1000.0, penalty=1e4, max_share=1.5)


def test_evaluation_reports_both_rows_with_schedules(tiny):
    rep = evaluate_scenario(tiny, ["single-best", "oracle"], presolve="both")
    names = [s.selector for s in rep.scores]
    assert names == ["single-best", "single-best+presolve", "oracle"]  # never the oracle
    by = {s.selector: s for s in rep.scores}
    assert by["single-best"].schedules is None and by["single-best"].schedule == "-"
    assert len(by["single-best+presolve"].schedules) == 2  # one per fold
    doc = rep.to_dict()["selectors"]["single-best+presolve"]
    assert "schedule" in doc and isinstance(doc["schedules"], list)
    with pytest.raises(ConfigError, match="presolve"):
        evaluate_scenario(tiny, ["single-best"], presolve="sometimes")


def _model_with_schedule(tiny):
    m = train_scenario_model(tiny, "knn", params={"n_neighbors": 1, "tune": False})
    m.schedule = Schedule((Slot("A", 2.5), Slot("B", 1.0)))
    return m


def test_model_file_round_trip_keeps_the_schedule(tiny, tmp_path):
    m = _model_with_schedule(tiny)
    back = load_model(save_model(m, tmp_path / "m.json"), check_pipelines=False)
    assert back.schedule == m.schedule and back.aslib and back.criteria["cutoff"] == 10.0
    X = scenario_features(back, tiny)
    assert np.isfinite(X).all()  # i3's missing f2 filled with the training median
    np.testing.assert_array_equal(
        predict_columns(back.selector, tiny, ROWS, X), predict_columns(m.selector, tiny, ROWS, X)
    )
    with pytest.raises(ModelFileError, match="features are the scenario's"):
        back.extractor()


@pytest.mark.parametrize(
    ("schedule", "match"),
    [
        ({"A": 1}, "must be a list"),
        ([{"algorithm": "Z", "budget": 1}], "'Z' is not among"),
        ([{"algorithm": "A", "budget": -1}], "budget must be seconds > 0"),
        ([{"algorithm": "A", "budget": True}], "budget must be seconds > 0"),
        ([{"algorithm": "A"}], "exactly 'algorithm' and 'budget'"),
        ([{"algorithm": "A", "budget": 1}, {"algorithm": "A", "budget": 2}], "twice"),
        ([{"algorithm": "A", "budget": 6}, {"algorithm": "B", "budget": 4}], "cutoff"),
    ],
)
def test_malformed_schedule_in_a_model_file_is_one_clear_error(tiny, tmp_path, schedule, match):
    path = save_model(_model_with_schedule(tiny), tmp_path / "m.json")
    doc = json.loads(path.read_text())
    doc["schedule"] = schedule
    path.write_text(json.dumps(doc))
    with pytest.raises(ModelFileError, match=match) as exc:
        load_model(path, check_pipelines=False)
    assert str(path) in str(exc.value) and "\n" not in str(exc.value)


def _cli(args, capsys):
    from mlauvv.cli import main

    rc = main([str(a) for a in args])
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_select_eval_aslib_reports_the_schedule_column_and_saves_and_judges_models(
    tmp_path, capsys
):
    root = write_tiny(tmp_path / "tiny")
    rc, text, err = _cli(
        ["select-eval", "--aslib", root, "--selectors", "single-best", "--json",
         tmp_path / "r.json"], capsys,
    )  # fmt: skip
    assert rc == 0, err
    assert "pre-solving schedule" in text and "single-best+presolve" in text
    doc = json.loads((tmp_path / "r.json").read_text())["selectors"]
    assert doc["single-best"]["schedules"] is None
    assert len(doc["single-best+presolve"]["schedules"]) == 2
    rc, text, err = _cli(["select-eval", "--aslib", root, "--presolve", "off"], capsys)
    assert rc == 0 and "+presolve" not in text and "pre-solving schedule" not in text
    model = tmp_path / "m.json"
    rc, text, err = _cli(
        ["select-eval", "--aslib", root, "--selectors", "knn", "--save-model", model], capsys
    )
    assert rc == 0, err
    assert load_model(model, check_pipelines=False).aslib
    rc, text, err = _cli(["select-eval", "--aslib", root, "--model", model], capsys)
    assert rc == 0 and "closed gap" in text, err
    doc = json.loads(model.read_text())
    doc["schedule"] = [{"algorithm": "A", "budget": "ten"}]
    model.write_text(json.dumps(doc))
    rc, text, err = _cli(["select-eval", "--aslib", root, "--model", model], capsys)
    assert rc == 2 and "budget must be seconds > 0" in err and str(model) in err
    assert len(err.strip().splitlines()) == 1
    rc, _, err = _cli(["select-eval", "--aslib", root, "--presolve", "maybe"], capsys)
    assert rc == 2 and "--presolve 'maybe'" in err


def test_auto_compares_approaches_on_the_same_inner_folds():
    from mlauvv.selectors.auto import AutoSelector

    rng = np.random.default_rng(0)
    X = rng.normal(size=(60, 3))
    # Algorithm 'a' is cheap where x0 > 0, 'b' elsewhere: a feature any approach can learn.
    cost = np.where(X[:, :1] > 0, [[1.0, 50.0]], [[50.0, 1.0]])
    y = np.array(["a", "b"])[cost.argmin(1)]
    fit = dict(costs=cost, candidates=["a", "b"])
    sel = AutoSelector(approaches="knn,regression-rf", margin=1e9).fit(X, y, **fit)
    # An impossible margin keeps the first approach; both were scored on the inner folds.
    assert sel.chosen_ == "knn" and set(sel.inner_scores_) == {"knn", "regression-rf"}
    assert sel.oob_choice_.shape == (60,) and sel.inner_scores_["knn"] < 10
    free = AutoSelector(approaches="knn,regression-rf", margin=-1e9).fit(X, y, **fit)
    assert free.chosen_ == min(free.inner_scores_, key=free.inner_scores_.get)
    # The default prefers no approach: the least inner cost wins, whichever is listed first.
    for order in ("knn,regression-rf", "regression-rf,knn"):
        d = AutoSelector(approaches=order).fit(X, y, **fit)
        assert d.chosen_ == min(d.inner_scores_, key=d.inner_scores_.get)
        assert d.oob_runner_up_.shape == (60,) and np.all(d.oob_runner_up_ != d.oob_choice_)
    with pytest.raises(ConfigError, match="inner_folds"):
        AutoSelector(inner_folds=1).fit(X, y, **fit)
