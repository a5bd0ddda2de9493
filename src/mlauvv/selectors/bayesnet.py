"""Bayes-network selector: a discrete pgmpy network over binned features and the target.

Features are discretised into at most ``n_bins`` equal-frequency bins (edges learnt on the
training data). The structure over the ``d`` feature nodes ``x0..x{d-1}`` and the node
``target`` is learnt by the genetic algorithm of :mod:`dag_ga` (``structure="ga"``, the paper's
choice) or by pgmpy's ``HillClimbSearch`` (``"hill-climb"``), both maximising the BIC or K2
score of :mod:`scores` (``scoring``; numpy counts, the same BIC as pgmpy's). CPDs come from pgmpy's ``BayesianEstimator`` (Dirichlet pseudo-counts ``alpha``, like
Weka's "simple estimator") or ``MaximumLikelihoodEstimator``.

Prediction uses the target's Markov blanket, exact when every feature is observed:
``P(t | x) ∝ P(t | pa(t)) * prod_{c child of t} P(x_c | pa(c))``, computed from the CPD arrays
with numpy (no inference engine per row).
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import pandas as pd

from mlauvv.errors import ConfigError, ModelFileError
from mlauvv.selectors.base import SelectorBase, resolve_seed, state_array, state_list
from mlauvv.selectors.dag_ga import DagGA, is_acyclic
from mlauvv.selectors.scores import DiscreteScore, pgmpy_scorer

TARGET = "target"
_EPS = 1e-12


def _pgmpy():
    # pgmpy 1.1 warns on import about modules renamed in 1.3; the names used here are stable.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        from pgmpy import estimators, models

    return estimators, models


def quantile_edges(x: np.ndarray, n_bins: int) -> np.ndarray:
    """Inner bin edges of equal-frequency bins of ``x`` ``(n,)`` (fewer if values repeat)."""
    qs = np.quantile(x, np.linspace(0.0, 1.0, n_bins + 1)[1:-1])
    edges = np.unique(qs)
    # An edge equal to the minimum would leave bin 0 empty (searchsorted side="right").
    return edges[edges > x.min()] if x.size else edges


def discretise(X: np.ndarray, edges: list[np.ndarray]) -> np.ndarray:
    """``(n, d)`` float -> ``(n, d)`` int bin indices (bin ``j`` of feature ``i``: 0..len(edges[i]))."""
    return (
        np.stack([np.searchsorted(e, X[:, i], side="right") for i, e in enumerate(edges)], axis=1)
        if edges
        else np.zeros((X.shape[0], 0), dtype=np.int64)
    )


class BayesNetSelector(SelectorBase):
    """Discrete Bayesian-network classifier with GA (or hill-climbing) structure search."""

    def __init__(
        self,
        *,
        n_bins: int = 4,
        structure: str = "ga",
        scoring: str = "bic",
        estimator: str = "bayes",
        alpha: float = 0.5,
        max_indegree: int = 3,
        population: int = 30,
        generations: int = 40,
        random_state: int | np.random.Generator | None = 0,
    ) -> None:
        self.n_bins = n_bins
        self.structure = structure
        self.scoring = scoring
        self.estimator = estimator
        self.alpha = alpha
        self.max_indegree = max_indegree
        self.population = population
        self.generations = generations
        self.random_state = random_state

    def _check_params(self) -> None:
        if self.structure not in ("ga", "hill-climb"):
            raise ConfigError(
                f"bayes-net: structure must be 'ga' or 'hill-climb', got {self.structure!r}"
            )
        if self.scoring not in ("bic", "k2"):
            raise ConfigError(f"bayes-net: scoring must be 'bic' or 'k2', got {self.scoring!r}")
        if self.estimator not in ("bayes", "mle"):
            raise ConfigError(
                f"bayes-net: estimator must be 'bayes' or 'mle', got {self.estimator!r}"
            )
        if not isinstance(self.n_bins, int) or self.n_bins < 1:
            raise ConfigError(f"bayes-net: n_bins must be a positive int, got {self.n_bins!r}")
        if not self.alpha > 0:
            raise ConfigError(f"bayes-net: alpha must be > 0, got {self.alpha!r}")

    def fit(self, X: Any, y: Any) -> BayesNetSelector:
        """``X`` ``(n, d)`` float64, ``y`` ``(n,)`` class labels (pipeline names)."""
        self._check_params()
        X, y = self._validate_fit(X, y)
        # pgmpy 1.1 deprecates the estimator names used here (renamed in 1.3, which pyproject
        # excludes); the warning would repeat on every fit.
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FutureWarning)
            return self._fit(X, y)

    def _fit(self, X: np.ndarray, y: np.ndarray) -> BayesNetSelector:
        self.classes_, yi = np.unique(y, return_inverse=True)
        d = X.shape[1]
        self.bin_edges_ = [quantile_edges(X[:, i], self.n_bins) for i in range(d)]
        nodes = [f"x{i}" for i in range(d)] + [TARGET]
        self.cards_ = [len(e) + 1 for e in self.bin_edges_] + [len(self.classes_)]
        codes = np.column_stack([discretise(X, self.bin_edges_), yi])
        data = pd.DataFrame(codes, columns=nodes)
        state_names = {n: list(range(c)) for n, c in zip(nodes, self.cards_, strict=True)}
        est, models = _pgmpy()
        scorer = DiscreteScore(codes, self.cards_, self.scoring)
        A = self._learn_structure(data, scorer, state_names)
        self.edges_ = [(nodes[u], nodes[v]) for u, v in np.argwhere(A)]
        model = models.DiscreteBayesianNetwork(self.edges_)
        model.add_nodes_from(nodes)
        pe = (
            est.BayesianEstimator if self.estimator == "bayes" else est.MaximumLikelihoodEstimator
        )(model, data, state_names=state_names)
        cpds = {}
        for n in nodes:
            cpd = (
                pe.estimate_cpd(n, prior_type="dirichlet", pseudo_counts=self.alpha)
                if self.estimator == "bayes"
                else pe.estimate_cpd(n)
            )
            cpds[n] = (list(cpd.variables[1:]), _normalised(cpd.values))
        self.cpds_ = cpds
        self.nodes_ = nodes
        idx = {n: i for i, n in enumerate(nodes)}
        self.structure_score_ = float(
            sum(scorer.local_score(idx[n], [idx[p] for p in cpds[n][0]]) for n in nodes)
        )
        return self

    def _learn_structure(
        self, data: pd.DataFrame, scorer: DiscreteScore, state_names
    ) -> np.ndarray:
        nodes = list(data.columns)
        m = len(nodes)
        if self.structure == "ga":
            rng = np.random.default_rng(resolve_seed(self.random_state))
            ga = DagGA(
                m=m,
                local_score=scorer.local_score,
                rng=rng,
                population=self.population,
                generations=self.generations,
                max_indegree=self.max_indegree,
            )
            empty = np.zeros((m, m), dtype=bool)
            naive = empty.copy()
            naive[m - 1, : m - 1] = True  # naive Bayes: target -> every feature
            result = ga.run(seeds=[empty, naive])
            self.ga_history_ = result.history
            return result.best
        est, _ = _pgmpy()
        dag = est.HillClimbSearch(data, state_names=state_names).estimate(
            scoring_method=pgmpy_scorer(scorer, data, state_names),
            max_indegree=self.max_indegree,
            show_progress=False,
        )
        idx = {n: i for i, n in enumerate(nodes)}
        A = np.zeros((m, m), dtype=bool)
        for u, v in dag.edges():
            A[idx[u], idx[v]] = True
        return A

    def predict_proba(self, X: Any) -> np.ndarray:
        """``(n, d)`` -> ``(n, len(classes_))`` float64 posterior over the target's states."""
        X = self._validate_predict(X)
        Z = discretise(X, self.bin_edges_)
        col = {n: Z[:, i] for i, n in enumerate(self.nodes_[:-1])}
        k = len(self.classes_)
        logp = np.zeros((X.shape[0], k))
        blanket = [TARGET] + [c for c, (pa, _) in self.cpds_.items() if TARGET in pa]
        for node in blanket:
            parents, table = self.cpds_[node]
            logt = np.log(np.maximum(table, _EPS))
            for t in range(k):
                idx = [np.full(X.shape[0], t) if node == TARGET else col[node]]
                idx += [np.full(X.shape[0], t) if p == TARGET else col[p] for p in parents]
                logp[:, t] += logt[tuple(idx)]
        logp -= logp.max(axis=1, keepdims=True)
        p = np.exp(logp)
        return p / p.sum(axis=1, keepdims=True)

    # -- model files -----------------------------------------------------------------------
    def _get_state(self) -> dict[str, Any]:
        state = self._base_state()
        state.update(
            bin_edges=[e.tolist() for e in self.bin_edges_],
            nodes=list(self.nodes_),
            cards=[int(c) for c in self.cards_],
            edges=[[u, v] for u, v in self.edges_],
            cpds={n: {"parents": pa, "values": t.tolist()} for n, (pa, t) in self.cpds_.items()},
        )
        return state

    @classmethod
    def _from_state(cls, params: dict[str, Any], state: dict[str, Any]) -> BayesNetSelector:
        sel = cls(**params)
        sel._set_base_state(state)
        d = sel.n_features_in_
        nodes = state_list(state, "nodes")
        if nodes != [f"x{i}" for i in range(d)] + [TARGET]:
            raise ModelFileError(f"model state: nodes must be x0..x{d - 1} and {TARGET!r}")
        edges_raw = state.get("bin_edges")
        if not isinstance(edges_raw, list) or len(edges_raw) != d:
            raise ModelFileError(f"model state: 'bin_edges' must list {d} arrays")
        sel.bin_edges_ = [state_array({"e": e}, "e", ndim=1) for e in edges_raw]
        if any(np.any(np.diff(e) <= 0) for e in sel.bin_edges_):
            raise ModelFileError("model state: bin edges must increase strictly")
        sel.cards_ = [len(e) + 1 for e in sel.bin_edges_] + [len(sel.classes_)]
        if state.get("cards") != sel.cards_:
            raise ModelFileError(f"model state: 'cards' must be {sel.cards_}")
        card = dict(zip(nodes, sel.cards_, strict=True))
        idx = {n: i for i, n in enumerate(nodes)}
        raw_edges = state.get("edges")
        if not isinstance(raw_edges, list) or not all(
            isinstance(e, list) and len(e) == 2 and e[0] in idx and e[1] in idx for e in raw_edges
        ):
            raise ModelFileError(
                "model state: 'edges' must be [parent, child] pairs of known nodes"
            )
        A = np.zeros((len(nodes), len(nodes)), dtype=bool)
        for u, v in raw_edges:
            A[idx[u], idx[v]] = True
        if not is_acyclic(A):
            raise ModelFileError("model state: the network's edges contain a cycle")
        raw_cpds = state.get("cpds")
        if not isinstance(raw_cpds, dict) or set(raw_cpds) != set(nodes):
            raise ModelFileError("model state: 'cpds' must hold one CPD per node")
        cpds = {}
        for n in nodes:
            entry = raw_cpds[n]
            parents = entry.get("parents") if isinstance(entry, dict) else None
            if not isinstance(parents, list) or sorted(parents) != sorted(
                nodes[i] for i in np.flatnonzero(A[:, idx[n]])
            ):
                raise ModelFileError(
                    f"model state: CPD of {n!r} must list its parents in the graph"
                )
            table = state_array(entry, "values")
            shape = (card[n], *(card[p] for p in parents))
            if (
                table.shape != shape
                or np.any(table < 0)
                or not np.allclose(table.sum(axis=0), 1.0, atol=1e-6)
            ):
                raise ModelFileError(
                    f"model state: CPD of {n!r} must be a distribution of shape {shape}"
                )
            cpds[n] = (parents, table)
        sel.nodes_, sel.cpds_ = nodes, cpds
        sel.edges_ = [(u, v) for u, v in raw_edges]
        return sel

    def to_pgmpy(self):
        """The fitted network as a checked pgmpy ``DiscreteBayesianNetwork`` with TabularCPDs."""
        _, models = _pgmpy()
        from pgmpy.factors.discrete import TabularCPD

        model = models.DiscreteBayesianNetwork(self.edges_)
        model.add_nodes_from(self.nodes_)
        card = dict(zip(self.nodes_, self.cards_, strict=True))
        for n, (pa, t) in self.cpds_.items():
            model.add_cpds(
                TabularCPD(
                    n,
                    card[n],
                    t.reshape(card[n], -1),
                    evidence=pa or None,
                    evidence_card=[card[p] for p in pa] or None,
                )
            )
        model.check_model()
        return model


def _normalised(values: np.ndarray) -> np.ndarray:
    """CPD columns as distributions; an unseen parent configuration (MLE: 0/0) -> uniform."""
    v = np.nan_to_num(np.asarray(values, dtype=np.float64), nan=0.0)
    s = v.sum(axis=0, keepdims=True)
    uniform = np.full_like(v, 1.0 / v.shape[0])
    return np.where(s > 0, v / np.where(s > 0, s, 1.0), uniform)
