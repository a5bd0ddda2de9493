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

import warnings
from itertools import combinations
from typing import Any, ClassVar

import numpy as np
from sklearn.ensemble import RandomForestClassifier, RandomForestRegressor

from mlauvv.errors import InputError, ModelFileError
from mlauvv.selectors.base import SelectorBase, resolve_seed, state_array, state_list
from mlauvv.selectors.forest import (
    FlatForest,
    TreeArrays,
    forest_arrays,
    forest_from_json,
    forest_predict,
)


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


class RegressionRFSelector(CostSelector):
    """A multi-output random forest on the candidates' (log10) costs; the least predicted wins.

    ``max_features`` 1/3 of the features per split is Breiman's recommendation for regression
    forests (and keeps a fit affordable on 2 cores).
    """

    registry_name = "regression-rf"
    GRID: ClassVar[list[dict[str, Any]]] = [{"target": "log"}, {"target": "raw"}]
    _FITTED: ClassVar[tuple[str, ...]] = (
        "target_", "shift_", "scale_", "forests_", "oob_", "_flat",
    )  # fmt: skip

    def __init__(
        self,
        *,
        n_estimators: int = 40,
        target: str = "log",
        max_features: str | float = 0.33,
        min_samples_leaf: int = 2,
        tune: bool = True,
        random_state: int | np.random.Generator | None = 0,
    ) -> None:
        self.n_estimators = n_estimators
        self.target = target
        self.max_features = max_features
        self.min_samples_leaf = min_samples_leaf
        self.tune = tune
        self.random_state = random_state

    def _transform(self, costs: np.ndarray, target: str) -> np.ndarray:
        if target == "log":
            # Shifted so that quality scenarios (costs may be <= 0) stay defined.
            return np.log10(costs - self.shift_ + 1.0)
        if target == "raw":
            return costs
        raise InputError(f"regression-rf: target must be 'log' or 'raw', got {target!r}")

    def _fit_costs(self, X: np.ndarray, costs: np.ndarray, **hp: Any) -> None:
        seed = resolve_seed(self.random_state)
        self.target_ = self._hp(hp, "target")
        self.shift_ = float(min(costs.min(), 0.0))
        Y = self._transform(costs, self.target_)
        self.scale_ = float(np.std(Y)) or 1.0
        rf = RandomForestRegressor(
            n_estimators=int(self.n_estimators),
            max_features=self.max_features,
            min_samples_leaf=int(self.min_samples_leaf),
            random_state=seed,
            oob_score=True,
            n_jobs=1,
        )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            rf.fit(X, Y)
        oob = np.asarray(rf.oob_prediction_, dtype=np.float64).reshape(Y.shape)
        # No OOB prediction (in every bootstrap): the column mean, a neutral guess.
        self.oob_ = np.where(np.isfinite(oob), oob, Y.mean(axis=0))
        self.forests_: list[TreeArrays] = forest_arrays(rf)
        self._flat: FlatForest | None = None

    def _oob_scores(self, X: np.ndarray, costs: np.ndarray) -> np.ndarray:
        return -self.oob_

    def predict_costs(self, X: Any) -> np.ndarray:
        """Predicted (transformed) cost of each candidate, ``(n, k)``."""
        X = self._validate_predict(X)
        flat = getattr(self, "_flat", None)
        if flat is None:
            flat = self._flat = FlatForest(self.forests_)
        return forest_predict(flat, X)

    def predict_proba(self, X: Any) -> np.ndarray:
        return _softmax_min(self.predict_costs(X), 0.1 * self.scale_)

    def _get_state(self) -> dict[str, Any]:
        return {
            **self._state_head(),
            "target": self.target_,
            "shift": self.shift_,
            "scale": self.scale_,
            "forest": [t.to_json() for t in self.forests_],
        }

    @classmethod
    def _from_state(cls, params: dict[str, Any], state: dict[str, Any]) -> RegressionRFSelector:
        sel = cls(**params)
        sel._set_head(state)
        if state.get("target") not in ("log", "raw"):
            raise ModelFileError("model state: regression-rf 'target' must be 'log' or 'raw'")
        sel.target_ = state["target"]
        sel.shift_ = float(state_array(state, "shift", ndim=0))
        sel.scale_ = float(state_array(state, "scale", ndim=0))
        sel.forests_ = forest_from_json(state.get("forest"), sel.n_features_in_, len(sel.classes_))
        sel._flat = None
        return sel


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
