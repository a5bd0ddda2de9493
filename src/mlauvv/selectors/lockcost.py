"""Cost-sensitive choice by the probability that each candidate locks on (``lock-rf``).

A fix is either locked on (about a metre off) or a gross mislock (tens of metres): per-frame
costs are bimodal, so a regression of the raw cost chases the tails. ``lock-rf`` instead learns,
per candidate ``j``, a random-forest classifier of ``P(lock_j | x)`` and chooses by expected cost

    ``E[c_j | x] = P(lock_j | x) * mean(c_j | lock) + (1 - P(lock_j | x)) * mean(c_j | no lock)``

The two means are the candidate's training costs on either side of its lock threshold, so a
time weight in the criteria (a slower pipeline costs more in both states) enters the choice
without a separate model. Lock threshold: ``lock_cost`` (one cost for every candidate), or by
default per candidate the Otsu split of its ``log`` training costs (the valley between the
two modes; for a runtime scenario, solved vs timed out).

Works from the costs alone (``uses_costs``), so it runs on ASlib scenarios and flight tables
alike. ``tune=True`` picks ``min_samples_leaf`` from ``GRID`` by the out-of-bag choices' cost
(as the other forests do); :func:`mlauvv.selectors.multiflight.tune_by_flight` tunes by
held-out flights instead.
"""

from __future__ import annotations

import warnings
from typing import Any, ClassVar

import numpy as np
from sklearn.ensemble import RandomForestClassifier

from mlauvv.errors import ConfigError, ModelFileError
from mlauvv.selectors.base import resolve_seed, state_array
from mlauvv.selectors.costsensitive import CostSelector, _softmax_min
from mlauvv.selectors.forest import FlatForest, TreeArrays, forest_arrays, forest_from_json


def otsu_threshold(costs: np.ndarray) -> float:
    """The cost splitting ``costs`` into two groups of least within-group variance of ``log``.

    Ties and a single distinct value: the largest cost (everything "locks").
    """
    c = np.sort(np.asarray(costs, dtype=np.float64))
    if c.size < 2 or c[0] == c[-1]:
        return float(c[-1]) if c.size else 0.0
    z = np.log(c - min(float(c[0]), 0.0) + 1.0)
    n = z.size
    csum = np.cumsum(z)
    k = np.arange(1, n)  # split after position k-1: low = z[:k]
    m_lo = csum[:-1] / k
    m_hi = (csum[-1] - csum[:-1]) / (n - k)
    between = k * (n - k) * (m_lo - m_hi) ** 2
    between[z[1:] == z[:-1]] = -1.0  # only split between distinct values
    i = int(np.argmax(between))
    return float(c[i])


