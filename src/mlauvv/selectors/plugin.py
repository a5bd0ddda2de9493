"""Registers the built-in selectors in space ``selectors`` (like any third-party plugin).

The classes are named as ``"module:Class"``, imported on first use: they import scikit-learn
(and the Bayes network pgmpy), which ``mlauvv plugins`` and the commands that select nothing
need not load.
"""

from __future__ import annotations

from mlauvv.framework.core.hookspecs import hookimpl


@hookimpl
def mlauvv_register(registrar) -> None:
    registrar.add(
        "selectors",
        "mlp",
        "mlauvv.selectors.mlp:MLPSelector",
        "MLP, one hidden layer of 21 (the paper's best)",
    )
    registrar.add(
        "selectors",
        "bayes-net",
        "mlauvv.selectors.bayesnet:BayesNetSelector",
        "discrete Bayes network, GA structure search",
    )
    registrar.add(
        "selectors",
        "single-best",
        "mlauvv.selectors.baselines:SingleBestSelector",
        "best fixed pipeline on training data (SBS)",
    )
    registrar.add(
        "selectors",
        "oracle",
        "mlauvv.selectors.baselines:OracleSelector",
        "virtual best per frame from the table (VBS)",
    )
    registrar.add(
        "selectors",
        "random",
        "mlauvv.selectors.baselines:RandomSelector",
        "uniformly random pipeline per frame",
    )
    registrar.add(
        "selectors",
        "pairwise-rf",
        "mlauvv.selectors.costsensitive:PairwiseRFSelector",
        "pairwise cost-sensitive random forests (SATzilla 2011, AutoFolio default)",
    )
    registrar.add(
        "selectors",
        "regression-rf",
        "mlauvv.selectors.costsensitive:RegressionRFSelector",
        "random-forest regression of every candidate's log or raw cost",
    )
    registrar.add(
        "selectors",
        "knn",
        "mlauvv.selectors.costsensitive:KNNSelector",
        "cost-sensitive k nearest neighbours (ISAC-like)",
    )
    registrar.add(
        "selectors",
        "lock-rf",
        "mlauvv.selectors.lockcost:LockCostSelector",
        "per-candidate lock-on classifiers, least expected cost (bimodal per-frame costs)",
    )
    registrar.add(
        "selectors",
        "auto",
        "mlauvv.selectors.auto:AutoSelector",
        "picks the approach per scenario by out-of-sample cost on the training data",
    )
