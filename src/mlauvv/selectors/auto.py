"""``auto``: picks the selection approach per scenario by inner cross-validation (AutoFolio's
idea, without its configurator).

Every approach in ``approaches`` is fitted on the same ``inner_folds`` seeded folds of the
training data (with its default hyperparameters) and judged by the cost of its choices on the
inner held-out folds: a paired comparison, instance by instance. The approach with the least
inner cost is chosen; with a ``margin`` > 0 the first approach listed is kept unless another
one's mean cost is lower by more than ``margin`` paired standard errors. The default is 0 (no
approach preferred): the earlier default (1, with ``regression-rf`` listed first) was set after
seeing a full cross-validation table of the shared ASlib scenarios, a peek at their test folds.
The chosen approach is then fitted, with its own tuning, on all the training data. Its
inner-fold choices and runner-ups are ``oob_choice_`` / ``oob_runner_up_`` (what a pre-solving
schedule and its backup slot are chosen from). The outer test fold is never seen.

Out-of-bag costs are not used to compare approaches: on QBF-2011 the pairwise forests'
out-of-bag choices showed half the timeouts that inner folds show, which made ``auto`` favour
the pairwise approach where it was not the better one (SAT11-HAND: 0.660 against 0.693).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mlauvv.errors import ConfigError, ModelFileError
from mlauvv.selectors.base import SelectorBase, resolve_seed
from mlauvv.selectors.costsensitive import check_costs, top_two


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
        approaches: str = "regression-rf,pairwise-rf,knn",
        inner_folds: int = 3,
        margin: float = 0.0,
        random_state: int | np.random.Generator | None = 0,
    ) -> None:
        self.approaches = approaches
        self.inner_folds = inner_folds
        self.margin = margin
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
        n = X.shape[0]
        k = int(self.inner_folds)
        if k < 2:
            raise ConfigError(f"auto: inner_folds must be >= 2, got {self.inner_folds}")
        self.inner_scores_: dict[str, float] = {}
        inner: dict[str, np.ndarray] = {}
        if len(names) > 1 and n >= 2 * k:
            from sklearn.model_selection import KFold

            second: dict[str, np.ndarray] = {}
            for a in names:
                inner[a] = np.empty(n, dtype=np.int64)
                second[a] = np.empty(n, dtype=np.int64)
            for tr, te in KFold(k, shuffle=True, random_state=seed).split(X):
                for a in names:
                    # Untuned inside the inner folds (each approach's defaults): the
                    # comparison costs about one tuned fit of the slowest approach.
                    m = facts[a](tune=False, random_state=seed)
                    m.fit(X[tr], y[tr], costs=c[tr], candidates=cand)
                    # The approaches' classes are the candidates, in order: top two columns.
                    inner[a][te], second[a][te] = top_two(m.predict_proba(X[te]))
            paid = {a: c[np.arange(n), inner[a]] for a in names}
            self.inner_scores_ = {a: float(v.mean()) for a, v in paid.items()}
            self.chosen_ = names[0]
            best = min(names, key=lambda a: self.inner_scores_[a])
            diff = paid[names[0]] - paid[best]
            se = float(diff.std(ddof=1) / np.sqrt(n)) if n > 1 else 0.0
            if diff.mean() > self.margin * se:
                self.chosen_ = best
        else:
            self.chosen_ = names[0]
        # Refitted with its own tuning: deploying the untuned defaults judged above gave
        # 0.774 closed gap on CSP-2010, where regression-rf (tuned) gives 0.802.
        self.model_ = facts[self.chosen_](random_state=seed).fit(X, y, costs=c, candidates=cand)
        if self.chosen_ in inner:
            self.oob_choice_, self.oob_runner_up_ = inner[self.chosen_], second[self.chosen_]
        else:
            self.oob_choice_ = self.model_.oob_choice_
            self.oob_runner_up_ = self.model_.oob_runner_up_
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
