"""Random forests as plain arrays: JSON-able, validated on load, predicted without sklearn.

A fitted sklearn forest is reduced to, per tree, ``left``/``right`` child indices (-1 at a
leaf), ``feature``, ``threshold`` and ``value`` (a leaf's class fractions or mean). Prediction
walks those arrays (vectorised over rows, one step per tree level) with the same comparison
sklearn makes (``float32(x) <= threshold``), so a fitted and a reloaded selector agree exactly.
Nothing is unpickled: a model file holds numbers, checked for shape, range and acyclicity.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from mlauvv.errors import ModelFileError


@dataclass
class TreeArrays:
    left: np.ndarray
    right: np.ndarray
    feature: np.ndarray
    threshold: np.ndarray
    value: np.ndarray
    """``(nodes, m)``: class fractions (classifier) or the mean (regressor, m = 1)."""

    def apply(self, X32: np.ndarray) -> np.ndarray:
        """Leaf index of each row of ``X32`` (float32 features widened to float64)."""
        n = X32.shape[0]
        node = np.zeros(n, dtype=np.int64)
        rows = np.arange(n)
        while True:
            lft = self.left[node]
            inner = lft >= 0
            if not inner.any():
                return node
            f = np.where(inner, self.feature[node], 0)
            go_left = X32[rows, f] <= self.threshold[node]
            node = np.where(inner, np.where(go_left, lft, self.right[node]), node)

    def predict(self, X32: np.ndarray) -> np.ndarray:
        return self.value[self.apply(X32)]

    def to_json(self) -> dict[str, Any]:
        return {
            "left": self.left.tolist(),
            "right": self.right.tolist(),
            "feature": self.feature.tolist(),
            "threshold": self.threshold.tolist(),
            "value": self.value.tolist(),
        }

    @classmethod
    def from_json(cls, doc: Any, n_features: int, width: int) -> TreeArrays:
        if not isinstance(doc, dict):
            raise ModelFileError("model state: a tree must be an object")
        try:
            left = np.asarray(doc["left"], dtype=np.int64)
            right = np.asarray(doc["right"], dtype=np.int64)
            feat = np.asarray(doc["feature"], dtype=np.int64)
            thr = np.asarray(doc["threshold"], dtype=np.float64)
            val = np.asarray(doc["value"], dtype=np.float64)
        except (KeyError, TypeError, ValueError):
            raise ModelFileError(
                "model state: a tree's arrays are missing or not numeric"
            ) from None
        m = left.size
        if m == 0 or any(a.shape != (m,) for a in (right, feat, thr)) or val.shape != (m, width):
            raise ModelFileError("model state: a tree's arrays disagree in shape")
        inner = left >= 0
        idx = np.arange(m)
        # Children must point forward (sklearn numbers nodes depth-first), so walks end.
        if np.any(inner & ((left <= idx) | (right <= idx) | (left >= m) | (right >= m))):
            raise ModelFileError("model state: a tree's child indices are out of range")
        if np.any(~inner & (right >= 0)) or np.any(inner & ((feat < 0) | (feat >= n_features))):
            raise ModelFileError("model state: a tree's split features are out of range")
        if not (np.all(np.isfinite(thr[inner])) and np.all(np.isfinite(val))):
            raise ModelFileError("model state: a tree holds NaN or inf")
        return cls(left, right, feat, np.where(inner, thr, 0.0), val)


def forest_arrays(forest: Any) -> list[TreeArrays]:
    """The trees of a fitted sklearn forest: a single-output classifier (``value`` the class
    fractions) or a regressor, single- or multi-output (``value`` the outputs' means)."""
    out = []
    regressor = not hasattr(forest, "classes_")
    for est in forest.estimators_:
        t = est.tree_
        if regressor:
            val = np.asarray(t.value[:, :, 0], dtype=np.float64)
        else:  # counts (old sklearn) or fractions -> fractions
            val = np.asarray(t.value[:, 0, :], dtype=np.float64)
            val = val / np.maximum(val.sum(axis=1, keepdims=True), 1e-300)
        out.append(
            TreeArrays(
                left=np.asarray(t.children_left, dtype=np.int64),
                right=np.asarray(t.children_right, dtype=np.int64),
                feature=np.asarray(t.feature, dtype=np.int64),
                threshold=np.asarray(t.threshold, dtype=np.float64),
                value=val,
            )
        )
    return out


class FlatForest:
    """Many trees (of one or several forests) as one set of arrays, walked all at once.

    One step per tree level for every (row, tree) pair together: a frame's choice costs a few
    dozen numpy operations however many trees there are, not a Python loop over trees (a
    pairwise selector over 9 candidates holds 36 forests).
    """

    def __init__(self, trees: list[TreeArrays]) -> None:
        sizes = np.array([t.left.size for t in trees])
        off = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)

        def cat(get):
            return np.concatenate([get(t, o) for t, o in zip(trees, off, strict=True)])

        self.left = cat(lambda t, o: np.where(t.left >= 0, t.left + o, -1))
        self.right = cat(lambda t, o: np.where(t.left >= 0, t.right + o, -1))
        self.feature = cat(lambda t, o: np.where(t.left >= 0, t.feature, 0))
        self.threshold = cat(lambda t, o: t.threshold)
        self.value = cat(lambda t, o: t.value)
        self.roots = off

    def leaves(self, X: np.ndarray) -> np.ndarray:
        """``(n, n_trees)`` leaf indices (sklearn's comparison: ``float32(x) <= threshold``)."""
        X32 = np.asarray(X, dtype=np.float32).astype(np.float64)
        node = np.repeat(self.roots[None, :], X32.shape[0], axis=0)
        rows = np.arange(X32.shape[0])[:, None]
        while True:
            lft = self.left[node]
            inner = lft >= 0
            if not inner.any():
                return node
            go_left = X32[rows, self.feature[node]] <= self.threshold[node]
            node = np.where(inner, np.where(go_left, lft, self.right[node]), node)

    def values(self, X: np.ndarray) -> np.ndarray:
        """``(n, n_trees, m)`` leaf values."""
        return self.value[self.leaves(X)]


def forest_predict(trees: list[TreeArrays] | FlatForest, X: np.ndarray) -> np.ndarray:
    """Mean over trees of the leaf values, ``(n, m)``."""
    flat = trees if isinstance(trees, FlatForest) else FlatForest(trees)
    return flat.values(X).mean(axis=1)


def forest_from_json(doc: Any, n_features: int, width: int) -> list[TreeArrays]:
    if not isinstance(doc, list) or not doc:
        raise ModelFileError("model state: a forest must be a non-empty list of trees")
    return [TreeArrays.from_json(t, n_features, width) for t in doc]
