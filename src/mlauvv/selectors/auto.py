"""``auto``: picks the selection approach per scenario by inner cross-validation (AutoFolio's
idea, without its configurator).

Each approach in ``approaches`` is scored by the total cost of its choices over
``inner_folds`` folds of the training data (defaults, no tuning, to keep it affordable); the
cheapest is then refit on all the training data with its own inner-CV tuning. The outer test
fold is never seen.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mlauvv.errors import ConfigError, ModelFileError
from mlauvv.selectors.base import SelectorBase, resolve_seed
from mlauvv.selectors.costsensitive import check_costs, inner_cv_cost


def _factories() -> dict[str, type]:
    from mlauvv.selectors.costsensitive import (
        KNNSelector,
        PairwiseRFSelector,
        RegressionRFSelector,
    )

    return {c.registry_name: c for c in (PairwiseRFSelector, RegressionRFSelector, KNNSelector)}


class AutoSelector(SelectorBase):
    """The approach (of ``approaches``, comma-separated) with least inner-CV cost."""

    registry_name = "auto"
    uses_costs = True

    def __init__(
        self,
        *,
        approaches: str = "pairwise-rf,regression-rf,knn",
        inner_folds: int = 3,
        random_state: int | np.random.Generator | None = 0,
    ) -> None:
        self.approaches = approaches
        self.inner_folds = inner_folds
        self.random_state = random_state

    def _approaches(self) -> list[str]:
        names = [a.strip() for a in str(self.approaches).split(",") if a.strip()]
        known = _factories()
        bad = [a for a in names if a not in known]
        if not names or bad:
            raise ConfigError(f"auto: approaches {bad or names} not among {sorted(known)}")
        return names

    def fit(self, X: Any, y: Any, costs: Any = None, candidates: Any = None) -> AutoSelector:
        X, y = self._validate_fit(X, y)
        c, cand = check_costs(costs, X.shape[0], candidates, "auto")
        seed = resolve_seed(self.random_state)
        names, facts = self._approaches(), _factories()
        scores = {}
        if len(names) > 1 and X.shape[0] >= 2 * self.inner_folds:
            for a in names:
                make = lambda a=a: facts[a](tune=False, random_state=seed)  # noqa: E731
                scores[a] = inner_cv_cost(make, X, y, c, cand, self.inner_folds, seed)
            self.chosen_ = min(names, key=lambda a: scores[a])
        else:
            self.chosen_ = names[0]
        self.inner_scores_ = scores
        self.model_ = facts[self.chosen_](random_state=seed, inner_folds=self.inner_folds)
        self.model_.fit(X, y, costs=c, candidates=cand)
        self.classes_ = self.model_.classes_
        return self

    def predict_proba(self, X: Any) -> np.ndarray:
        X = self._validate_predict(X)
        return self.model_.predict_proba(X)

    def _get_state(self) -> dict[str, Any]:
        return {
            **self._base_state(),
            "chosen": self.chosen_,
            "model_params": self.model_.get_params(),
            "model": self.model_._get_state(),
        }

    @classmethod
    def _from_state(cls, params: dict[str, Any], state: dict[str, Any]) -> AutoSelector:
        sel = cls(**params)
        sel._set_base_state(state)
        facts = _factories()
        chosen = state.get("chosen")
        if chosen not in facts or chosen not in sel._approaches():
            raise ModelFileError(f"model state: auto 'chosen' {chosen!r} is not an approach")
        mp, ms = state.get("model_params"), state.get("model")
        if not isinstance(mp, dict) or not isinstance(ms, dict):
            raise ModelFileError("model state: auto needs 'model_params' and 'model' objects")
        sel.chosen_ = chosen
        sel.model_ = facts[chosen]._from_state(mp, ms)
        sel.classes_ = sel.model_.classes_
        sel.inner_scores_ = {}
        if [str(c) for c in sel.classes_] != [str(c) for c in state["classes"]]:
            raise ModelFileError("model state: auto's classes differ from its model's")
        return sel
