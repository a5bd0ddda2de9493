"""The field's cost-sensitive selectors: pairwise RF (SATzilla'11), per-algorithm RF, k-NN.

All learn from the training costs ``(n, k)`` of the ``k`` candidates (``uses_costs``), not only
from the best label, because what matters is how much a wrong choice costs:

* ``pairwise-rf``: one random-forest classifier per pair of candidates, "which of the two is
  cheaper", each instance weighted by the cost difference (SATzilla 2011, AutoFolio's
  default); the candidate with most votes wins (soft votes break ties);
* ``regression-rf``: a random-forest regression of every candidate's ``log10`` cost (or the
  raw cost) -- one multi-output forest, whose splits serve all candidates at once (k times
  cheaper than one forest per candidate) --, the predicted cheapest wins;
* ``knn``: standardised features, the ``n_neighbors`` nearest training instances, the candidate
  with the least mean cost over them wins (ISAC-like, without the clustering step).

With ``tune=True`` each chooses its hyperparameter from a small grid (``GRID``) by the cost of
its *out-of-sample* choices on its own training data: out-of-bag votes/predictions for the
forests (each tree judges the instances its bootstrap left out), leave-one-out neighbours for
k-NN. That is inner validation at the price of one fit per grid value instead of one per inner
fold; the outer test fold is never seen. ``oob_cost_`` is the mean cost of the kept value's
out-of-sample choices, ``oob_choice_`` those choices and ``oob_runner_up_`` the second-ranked
candidates (what a pre-solving schedule and its backup slot are chosen from). Out-of-bag costs are noisy judges between close settings: on QBF-2011 the pairwise
forests' out-of-bag choices showed half the timeouts that inner folds show, and choosing
max_features by them (0.5 in some folds) gave 0.899 closed gap where sqrt alone gives 0.911
(``auto`` compares approaches on inner folds instead). Forests are stored as JSON tree arrays
(:mod:`forest`).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from mlauvv.errors import ModelFileError
from mlauvv.selectors.base import state_array

# The families live in their own modules; their import path here is kept (registry, callers).
from mlauvv.selectors.cost_base import (
    CostSelector,
    _softmax_min,
    check_costs,
    oob_mean_cost,
    top_two,
)
from mlauvv.selectors.pairwise_rf import PairwiseRFSelector
from mlauvv.selectors.regression_rf import RegressionRFSelector

__all__ = [
    "CostSelector",
    "KNNSelector",
    "PairwiseRFSelector",
    "RegressionRFSelector",
    "_softmax_min",
    "check_costs",
    "oob_mean_cost",
    "top_two",
]


class KNNSelector(CostSelector):
    """Cost-sensitive k nearest neighbours on standardised features (ISAC-like)."""

    registry_name = "knn"
    GRID: ClassVar[list[dict[str, Any]]] = [{"n_neighbors": k} for k in (3, 8, 20)]
    _FITTED: ClassVar[tuple[str, ...]] = ("k_", "mean_", "std_", "Z_", "logc_")

    def __init__(
        self,
        *,
        n_neighbors: int = 8,
        tune: bool = True,
        random_state: int | np.random.Generator | None = 0,
    ) -> None:
        self.n_neighbors = n_neighbors
        self.tune = tune
        self.random_state = random_state

    def _fit_costs(self, X: np.ndarray, costs: np.ndarray, **hp: Any) -> None:
        self.k_ = max(1, min(int(self._hp(hp, "n_neighbors")), X.shape[0] - 1 or 1))
        self.mean_ = X.mean(axis=0)
        sd = X.std(axis=0)
        self.std_ = np.where(sd > 0, sd, 1.0)
        self.Z_ = (X - self.mean_) / self.std_
        # log costs: a neighbour's timeout should not drown every other neighbour's runtime.
        self.logc_ = np.log10(costs - min(costs.min(), 0.0) + 1.0)

    def _oob_scores(self, X: np.ndarray, costs: np.ndarray) -> np.ndarray:
        # Leave-one-out: each training instance's neighbours among the others.
        order: np.ndarray | None = self.__dict__.get("_loo_order")
        if order is None or order.shape[0] != X.shape[0]:
            d2 = self._d2(self.Z_)
            np.fill_diagonal(d2, np.inf)
            order = np.argsort(d2, axis=1, kind="stable")
            self.__dict__["_loo_order"] = order
        k = min(self.k_, X.shape[0] - 1)
        return -self.logc_[order[:, :k]].mean(axis=1)

    def _d2(self, Z: np.ndarray) -> np.ndarray:
        # |z|^2 + |t|^2 - 2 z.t: one matrix product instead of an (n, m, d) difference array.
        return (Z * Z).sum(1)[:, None] + (self.Z_ * self.Z_).sum(1)[None, :] - 2.0 * Z @ self.Z_.T

    def predict_proba(self, X: Any) -> np.ndarray:
        X = self._validate_predict(X)
        d2 = self._d2((X - self.mean_) / self.std_)
        nn = np.argsort(d2, axis=1, kind="stable")[:, : self.k_]
        mean = self.logc_[nn].mean(axis=1)
        return _softmax_min(mean, 0.05)

    def _get_state(self) -> dict[str, Any]:
        return {
            **self._state_head(),
            "k": int(self.k_),
            "mean": self.mean_.tolist(),
            "std": self.std_.tolist(),
            "Z": self.Z_.tolist(),
            "logc": self.logc_.tolist(),
        }

    @classmethod
    def _from_state(cls, params: dict[str, Any], state: dict[str, Any]) -> KNNSelector:
        sel = cls(**params)
        sel._set_head(state)
        d, k = sel.n_features_in_, len(sel.classes_)
        sel.mean_ = state_array(state, "mean", ndim=1)
        sel.std_ = state_array(state, "std", ndim=1)
        sel.Z_ = state_array(state, "Z", ndim=2)
        sel.logc_ = state_array(state, "logc", ndim=2)
        n = sel.Z_.shape[0]
        if sel.mean_.shape != (d,) or sel.std_.shape != (d,) or sel.Z_.shape[1] != d:
            raise ModelFileError("model state: knn feature arrays disagree with n_features_in")
        if sel.logc_.shape != (n, k) or np.any(sel.std_ <= 0):
            raise ModelFileError("model state: knn cost table or scales are inconsistent")
        kk = state.get("k")
        if not isinstance(kk, int) or not 1 <= kk <= n:
            raise ModelFileError(f"model state: knn 'k' must be in [1, {n}]")
        sel.k_ = kk
        return sel
