"""The selectors as estimators: MLP (21 hidden), Bayes network with GA structure, baselines.

scikit-learn's estimator checks run on every selector. What cannot apply is declared with the
reason: ``single-best`` and ``random`` ignore the features by design, so the check that a
classifier learns a separable training set cannot pass; the ``oracle`` reads the performance
table at predict time (it is not a function of the features), so every check that calls
``predict`` without costs fails.
"""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.utils.estimator_checks import parametrize_with_checks

from mlauvv.errors import ConfigError, InputError
from mlauvv.framework.core.registry import registries
from mlauvv.selectors.baselines import OracleSelector, RandomSelector, SingleBestSelector
from mlauvv.selectors.bayesnet import BayesNetSelector, discretise, quantile_edges
from mlauvv.selectors.dag_ga import DagGA, crossover, is_acyclic, mutate, random_dag, reaches
from mlauvv.selectors.mlp import MLPSelector
from mlauvv.selectors.scores import DiscreteScore
from mlauvv.selectors.targets import SelectionData, make_targets
from selection_helpers import BEST, make_problem

FEATURE_BLIND = "ignores the features by design (a baseline), so it cannot fit a separable set"
ORACLE = "the oracle needs the frames' costs at predict time (not a function of the features)"
ORACLE_FAILS = [
    "check_fit_score_takes_y", "check_estimators_dtypes", "check_dtype_object",
    "check_pipeline_consistency", "check_estimators_pickle", "check_f_contiguous_array_estimator",
    "check_classifier_data_not_an_array", "check_classifiers_one_label",
    "check_classifiers_classes", "check_classifiers_train", "check_supervised_y_2d",
    "check_methods_sample_order_invariance", "check_methods_subset_invariance",
    "check_dict_unchanged", "check_fit_idempotent",
]  # fmt: skip


def _expected_failures(est):
    if isinstance(est, OracleSelector):
        return dict.fromkeys(ORACLE_FAILS, ORACLE)
    if isinstance(est, SingleBestSelector | RandomSelector):
        return {"check_classifiers_train": FEATURE_BLIND}
    return {}


@parametrize_with_checks(
    [
        MLPSelector(hidden=4, max_iter=15),
        BayesNetSelector(population=6, generations=3),
        SingleBestSelector(),
        OracleSelector(),
        RandomSelector(),
    ],
    expected_failed_checks=_expected_failures,
)
def test_sklearn_estimator_checks(estimator, check):
    check(estimator)


@pytest.fixture(scope="module")
def problem():
    table, feats = make_problem(25, seed=1)
    d = SelectionData.from_table(table).with_features(feats)
    y, _ = make_targets(d, "class")
    return d, y


def test_all_five_selectors_are_registered():
    assert {"mlp", "bayes-net", "single-best", "oracle", "random"} <= set(
        registries().selectors.names()
    )


def test_mlp_has_one_hidden_layer_of_21_and_learns_the_classes(problem):
    d, y = problem
    sel = MLPSelector().fit(d.X, y)
    assert [w.shape for w in sel.model_.named_steps["mlp"].coefs_] == [(8, 21), (21, 3)]
    assert np.mean(sel.predict(d.X) == y) > 0.95
    p = sel.predict_proba(d.X)
    assert p.shape == (len(d), 3) and np.allclose(p.sum(axis=1), 1)
    again = MLPSelector().fit(d.X, y)
    np.testing.assert_array_equal(again.predict_proba(d.X), p)


def test_mlp_records_non_convergence_instead_of_warning(problem):
    import warnings

    d, y = problem
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert MLPSelector(max_iter=2).fit(d.X, y).converged_ is False
        assert MLPSelector().fit(d.X, y).converged_ is True


