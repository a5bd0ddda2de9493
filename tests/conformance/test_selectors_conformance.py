"""Conformance of every registered selector, built-in or third-party.

Each one: builds from the registry with defaults (keyword-only parameters, ``get_params``);
fits on features and per-class targets (with costs and candidates when it ``uses_costs``);
predicts only known pipelines; ``predict_proba`` is ``(n, len(classes_))`` with rows summing to
1 and ``argmax`` equal to ``predict`` (what the navigator relies on); is deterministic; refuses
NaN features and use before ``fit``; and round-trips through a model file.
"""

from __future__ import annotations

import inspect

import numpy as np
import pytest
from sklearn.exceptions import NotFittedError

from mlauvv.errors import InputError
from mlauvv.framework.core.registry import registries
from mlauvv.selectors.evaluation import fit_selector, predict_selector
from mlauvv.selectors.persistence import SelectorModel, load_model, save_model
from mlauvv.selectors.targets import SelectionData, make_targets
from selection_helpers import make_problem

NAMES = registries().selectors.names()
# Keep the suite fast: fewer iterations where a selector has such a knob.
QUICK = {"max_iter": 200, "generations": 5, "population": 8}


@pytest.fixture(scope="module")
def problem():
    table, feats = make_problem(10, seed=6)
    d = SelectionData.from_table(table).with_features(feats)
    y, cmap = make_targets(d, "class")
    return d, y, cmap


def _params(name):
    factory = registries().selectors[name].factory
    accepted = inspect.signature(factory).parameters
    return {k: v for k, v in QUICK.items() if k in accepted}


def _fit(name, problem):
    d, y, _ = problem
    return fit_selector(name, d, y, params=_params(name))


def _proba(sel, d):
    if getattr(sel, "needs_costs_to_predict", False):
        return sel.predict_proba(d.X, costs=d.cost)
    return sel.predict_proba(d.X)


@pytest.mark.parametrize("name", NAMES)
def test_constructor_is_keyword_only_and_params_round_trip(name):
    factory = registries().selectors[name].factory
    sig = inspect.signature(factory)
    assert all(p.kind == p.KEYWORD_ONLY for p in sig.parameters.values()), name
    sel = registries().selectors.create(name)
    assert set(sel.get_params()) == set(sig.parameters)
    assert type(sel)(**sel.get_params()).get_params() == sel.get_params()


@pytest.mark.parametrize("name", NAMES)
def test_predicts_known_pipelines_with_consistent_probabilities(name, problem):
    d, _, _ = problem
    sel = _fit(name, problem)
    pred = predict_selector(sel, d)
    assert pred.shape == (len(d),) and set(pred) <= set(d.pipelines)
    p = _proba(sel, d)
    assert p.shape == (len(d), len(sel.classes_))
    assert np.all(p >= 0) and np.allclose(p.sum(axis=1), 1.0)
    np.testing.assert_array_equal(np.asarray(sel.classes_)[p.argmax(axis=1)].astype(str), pred)


@pytest.mark.parametrize("name", NAMES)
def test_is_deterministic(name, problem):
    d, _, _ = problem
    a, b = _fit(name, problem), _fit(name, problem)
    np.testing.assert_array_equal(predict_selector(a, d), predict_selector(b, d))
    np.testing.assert_array_equal(_proba(a, d), _proba(b, d))


@pytest.mark.parametrize("name", NAMES)
def test_refuses_nan_features_and_use_before_fit(name, problem):
    d, y, _ = problem
    X = d.X.copy()
    X[0, 0] = np.nan
    with pytest.raises(InputError, match="NaN"):
        registries().selectors.create(name).fit(X, y)
    with pytest.raises(NotFittedError):
        registries().selectors.create(name).predict(d.X)


@pytest.mark.parametrize("name", NAMES)
def test_round_trips_through_a_model_file(name, problem, tmp_path):
    d, _, cmap = problem
    sel = _fit(name, problem)
    if not callable(getattr(type(sel), "_from_state", None)):
        pytest.skip(f"selector {name!r} does not support model files")
    model = SelectorModel(
        selector_name=name, selector=sel, pipelines=list(d.pipelines), feature_spec="stats8",
        feature_names=list(d.feature_names), target="class", class_map=cmap,
    )  # fmt: skip
    back = load_model(save_model(model, tmp_path / f"{name}.json"))
    np.testing.assert_array_equal(predict_selector(back.selector, d), predict_selector(sel, d))
    np.testing.assert_allclose(_proba(back.selector, d), _proba(sel, d), rtol=1e-12)
