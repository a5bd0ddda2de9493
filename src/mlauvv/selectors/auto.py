"""``auto``: picks the selection approach per scenario by inner cross-validation (AutoFolio's
idea, without its configurator).

Each approach in ``approaches`` is fitted on the training data with its own tuning, and scored by
the mean cost of its out-of-sample choices there (``oob_cost_``: out-of-bag for the forests,
leave-one-out for k-NN); the cheapest approach is kept as it was fitted. The outer test fold is
never seen.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mlauvv.errors import ConfigError, ModelFileError
from mlauvv.selectors.base import SelectorBase, resolve_seed
from mlauvv.selectors.costsensitive import check_costs


def _factories() -> dict[str, Any]:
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
        random_state: int | np.random.Generator | None = 0,
    ) -> None:
        self.approaches = approaches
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
        fitted = {}
        for a in names:
            fitted[a] = facts[a](random_state=seed).fit(X, y, costs=c, candidates=cand)
        self.inner_scores_ = {a: float(m.oob_cost_) for a, m in fitted.items()}
        self.chosen_ = min(names, key=lambda a: self.inner_scores_[a])
        self.model_ = fitted[self.chosen_]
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