class LockCostSelector(CostSelector):
    """Per-candidate lock-on classifiers; the least expected cost wins (module docstring)."""

    registry_name = "lock-rf"
    GRID: ClassVar[list[dict[str, Any]]] = [{"min_samples_leaf": m} for m in (2, 8, 24)]
    _FITTED: ClassVar[tuple[str, ...]] = (
        "thresholds_", "cost_lock_", "cost_fail_", "p_const_", "forests_", "oob_", "_flat",
    )  # fmt: skip

    def __init__(
        self,
        *,
        n_estimators: int = 60,
        min_samples_leaf: int = 8,
        max_features: str | float = "sqrt",
        lock_cost: float | None = None,
        tune: bool = True,
        random_state: int | np.random.Generator | None = 0,
    ) -> None:
        self.n_estimators = n_estimators
        self.min_samples_leaf = min_samples_leaf
        self.max_features = max_features
        self.lock_cost = lock_cost
        self.tune = tune
        self.random_state = random_state

    def _fit_costs(self, X: np.ndarray, costs: np.ndarray, **hp: Any) -> None:
        if self.lock_cost is not None and not np.isfinite(float(self.lock_cost)):
            raise ConfigError(f"lock-rf: lock_cost must be a finite number, got {self.lock_cost!r}")
        seed = resolve_seed(self.random_state)
        n, k = costs.shape
        self.thresholds_ = np.empty(k)
        self.cost_lock_ = np.empty(k)
        self.cost_fail_ = np.empty(k)
        self.p_const_ = np.full(k, np.nan)  # NaN: a forest predicts this candidate's lock
        self.forests_: list[list[TreeArrays] | None] = []
        self._flat: FlatForest | None = None
        p_oob = np.empty((n, k))
        for j in range(k):
            c = costs[:, j]
            thr = float(self.lock_cost) if self.lock_cost is not None else otsu_threshold(c)
            lock = c <= thr
            self.thresholds_[j] = thr
            self.cost_lock_[j] = c[lock].mean() if lock.any() else c.mean()
            self.cost_fail_[j] = c[~lock].mean() if (~lock).any() else c.mean()
            if lock.all() or not lock.any():
                self.p_const_[j] = float(lock.all())
                self.forests_.append(None)
                p_oob[:, j] = self.p_const_[j]
                continue
            rf = RandomForestClassifier(
                n_estimators=int(self.n_estimators),
                min_samples_leaf=int(self._hp(hp, "min_samples_leaf")),
                max_features=self.max_features,
                random_state=seed + 7919 * j,
                oob_score=True,
                n_jobs=1,
            )
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)  # rows without an OOB vote
                rf.fit(X, lock.astype(np.int64))
            oob = rf.oob_decision_function_[:, 1]
            p_oob[:, j] = np.where(np.isfinite(oob), oob, lock.mean())
            self.forests_.append(forest_arrays(rf))
        self.oob_ = self._expected(p_oob)

    def _expected(self, p: np.ndarray) -> np.ndarray:
        return p * self.cost_lock_ + (1.0 - p) * self.cost_fail_

    def _oob_choices(self, X: np.ndarray, costs: np.ndarray) -> np.ndarray:
        return np.argmin(self.oob_, axis=1)

    def lock_probabilities(self, X: Any) -> np.ndarray:
        """``(n, k)`` predicted probability that each candidate locks on."""
        X = self._validate_predict(X)
        p = np.repeat(self.p_const_[None, :], X.shape[0], axis=0)
        trees = [f for f in self.forests_ if f is not None]
        if trees:
            flat = getattr(self, "_flat", None)
            if flat is None:
                flat = self._flat = FlatForest([t for f in trees for t in f])
            v = flat.values(X)[:, :, 1]
            start = 0
            for j, f in enumerate(self.forests_):
                if f is not None:
                    p[:, j] = v[:, start : start + len(f)].mean(axis=1)
                    start += len(f)
        return p

    def expected_costs(self, X: Any) -> np.ndarray:
        """``(n, k)`` expected cost of each candidate (what the choice minimises)."""
        return self._expected(self.lock_probabilities(X))

    def predict_proba(self, X: Any) -> np.ndarray:
        e = self.expected_costs(X)
        spread = float(np.max(self.cost_fail_ - self.cost_lock_))
        return _softmax_min(e, 0.01 * max(spread, 1e-9))

    def _get_state(self) -> dict[str, Any]:
        return {
            **self._state_head(),
            "thresholds": self.thresholds_.tolist(),
            "cost_lock": self.cost_lock_.tolist(),
            "cost_fail": self.cost_fail_.tolist(),
            "p_const": [None if np.isnan(p) else float(p) for p in self.p_const_],
            "forests": [None if f is None else [t.to_json() for t in f] for f in self.forests_],
        }

    @classmethod
    def _from_state(cls, params: dict[str, Any], state: dict[str, Any]) -> LockCostSelector:
        sel = cls(**params)
        sel._set_head(state)
        k, d = len(sel.classes_), sel.n_features_in_
        for key in ("thresholds", "cost_lock", "cost_fail"):
            arr = state_array(state, key, ndim=1)
            if arr.shape != (k,):
                raise ModelFileError(f"model state: lock-rf {key!r} needs {k} values")
            setattr(sel, key + "_", arr)
        consts, forests = state.get("p_const"), state.get("forests")
        if not (isinstance(consts, list) and isinstance(forests, list)) or not (
            len(consts) == len(forests) == k
        ):
            raise ModelFileError("model state: lock-rf needs one forest or constant per candidate")
        sel.p_const_ = np.full(k, np.nan)
        sel.forests_ = []
        for j, (c, f) in enumerate(zip(consts, forests, strict=True)):
            if f is None:
                if not isinstance(c, int | float) or isinstance(c, bool) or not 0 <= c <= 1:
                    raise ModelFileError("model state: lock-rf constant P(lock) must be in [0, 1]")
                sel.p_const_[j] = float(c)
                sel.forests_.append(None)
            else:
                sel.forests_.append(forest_from_json(f, d, 2))
        sel._flat = None
        return sel
