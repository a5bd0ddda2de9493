"""The paper's MLP selector: standardised features -> one hidden layer (21 by default) -> pipeline."""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
from sklearn.exceptions import ConvergenceWarning
from sklearn.neural_network import MLPClassifier
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import LabelBinarizer, StandardScaler

from mlauvv.errors import ModelFileError
from mlauvv.selectors.base import SelectorBase, resolve_seed, state_array, state_list


class MLPSelector(SelectorBase):
    """``StandardScaler`` + ``MLPClassifier(hidden_layer_sizes=(hidden,))`` in one Pipeline.

    The default solver is L-BFGS: selection tables hold hundreds of frames, where full-batch
    L-BFGS converges reliably and deterministically (Adam's mini-batches add noise, not help).
    """

    def __init__(
        self,
        *,
        hidden: int = 21,
        activation: str = "tanh",
        solver: str = "lbfgs",
        alpha: float = 1e-3,
        max_iter: int = 2000,
        random_state: int | np.random.Generator | None = 0,
    ) -> None:
        self.hidden = hidden
        self.activation = activation
        self.solver = solver
        self.alpha = alpha
        self.max_iter = max_iter
        self.random_state = random_state

    def fit(self, X: Any, y: Any) -> MLPSelector:
        """``X`` ``(n, d)`` float64, ``y`` ``(n,)`` class labels (pipeline names)."""
        X, y = self._validate_fit(X, y)
        mlp = MLPClassifier(
            hidden_layer_sizes=(int(self.hidden),),
            activation=self.activation,
            solver=self.solver,
            alpha=self.alpha,
            max_iter=self.max_iter,
            random_state=resolve_seed(self.random_state),
        )
        with warnings.catch_warnings(record=True) as caught:
            # Not converging within max_iter is common on noisy selection targets and is no
            # error; it is kept in converged_ rather than printed on every fit.
            warnings.simplefilter("always", ConvergenceWarning)
            self.model_ = Pipeline([("scale", StandardScaler()), ("mlp", mlp)]).fit(X, y)
        self.converged_ = not any(issubclass(w.category, ConvergenceWarning) for w in caught)
        for w in caught:
            if not issubclass(w.category, ConvergenceWarning):
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        self.classes_ = self.model_.classes_
        return self

    @property
    def n_iter_(self) -> int:
        """Iterations the solver ran (0 for a model loaded from a file)."""
        return int(getattr(self.model_.named_steps["mlp"], "n_iter_", 0))

    def predict_proba(self, X: Any) -> np.ndarray:
        """``(n, d)`` -> ``(n, len(classes_))`` float64, rows summing to 1."""
        X = self._validate_predict(X)
        if len(self.classes_) == 1:
            # One pipeline best on every training frame (e.g. a time weight that the cheapest
            # always wins): scikit-learn still answers two columns; the contract is one.
            return np.ones((X.shape[0], 1))
        return self.model_.predict_proba(X)

    def predict(self, X: Any) -> np.ndarray:
        X = self._validate_predict(X)
        return self.model_.predict(X)

    # -- model files -----------------------------------------------------------------------
    def _get_state(self) -> dict[str, Any]:
        state = self._base_state()
        scaler: StandardScaler = self.model_.named_steps["scale"]
        mlp: MLPClassifier = self.model_.named_steps["mlp"]
        state.update(
            scaler_mean=scaler.mean_.tolist(),
            scaler_scale=scaler.scale_.tolist(),
            coefs=[w.tolist() for w in mlp.coefs_],
            intercepts=[b.tolist() for b in mlp.intercepts_],
            out_activation=mlp.out_activation_,
        )
        return state

    @classmethod
    def _from_state(cls, params: dict[str, Any], state: dict[str, Any]) -> MLPSelector:
        sel = cls(**params)
        sel._set_base_state(state)
        d = sel.n_features_in_
        mean = state_array(state, "scaler_mean", ndim=1)
        scale = state_array(state, "scaler_scale", ndim=1)
        if mean.shape != (d,) or scale.shape != (d,) or np.any(scale <= 0):
            raise ModelFileError(f"model state: scaler must have {d} means and positive scales")
        coefs = [state_array({"w": w}, "w", ndim=2) for w in state_list(state, "coefs")]
        inter = [state_array({"b": b}, "b", ndim=1) for b in state_list(state, "intercepts")]
        if len(coefs) != len(inter):
            raise ModelFileError("model state: coefs and intercepts differ in number of layers")
        prev = d
        for i, (w, b) in enumerate(zip(coefs, inter, strict=True)):
            if w.shape[0] != prev or b.shape != (w.shape[1],):
                raise ModelFileError(
                    f"model state: layer {i} has weights {w.shape}, bias {b.shape}"
                )
            prev = w.shape[1]
        n_cls = len(sel.classes_)
        out_act = state.get("out_activation")
        # scikit-learn gives one logistic output for one class as for two.
        expected_out = ("logistic", 1) if n_cls <= 2 else ("softmax", n_cls)
        if out_act != expected_out[0] or prev != expected_out[1]:
            raise ModelFileError(
                f"model state: {n_cls} classes need a {expected_out[0]} output of "
                f"{expected_out[1]}, got {out_act!r} of {prev}"
            )
        scaler = StandardScaler()
        scaler.mean_, scaler.scale_, scaler.var_ = mean, scale, scale**2
        scaler.n_features_in_, scaler.n_samples_seen_ = d, 1
        mlp = MLPClassifier(
            hidden_layer_sizes=(int(sel.hidden),), activation=sel.activation, solver=sel.solver
        )
        # The attributes MLPClassifier.predict_proba reads; set directly (no pickle involved).
        mlp.coefs_, mlp.intercepts_ = coefs, inter
        mlp.n_layers_, mlp.n_outputs_ = len(coefs) + 1, prev
        mlp.out_activation_, mlp.n_features_in_ = out_act, d
        mlp._label_binarizer = LabelBinarizer().fit(sel.classes_)
        mlp.classes_ = mlp._label_binarizer.classes_
        sel.model_ = Pipeline([("scale", scaler), ("mlp", mlp)])
        sel.classes_ = mlp.classes_
        return sel
