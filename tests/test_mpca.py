"""MPCA: absorption, scattering, exploration schedule, blackboard; and the edge-MLP search."""

from __future__ import annotations

import numpy as np
import pytest

from mlauvv.backends.mpca import (
    EDGE_MLP_SPACE,
    EdgeMLPFunctional,
    Param,
    mpca,
    random_search,
    search_edge_mlp,
)
from mlauvv.backends.weights import load_network
from mlauvv.errors import ConfigError

CENTRE = np.array([0.31, 0.72, 0.55, 0.18])


def bowl(x: np.ndarray) -> float:
    """A smooth 4-D bowl with its minimum 0.01 off-grid inside the cube."""
    return float(np.sum((x - CENTRE) ** 2) + 0.01)


def test_budget_is_spent_exactly_and_history_only_improves():
    calls = []
    res = mpca(lambda x: calls.append(x) or bowl(x), 4, rng=np.random.default_rng(0), budget=37)
    assert res.evaluations == len(calls) == 37 == len(res.history)
    assert np.all(np.diff(res.history) <= 0) and res.f == res.history[-1] == min(map(bowl, calls))
    assert all(((0 <= c) & (c <= 1)).all() for c in calls)


def test_same_seed_same_search():
    a = mpca(bowl, 4, rng=np.random.default_rng(5), budget=30)
    b = mpca(bowl, 4, rng=np.random.default_rng(5), budget=30)
    assert np.array_equal(a.x, b.x) and a.history == b.history


def test_beats_random_search_at_equal_evaluations_on_a_smooth_objective():
    # 12 seeds, 60 evaluations each: exploration around the best pays on a smooth bowl
    seeds = range(100, 112)
    m = [mpca(bowl, 4, rng=np.random.default_rng(s), budget=60).f for s in seeds]
    r = [random_search(bowl, 4, rng=np.random.default_rng(s), budget=60).f for s in seeds]
    assert np.mean(m) < np.mean(r)
    assert sum(a < b for a, b in zip(m, r, strict=True)) >= 9


def test_diverged_candidates_count_as_worst():
    res = mpca(
        lambda x: np.nan if x[0] > 0.5 else bowl(x), 4, rng=np.random.default_rng(1), budget=20
    )
    assert np.isfinite(res.f) and res.x[0] <= 0.5


def test_bad_settings_are_refused():
    with pytest.raises(ConfigError):
        mpca(bowl, 4, rng=np.random.default_rng(0), budget=0)
    with pytest.raises(ConfigError):
        mpca(bowl, 4, rng=np.random.default_rng(0), budget=5, r_start=0.01, r_end=0.1)
    with pytest.raises(ConfigError, match="collision"):
        mpca(bowl, 4, rng=np.random.default_rng(0), budget=5, collision="magic")
    with pytest.raises(ConfigError, match="method"):
        search_edge_mlp(rng=np.random.default_rng(0), budget=2, method="grid")


def test_search_space_decodes_the_cube_into_parameters():
    assert Param("h", "int", 1, 24).decode(0.0) == 1 and Param("h", "int", 1, 24).decode(1.0) == 24
    assert Param("lr", "log", 0.01, 1.0).decode(0.5) == pytest.approx(0.1)
    assert Param("a", "choice", choices=("tanh", "logistic")).decode(0.99) == "logistic"
    p = EDGE_MLP_SPACE.decode(np.array([0.5, 0.5, 0.5, 0.2]))
    assert set(p) == {"hidden", "learning_rate", "momentum", "activation"}


def test_functional_grows_with_complexity():
    fun = EdgeMLPFunctional(max_epochs=60)
    small = fun.evaluate(
        {"hidden": 2, "learning_rate": 0.7, "momentum": 0.85, "activation": "tanh"}
    )
    big = fun.evaluate({"hidden": 24, "learning_rate": 0.7, "momentum": 0.85, "activation": "tanh"})
    assert small.e_gen >= 0 and small.epochs <= 60
    # the same error would cost (1 + 24/24) / (1 + 2/24) more with 24 hidden neurons
    assert big.value / (big.e_train + big.e_gen) > small.value / (small.e_train + small.e_gen)


def test_search_command_saves_a_network_that_classifies_all_512_patterns(tmp_path, capsys):
    from mlauvv.cli import main

    out = tmp_path / "searched.json"
    assert main(["mlp", "search", "--out", str(out), "--budget", "8", "--max-epochs", "60"]) == 0
    net = load_network(out)
    assert net.meta["search"]["method"] == "mpca" and net.meta["search"]["evaluations"] == 8
    assert net.meta["accuracy"] == 1.0 and "mlauvv mlp search" in net.meta["command"]
    assert "mpca" in capsys.readouterr().out


def test_beats_random_search_on_the_edge_mlp_functional_at_equal_evaluations():
    # fixed 40-epoch training keeps each evaluation cheap and J smooth in the parameters;
    # docs/hardware.md has the 24-seed comparison of the shipped defaults
    fun = EdgeMLPFunctional(max_epochs=40, early_stop=False, c_epochs=0.0)
    seeds = range(8)
    m = [mpca(fun, 4, rng=np.random.default_rng(s), budget=40).f for s in seeds]
    r = [random_search(fun, 4, rng=np.random.default_rng(s), budget=40).f for s in seeds]
    assert np.mean(m) < np.mean(r)
