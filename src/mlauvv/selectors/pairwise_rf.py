"""``pairwise-rf``: pairwise cost-sensitive random forests (SATzilla 2011).

See :mod:`mlauvv.selectors.costsensitive` for the family.
"""

from __future__ import annotations

import warnings
from itertools import combinations
from typing import Any, ClassVar

import numpy as np
from sklearn.ensemble import RandomForestClassifier

from mlauvv.errors import ModelFileError
from mlauvv.selectors.base import resolve_seed
from mlauvv.selectors.cost_base import CostSelector
from mlauvv.selectors.forest import FlatForest, TreeArrays, forest_arrays, forest_from_json


class PairwiseRFSelector(CostSelector):
    """Pairwise cost-sensitive random-forest classification (SATzilla 2011)."""

    registry_name = "pairwise-rf"
    GRID: ClassVar[list[dict[str, Any]]] = [{"max_features": "sqrt"}, {"max_features": 0.5}]
    _FITTED: ClassVar[tuple[str, ...]] = ("pairs_", "forests_", "constant_", "oob_", "_flat")

    def __init__(
        self,
        *,
        n_estimators: int = 60,
        max_features: str | float = "sqrt",
        min_samples_leaf: int = 1,
        tune: bool = True,
        random_state: int | np.random.Generator | None = 0,
    ) -> None:
        self.n_estimators = n_estimators
        self.max_features = max_features
        self.min_samples_leaf = min_samples_leaf
        self.tune = tune
        self.random_state = random_state

    def _fit_costs(self, X: np.ndarray, costs: np.ndarray, **hp: Any) -> None:
        seed = resolve_seed(self.random_state)
        self.pairs_: list[tuple[int, int]] = []
        self.forests_: list[list[TreeArrays] | None] = []
        self.constant_: list[float] = []
        self._flat: FlatForest | None = None
        n = X.shape[0]
        self.oob_ = np.full((n, costs.shape[1] * (costs.shape[1] - 1) // 2), 0.5)
        for q, (a, b) in enumerate(combinations(range(costs.shape[1]), 2)):
            diff = costs[:, a] - costs[:, b]
            keep = np.abs(diff) > 0
            label = (diff[keep] < 0).astype(np.int64)  # 1: a is cheaper
            self.pairs_.append((a, b))
            if label.size == 0 or label.min() == label.max():
                # One side always wins (or they always tie): a fixed vote, no forest.
                self.constant_.append(float(label[0]) if label.size else 0.5)
                self.forests_.append(None)
                self.oob_[:, q] = self.constant_[-1]
                continue
            rf = RandomForestClassifier(
                n_estimators=int(self.n_estimators),
                max_features=self._hp(hp, "max_features"),
                min_samples_leaf=int(self.min_samples_leaf),
                random_state=seed + a * 1009 + b,
                oob_score=True,
                n_jobs=1,
            )
            with warnings.catch_warnings():
                # A few instances in every bootstrap have no OOB vote: they stay neutral (0.5).
                warnings.simplefilter("ignore", UserWarning)
                rf.fit(X[keep], label, sample_weight=np.abs(diff[keep]))
            oob = rf.oob_decision_function_[:, 1]
            self.oob_[np.flatnonzero(keep), q] = np.where(np.isfinite(oob), oob, 0.5)
            self.forests_.append(forest_arrays(rf))
            self.constant_.append(float("nan"))

    def _pair_probs(self, X: np.ndarray) -> np.ndarray:
        out = np.empty((X.shape[0], len(self.pairs_)))
        fitted = [q for q, f in enumerate(self.forests_) if f is not None]
        for q, c in enumerate(self.constant_):
            if self.forests_[q] is None:
                out[:, q] = c
        if fitted:
            # Every pair's trees in one flat forest, walked once (built on first use).
            trees = [f for f in self.forests_ if f is not None]
            if getattr(self, "_flat", None) is None:
                self._flat = FlatForest([t for f in trees for t in f])
            flat = self._flat
            assert flat is not None
            self._flat_sizes = [len(f) for f in trees]
            v = flat.values(X)[:, :, 1]
            ends = np.cumsum(self._flat_sizes)
            for q, e, m in zip(fitted, ends, self._flat_sizes, strict=True):
                out[:, q] = v[:, e - m : e].mean(axis=1)
        return out

    def _oob_scores(self, X: np.ndarray, costs: np.ndarray) -> np.ndarray:
        return self._vote(self.oob_)

    def predict_proba(self, X: Any) -> np.ndarray:
        X = self._validate_predict(X)
        return self._vote(self._pair_probs(X))

    def _vote(self, pa: np.ndarray) -> np.ndarray:
        k = len(self.classes_)
        votes, soft = np.zeros((pa.shape[0], k)), np.zeros((pa.shape[0], k))
        for q, (a, b) in enumerate(self.pairs_):
            win_a = pa[:, q] > 0.5
            votes[:, a] += win_a
            votes[:, b] += ~win_a
            soft[:, a] += pa[:, q]
            soft[:, b] += 1 - pa[:, q]
        if k == 1:
            return np.ones((pa.shape[0], 1))
        # Hard votes decide (SATzilla); soft votes, scaled below one vote, break ties.
        score = votes + soft / (k * k)
        return score / score.sum(axis=1, keepdims=True)

    def _get_state(self) -> dict[str, Any]:
        return {
            **self._state_head(),
            "pairs": [list(p) for p in self.pairs_],
            "constant": [None if np.isnan(c) else c for c in self.constant_],
            "forests": [None if f is None else [t.to_json() for t in f] for f in self.forests_],
        }

    @classmethod
    def _from_state(cls, params: dict[str, Any], state: dict[str, Any]) -> PairwiseRFSelector:
        sel = cls(**params)
        sel._set_head(state)
        k, d = len(sel.classes_), sel.n_features_in_
        want = [list(p) for p in combinations(range(k), 2)]
        if state.get("pairs") != want:
            raise ModelFileError("model state: pairwise-rf 'pairs' do not match its classes")
        consts, forests = state.get("constant"), state.get("forests")
        if not (isinstance(consts, list) and isinstance(forests, list)) or not (
            len(consts) == len(forests) == len(want)
        ):
            raise ModelFileError("model state: pairwise-rf needs one forest or constant per pair")
        sel.pairs_ = [(int(p[0]), int(p[1])) for p in want]
        sel._flat = None
        sel.forests_ = []
        sel.constant_ = []
        for c, f in zip(consts, forests, strict=True):
            if f is None:
                if not isinstance(c, int | float) or not 0 <= c <= 1:
                    raise ModelFileError("model state: pairwise-rf constant vote must be in [0, 1]")
                sel.forests_.append(None)
                sel.constant_.append(float(c))
            else:
                sel.forests_.append(forest_from_json(f, d, 2))
                sel.constant_.append(float("nan"))
        return sel