@pytest.mark.parametrize("structure,scoring", [("ga", "bic"), ("ga", "k2"), ("hill-climb", "bic")])
def test_bayes_net_learns_the_classes(problem, structure, scoring):
    d, y = problem
    sel = BayesNetSelector(structure=structure, scoring=scoring, generations=15).fit(d.X, y)
    assert is_acyclic(_adjacency(sel))
    assert np.mean(sel.predict(d.X) == y) > 0.9
    model = sel.to_pgmpy()  # a checked pgmpy DiscreteBayesianNetwork
    assert type(model).__name__ == "DiscreteBayesianNetwork"
    assert set(model.nodes()) == {f"x{i}" for i in range(8)} | {"target"}


def test_bayes_net_is_seeded(problem):
    d, y = problem
    a = BayesNetSelector(random_state=4, generations=10).fit(d.X, y)
    b = BayesNetSelector(random_state=4, generations=10).fit(d.X, y)
    assert a.edges_ == b.edges_ and a.ga_history_ == b.ga_history_
    np.testing.assert_array_equal(a.predict_proba(d.X), b.predict_proba(d.X))


def test_bayes_net_mle_estimator_and_bad_params(problem):
    d, y = problem
    sel = BayesNetSelector(estimator="mle", generations=5).fit(d.X, y)
    assert np.all(np.isfinite(sel.predict_proba(d.X)))
    for bad in ({"structure": "tabu"}, {"scoring": "aic"}, {"estimator": "em"}, {"n_bins": 0}):
        with pytest.raises(ConfigError):
            BayesNetSelector(**bad).fit(d.X, y)


def test_equal_frequency_bins():
    x = np.arange(100.0)
    e = quantile_edges(x, 4)
    assert e.tolist() == pytest.approx([24.75, 49.5, 74.25])
    assert np.bincount(discretise(x[:, None], [e])[:, 0]).tolist() == [25, 25, 25, 25]
    assert quantile_edges(np.ones(10), 4).size == 0  # a constant feature gets one bin


def _adjacency(sel):
    idx = {n: i for i, n in enumerate(sel.nodes_)}
    A = np.zeros((len(idx), len(idx)), dtype=bool)
    for u, v in sel.edges_:
        A[idx[u], idx[v]] = True
    return A


# -- the genetic algorithm ---------------------------------------------------------------------
def test_ga_operators_keep_graphs_acyclic_and_indegree_bounded():
    rng = np.random.default_rng(0)
    for _ in range(200):
        A = random_dag(7, 2, rng, p=0.6)
        B = random_dag(7, 2, rng, p=0.6)
        assert is_acyclic(A) and A.sum(axis=0).max() <= 2
        M = A
        for _ in range(5):
            M = mutate(M, 2, rng)
            assert is_acyclic(M) and M.sum(axis=0).max() <= 2
        C = crossover(A, B, rng)
        assert is_acyclic(C) and C.sum(axis=0).max() <= 2


def test_cycle_detection():
    A = np.zeros((3, 3), dtype=bool)
    A[0, 1] = A[1, 2] = True
    assert is_acyclic(A) and reaches(A, 0, 2) and not reaches(A, 2, 0)
    A[2, 0] = True
    assert not is_acyclic(A)


def _toy_score(v, parents):
    # Rewards exactly the chain 0 -> 1 -> 2 -> 3 (node 0 parentless); each parent costs 0.5.
    want = {1: (0,), 2: (1,), 3: (2,)}.get(v, ())
    return 10.0 * (tuple(parents) == want) - 0.5 * len(parents)


def test_ga_finds_the_best_structure_of_a_known_score_and_is_seeded():
    def run(seed):
        return DagGA(m=4, local_score=_toy_score, rng=np.random.default_rng(seed),
                     population=20, generations=60, max_indegree=2, patience=60).run()  # fmt: skip

    r = run(5)
    expected = np.zeros((4, 4), dtype=bool)
    expected[0, 1] = expected[1, 2] = expected[2, 3] = True
    np.testing.assert_array_equal(r.best, expected)
    assert r.best_score == pytest.approx(10.0 + 3 * 9.5)
    assert all(b >= a for a, b in zip(r.history, r.history[1:], strict=False))
    r2 = run(5)
    np.testing.assert_array_equal(r2.best, r.best)
    assert r2.history == r.history


