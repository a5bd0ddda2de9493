"""What the cost-sensitive selectors share: the cost checks, the out-of-sample tuning loop and the
state head (see :mod:`mlauvv.selectors.costsensitive`)."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from mlauvv.errors import InputError, ModelFileError
from mlauvv.selectors.base import SelectorBase, state_list


def check_costs(costs: Any, n: int, candidates: Any, who: str) -> tuple[np.ndarray, np.ndarray]:
    if costs is None or candidates is None:
        raise InputError(
            f"{who}: fit needs costs=(n, k) and candidates=(k,) (it is cost-sensitive)"
        )
    cand = np.asarray([str(c) for c in candidates])
    c = np.asarray(costs, dtype=np.float64)
    if c.shape != (n, cand.size) or not np.all(np.isfinite(c)) or cand.size < 1:
        raise InputError(f"{who}: costs must be finite of shape ({n}, {cand.size}), got {c.shape}")
    return c, cand


def top_two(scores: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Columns of the best and the second-best score per row (higher is better; the first
    of equal scores wins; with one column both are that column)."""
    order = np.argsort(-scores, axis=1, kind="stable")
    return order[:, 0], order[:, min(1, scores.shape[1] - 1)]


def oob_mean_cost(choice: np.ndarray, costs: np.ndarray) -> float:
    """Mean cost of out-of-sample column choices ``(n,)`` on the training costs."""
    return float(costs[np.arange(costs.shape[0]), choice].mean())


class CostSelector(SelectorBase):
    """Shared fit prologue, inner-CV tuning and state of the cost-sensitive selectors."""

    uses_costs = True
    GRID: ClassVar[list[dict[str, Any]]] = []

    def fit(self, X: Any, y: Any, costs: Any = None, candidates: Any = None) -> CostSelector:
        X, y = self._validate_fit(X, y)
        c, cand = check_costs(costs, X.shape[0], candidates, self.registry_name)
        self.classes_ = cand
        grid = self.GRID if (self.tune and self.GRID and X.shape[0] >= 4) else [{}]
        self.__dict__.pop("_loo_order", None)  # k-NN's leave-one-out cache, per fit
        best: tuple[float, dict[str, Any], dict[str, Any], Any] | None = None
        for g in grid:
            self._fit_costs(X, c, **g)
            ranked = self._oob_scores(X, c)
            if ranked is None:
                choice = self._oob_choices(X, c)
                scores: np.ndarray | tuple[np.ndarray] = (choice,)
            else:
                choice, scores = np.argmax(ranked, axis=1), ranked
            score = oob_mean_cost(choice, c)
            if best is None or score < best[0]:
                best = (score, dict(g), self._fitted(), scores)
        assert best is not None  # the grid has at least one entry
        self.oob_cost_, self.chosen_params_, fitted, scores = best
        if isinstance(scores, np.ndarray):
            self.oob_choice_, self.oob_runner_up_ = top_two(scores)
        else:  # only a choice: no runner-up beyond it (a backup slot then does nothing)
            self.oob_choice_ = self.oob_runner_up_ = scores[0]
        self._restore(fitted)
        self.__dict__.pop("_loo_order", None)
        return self

    def _fit_costs(self, X: np.ndarray, costs: np.ndarray, **hp: Any) -> None:
        raise NotImplementedError  # pragma: no cover

    def _oob_scores(self, X: np.ndarray, costs: np.ndarray) -> np.ndarray | None:
        """``(n, k)`` out-of-sample scores of the candidates, higher is better; None (the
        default) for a subclass that gives only its choices (``_oob_choices``)."""
        return None

    def _oob_choices(self, X: np.ndarray, costs: np.ndarray) -> np.ndarray:
        raise NotImplementedError  # pragma: no cover

    _FITTED: ClassVar[tuple[str, ...]] = ()

    def _fitted(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self._FITTED}

    def _restore(self, fitted: dict[str, Any]) -> None:
        for k, v in fitted.items():
            setattr(self, k, v)

    def _hp(self, hp: dict[str, Any], name: str) -> Any:
        return hp.get(name, getattr(self, name))

    def _state_head(self) -> dict[str, Any]:
        return {**self._base_state(), "chosen_params": dict(self.chosen_params_)}

    def _set_head(self, state: dict[str, Any]) -> None:
        self._set_base_state(state)
        self.classes_ = np.asarray([str(c) for c in state_list(state, "classes")])
        cp = state.get("chosen_params", {})
        if not isinstance(cp, dict):
            raise ModelFileError("model state: 'chosen_params' must be an object")
        self.chosen_params_ = cp


def _softmax_min(pred: np.ndarray, scale: float) -> np.ndarray:
    """Probabilities favouring the least predicted cost; argmax == argmin(pred)."""
    z = -(pred - pred.min(axis=1, keepdims=True)) / max(scale, 1e-12)
    p = np.exp(z)
    return p / p.sum(axis=1, keepdims=True)
