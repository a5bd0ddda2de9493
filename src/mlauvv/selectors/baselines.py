"""Reference selectors of the algorithm-selection field: single-best, oracle (virtual best), random.

All accept ``fit(X, y, costs=None, candidates=None)``: ``costs`` ``(n, k)`` float64 are the
training frames' criteria costs for the ``k`` ``candidates`` (pipeline names, the columns).
``classes_`` is the sorted union of ``y`` and ``candidates``.
"""

from __future__ import annotations

import zlib
from typing import Any

import numpy as np

from mlauvv.errors import InputError, ModelFileError
from mlauvv.selectors.base import SelectorBase, resolve_seed, state_int, state_list


def _classes(y: np.ndarray, candidates: Any) -> np.ndarray:
    y = np.asarray(y)
    if candidates is None:
        return np.unique(y)
    cand = np.asarray(list(candidates))
    if y.dtype.kind in "OUS" or cand.dtype.kind in "OUS":
        return np.unique(np.concatenate([y.astype(str), cand.astype(str)]))
    return np.unique(np.concatenate([y, cand]))


def _check_costs(costs: Any, n: int, candidates: Any, who: str) -> tuple[np.ndarray, np.ndarray]:
    if candidates is None:
        raise InputError(f"{who}: costs given without their candidates (column names)")
    cand = np.asarray(list(candidates))
    c = np.asarray(costs, dtype=np.float64)
    if c.shape != (n, cand.size) or not np.all(np.isfinite(c)):
        raise InputError(f"{who}: costs must be finite of shape ({n}, {cand.size}), got {c.shape}")
    return c, cand


class SingleBestSelector(SelectorBase):
    """Always the pipeline with the least accumulated training cost (SBS).

    Chosen on the training data only; without ``costs`` it falls back to the most frequent
    training target (the pipeline most often best).
    """

    uses_costs = True

    def __init__(self) -> None:
        pass

    def fit(self, X: Any, y: Any, costs: Any = None, candidates: Any = None) -> SingleBestSelector:
        X, y = self._validate_fit(X, y)
        self.classes_ = _classes(y, candidates)
        if costs is not None:
            c, cand = _check_costs(costs, X.shape[0], candidates, "single-best")
            best = cand[int(np.argmin(c.sum(axis=0)))]
        else:
            vals, counts = np.unique(y, return_counts=True)
            best = vals[int(np.argmax(counts))]
        self.choice_ = best
        return self

    def predict_proba(self, X: Any) -> np.ndarray:
        X = self._validate_predict(X)
        p = np.zeros((X.shape[0], len(self.classes_)))
        p[:, int(np.flatnonzero(self.classes_ == self.choice_)[0])] = 1.0
        return p

    def _get_state(self) -> dict[str, Any]:
        return {
            **self._base_state(),
            "choice": self.choice_.item() if isinstance(self.choice_, np.generic) else self.choice_,
        }

    @classmethod
    def _from_state(cls, params: dict[str, Any], state: dict[str, Any]) -> SingleBestSelector:
        sel = cls(**params)
        sel._set_base_state(state)
        if state.get("choice") not in sel.classes_.tolist():
            raise ModelFileError("model state: single-best 'choice' is not one of the classes")
        sel.choice_ = np.asarray([state["choice"]])[0]
        return sel


class OracleSelector(SelectorBase):
    """The virtual best selector (VBS): each frame's cheapest candidate, read off the table.

    Not a function of the features: ``predict(X, costs=...)`` needs the costs of the frames it
    predicts, so it bounds what any selector can reach and is never deployable.
    """

    uses_costs = True
    needs_costs_to_predict = True

    def __init__(self) -> None:
        pass

    def fit(self, X: Any, y: Any, costs: Any = None, candidates: Any = None) -> OracleSelector:
        X, y = self._validate_fit(X, y)
        self.classes_ = _classes(y, candidates)
        self.candidates_ = np.asarray(list(candidates)) if candidates is not None else self.classes_
        return self

    def predict_proba(self, X: Any, costs: Any = None) -> np.ndarray:
        pred = self.predict(X, costs=costs)
        p = (pred[:, None] == self.classes_[None, :]).astype(np.float64)
        return p

    def predict(self, X: Any, costs: Any = None) -> np.ndarray:
        X = self._validate_predict(X)
        if costs is None:
            raise InputError(
                "oracle: predict needs costs=(n, k) of the frames it predicts (the virtual best "
                "is read off the performance table, not from features)"
            )
        c, cand = _check_costs(costs, X.shape[0], self.candidates_, "oracle")
        return cand[np.argmin(c, axis=1)]

    def _get_state(self) -> dict[str, Any]:
        return {**self._base_state(), "candidates": self.candidates_.tolist()}

    @classmethod
    def _from_state(cls, params: dict[str, Any], state: dict[str, Any]) -> OracleSelector:
        sel = cls(**params)
        sel._set_base_state(state)
        sel.candidates_ = np.asarray(state_list(state, "candidates"))
        return sel


class RandomSelector(SelectorBase):
    """A uniformly random candidate per frame (the floor any selector must beat).

    The draw for a row depends only on ``random_state`` and the row's bytes, so predictions are
    reproducible and do not depend on batch order. ``predict_proba`` is one-hot on that draw
    (given the seed the choice is deterministic), so callers that take ``argmax(proba)`` -- the
    navigator does -- get the same random choice as ``predict``.
    """

    uses_costs = True

    def __init__(self, *, random_state: int | np.random.Generator | None = 0) -> None:
        self.random_state = random_state

    def fit(self, X: Any, y: Any, costs: Any = None, candidates: Any = None) -> RandomSelector:
        X, y = self._validate_fit(X, y)
        self.classes_ = _classes(y, candidates)
        self.seed_ = resolve_seed(self.random_state)
        return self

    def _draws(self, X: np.ndarray) -> np.ndarray:
        k = len(self.classes_)
        X = np.ascontiguousarray(X, dtype=np.float64)
        return np.asarray(
            [
                np.random.default_rng([self.seed_, zlib.crc32(row.tobytes())]).integers(k)
                for row in X
            ],
            dtype=np.int64,
        )

    def predict_proba(self, X: Any) -> np.ndarray:
        """One-hot on the row's draw, so that argmax(proba) == predict for every caller."""
        X = self._validate_predict(X)
        p = np.zeros((X.shape[0], len(self.classes_)))
        p[np.arange(X.shape[0]), self._draws(X)] = 1.0
        return p

    def predict(self, X: Any) -> np.ndarray:
        X = self._validate_predict(X)
        return self.classes_[self._draws(X)]

    def _get_state(self) -> dict[str, Any]:
        return {**self._base_state(), "seed": int(self.seed_)}

    @classmethod
    def _from_state(cls, params: dict[str, Any], state: dict[str, Any]) -> RandomSelector:
        sel = cls(**params)
        sel._set_base_state(state)
        sel.seed_ = state_int(state, "seed")
        return sel
