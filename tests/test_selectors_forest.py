"""Random forests as JSON tree arrays: the same predictions as scikit-learn, bad arrays refused."""

from __future__ import annotations

import json

import numpy as np
import pytest
from sklearn.ensemble import RandomForestClassifier, RandomForestRegressor

from mlauvv.errors import ModelFileError
from mlauvv.selectors.forest import forest_arrays, forest_from_json, forest_predict


@pytest.fixture(scope="module")
def xy():
    rng = np.random.default_rng(3)
    X = rng.normal(size=(150, 4)) * [1, 10, 100, 1e-3]
    return X, (X[:, 0] + X[:, 1] / 10 > 0).astype(int), np.column_stack([X[:, 0], X[:, 1] ** 2])


def test_classifier_and_multi_output_regressor_match_sklearn(xy):
    X, y, Y = xy
    Xt = np.random.default_rng(4).normal(size=(60, 4)) * [1, 10, 100, 1e-3]
    clf = RandomForestClassifier(n_estimators=7, random_state=0).fit(X, y)
    trees = forest_arrays(clf)
    np.testing.assert_allclose(forest_predict(trees, Xt), clf.predict_proba(Xt), atol=1e-12)
    reg = RandomForestRegressor(n_estimators=5, random_state=0).fit(X, Y)
    np.testing.assert_allclose(forest_predict(forest_arrays(reg), Xt), reg.predict(Xt), rtol=1e-12)
    # Through JSON and back: identical.
    back = forest_from_json(json.loads(json.dumps([t.to_json() for t in trees])), 4, 2)
    np.testing.assert_array_equal(forest_predict(back, Xt), forest_predict(trees, Xt))


def test_bad_tree_arrays_are_refused(xy):
    X, y, _ = xy
    doc = forest_arrays(RandomForestClassifier(n_estimators=1, random_state=0).fit(X, y))[0]
    doc = doc.to_json()
    cases = {
        "a cycle": {**doc, "left": [0, *doc["left"][1:]]},
        "child out of range": {**doc, "right": [10**6, *doc["right"][1:]]},
        "feature out of range": {**doc, "feature": [9, *doc["feature"][1:]]},
        "shape": {**doc, "threshold": doc["threshold"][:-1]},
        "non-finite": {**doc, "value": [[float("nan"), 1.0], *doc["value"][1:]]},
        "not numeric": {**doc, "left": "x"},
    }
    for _what, bad in cases.items():
        with pytest.raises(ModelFileError):
            forest_from_json([bad], 4, 2)
    with pytest.raises(ModelFileError, match="width|shape"):
        forest_from_json([doc], 4, 3)
    with pytest.raises(ModelFileError, match="non-empty list"):
        forest_from_json([], 4, 2)
