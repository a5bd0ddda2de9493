"""``regression-rf``: a forest regression of the candidates' costs.

See :mod:`mlauvv.selectors.costsensitive` for the family.
"""

from __future__ import annotations

import warnings
from typing import Any, ClassVar

import numpy as np
from sklearn.ensemble import RandomForestRegressor

from mlauvv.errors import InputError, ModelFileError
from mlauvv.selectors.base import resolve_seed, state_array
from mlauvv.selectors.cost_base import CostSelector, _softmax_min
from mlauvv.selectors.forest import (
    FlatForest,
    TreeArrays,
    forest_arrays,
    forest_from_json,
    forest_predict,
)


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