def test_ga_refuses_bad_settings():
    with pytest.raises(ConfigError):
        DagGA(m=3, local_score=_toy_score, rng=np.random.default_rng(0), population=1)


# -- baselines -------------------------------------------------------------------------------
def test_single_best_is_chosen_on_training_costs_only(problem):
    d, y = problem
    sel = SingleBestSelector().fit(d.X, y, costs=d.cost, candidates=d.pipelines)
    assert sel.choice_ == d.pipelines[int(np.argmin(d.cost.sum(axis=0)))]
    assert set(sel.predict(d.X)) == {sel.choice_}
    # Without costs: the most frequent target.
    assert SingleBestSelector().fit(d.X, y).choice_ == "average+mlp+ncc"  # best on 2 classes
    assert BEST["building"] == "average+mlp+ncc"


def test_oracle_reads_the_best_of_each_frame_from_the_costs(problem):
    d, y = problem
    sel = OracleSelector().fit(d.X, y, costs=d.cost, candidates=d.pipelines)
    pred = sel.predict(d.X, costs=d.cost)
    assert pred.tolist() == [d.pipelines[j] for j in np.argmin(d.cost, axis=1)]
    with pytest.raises(InputError, match="needs costs"):
        sel.predict(d.X)


def test_random_is_reproducible_row_by_row_and_covers_the_candidates(problem):
    d, y = problem
    sel = RandomSelector(random_state=3).fit(d.X, y, costs=d.cost, candidates=d.pipelines)
    pred = sel.predict(d.X)
    assert set(pred) == set(d.pipelines)
    np.testing.assert_array_equal(sel.predict(d.X[::-1]), pred[::-1])  # batch order irrelevant
    # predict_proba is one-hot on the same draw: argmax(proba) == predict.
    np.testing.assert_array_equal(sel.classes_[sel.predict_proba(d.X).argmax(axis=1)], pred)


def test_nan_features_are_refused_naming_the_row(problem):
    d, y = problem
    X = d.X.copy()
    X[3, 2] = np.nan
    for name in ("mlp", "bayes-net", "single-best", "random"):
        with pytest.raises(InputError, match=r"row\(s\) \[3\]"):
            registries().selectors.create(name).fit(X, y)
    sel = MLPSelector(max_iter=50).fit(d.X, y)
    with pytest.raises(InputError, match="NaN"):
        sel.predict(X)


# -- structure scores ------------------------------------------------------------------------
def _coded(seed=0, n=300):
    rng = np.random.default_rng(seed)
    a, b = rng.integers(0, 3, n), rng.integers(0, 4, n)
    c = (a + (rng.random(n) < 0.1)) % 2  # c depends on a (10 % noise)
    return np.column_stack([a, b, c]), [3, 4, 2]


@pytest.mark.parametrize("kind", ["bic", "k2"])
def test_numpy_scores_equal_pgmpys_when_every_configuration_is_seen(kind):
    import warnings

    import pandas as pd

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        from pgmpy.estimators import BIC, K2

    codes, cards = _coded()
    df = pd.DataFrame(codes, columns=["a", "b", "c"])
    ref = (BIC if kind == "bic" else K2)(df, state_names={k: list(range(n)) for k, n in zip("abc", cards, strict=True)})  # fmt: skip
    ours = DiscreteScore(codes, cards, kind)
    for v, pa in [(2, ()), (2, (0,)), (0, (1, 2)), (1, (0, 2))]:
        expected = ref.local_score("abc"[v], tuple("abc"[i] for i in pa))
        assert ours.local_score(v, pa) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("kind", ["bic", "k2"])
def test_scores_prefer_the_true_parent(kind):
    codes, cards = _coded(1)
    s = DiscreteScore(codes, cards, kind)
    assert s.local_score(2, (0,)) > s.local_score(2, ()) > s.local_score(2, (1,))
    assert s.counts(2, (0, 1)).shape == (12, 2) and s.counts(2, (0, 1)).sum() == 300
