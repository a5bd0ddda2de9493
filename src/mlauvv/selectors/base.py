"""What every selector shares: input checks, class bookkeeping, model-file state hooks.

A selector is a scikit-learn classifier from features ``X`` ``(n, d)`` float64 to pipeline
names: ``fit(X, y)``, ``predict(X) -> (n,)``, ``predict_proba(X) -> (n, len(classes_))``.
Selectors whose choice depends on the performance table (``single-best``, ``oracle``,
``random`` over all candidates) set ``uses_costs = True`` and also accept
``fit(X, y, costs=(n, k), candidates=(k,))``; the oracle further needs ``costs`` at predict time
(``needs_costs_to_predict``).

Persistence: ``_get_state()`` returns a JSON-able dict of the learned state, and
``_from_state(params, state)`` rebuilds a fitted selector from it (see ``persistence.py``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_is_fitted, validate_data

from mlauvv.errors import InputError, ModelFileError


def check_finite_features(X: Any, who: str) -> None:
    """Refuse NaN/inf feature rows with a message naming them (InputError is a ValueError)."""
    arr = np.asarray(X) if not hasattr(X, "toarray") else None
    if arr is None or arr.dtype.kind not in "fc":
        return
    if arr.ndim == 2 and arr.size and not np.all(np.isfinite(arr)):
        rows = np.flatnonzero(~np.all(np.isfinite(arr), axis=1))
        raise InputError(
            f"{who}: feature row(s) {rows[:10].tolist()} contain NaN or inf; features must be "
            "finite (a constant frame through an extractor that cannot describe it?)"
        )


def resolve_seed(random_state: int | np.random.Generator | None) -> int:
    """An int seed from an int or an injected Generator (one draw); None means seed 0.

    None is not "fresh entropy" here: selectors must be reproducible unless a caller injects
    a Generator on purpose.
    """
    if random_state is None:
        return 0
    if isinstance(random_state, np.random.Generator):
        return int(random_state.integers(0, 2**31 - 1))
    if isinstance(random_state, int | np.integer) and not isinstance(random_state, bool):
        return int(random_state)
    raise InputError(f"random_state must be an int or numpy Generator, got {random_state!r}")


class SelectorBase(ClassifierMixin, BaseEstimator):
    """Shared ``fit`` prologue and ``predict`` from ``predict_proba``."""

    uses_costs = False
    needs_costs_to_predict = False
    name = ""  # set by the registry to the name the selector is registered under

    def _validate_fit(self, X: Any, y: Any) -> tuple[np.ndarray, np.ndarray]:
        check_finite_features(X, f"selector {self.name or type(self).__name__}.fit")
        X, y = validate_data(self, X, y, dtype=np.float64, reset=True)
        check_classification_targets(y)
        return X, y

    def _validate_predict(self, X: Any) -> np.ndarray:
        check_is_fitted(self)
        check_finite_features(X, f"selector {self.name or type(self).__name__}.predict")
        return validate_data(self, X, dtype=np.float64, reset=False)

    def predict(self, X: Any) -> np.ndarray:
        """``(n, d)`` features -> ``(n,)`` chosen class (pipeline name): argmax of the proba."""
        proba = self.predict_proba(X)
        return self.classes_[np.argmax(proba, axis=1)]

    # -- model files -----------------------------------------------------------------------
    def _get_state(self) -> dict[str, Any]:  # pragma: no cover - every selector overrides
        raise NotImplementedError

    @classmethod
    def _from_state(cls, params: dict[str, Any], state: dict[str, Any]) -> SelectorBase:
        raise NotImplementedError  # pragma: no cover

    def _base_state(self) -> dict[str, Any]:
        check_is_fitted(self)
        return {
            "classes": [_jsonable(c) for c in self.classes_],
            "n_features_in": int(self.n_features_in_),
        }

    def _set_base_state(self, state: dict[str, Any]) -> None:
        classes = state_list(state, "classes")
        self.classes_ = np.asarray(classes)
        self.n_features_in_ = state_int(state, "n_features_in", low=1)


def _jsonable(v: Any) -> Any:
    if isinstance(v, np.generic):
        return v.item()
    return v


# -- small validators used when rebuilding from a model file --------------------------------
def state_list(state: dict[str, Any], key: str) -> list[Any]:
    v = state.get(key)
    if not isinstance(v, list) or not v:
        raise ModelFileError(f"model state: {key!r} must be a non-empty list")
    return v


def state_int(state: dict[str, Any], key: str, *, low: int = 0) -> int:
    v = state.get(key)
    if not isinstance(v, int) or isinstance(v, bool) or v < low:
        raise ModelFileError(f"model state: {key!r} must be an integer >= {low}, got {v!r}")
    return v


def state_array(state: dict[str, Any], key: str, *, ndim: int | None = None) -> np.ndarray:
    """A finite float64 array from a nested JSON list."""
    v = state.get(key)
    try:
        arr = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError):
        raise ModelFileError(f"model state: {key!r} is not a numeric array") from None
    if ndim is not None and arr.ndim != ndim:
        raise ModelFileError(f"model state: {key!r} must have {ndim} dimensions, got {arr.ndim}")
    if not np.all(np.isfinite(arr)):
        raise ModelFileError(f"model state: {key!r} holds NaN or inf")
    return arr
