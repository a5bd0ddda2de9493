"""Registers the built-in selectors in space ``selectors`` (like any third-party plugin)."""

from __future__ import annotations

from mlauvv.framework.core.hookspecs import hookimpl
from mlauvv.selectors.baselines import OracleSelector, RandomSelector, SingleBestSelector
from mlauvv.selectors.bayesnet import BayesNetSelector
from mlauvv.selectors.mlp import MLPSelector


@hookimpl
def mlauvv_register(registrar) -> None:
    registrar.add("selectors", "mlp", MLPSelector, "MLP, one hidden layer of 21 (the paper's best)")
    registrar.add(
        "selectors", "bayes-net", BayesNetSelector, "discrete Bayes network, GA structure search"
    )
    registrar.add(
        "selectors", "single-best", SingleBestSelector, "best fixed pipeline on training data (SBS)"
    )
    registrar.add(
        "selectors", "oracle", OracleSelector, "virtual best per frame from the table (VBS)"
    )
    registrar.add("selectors", "random", RandomSelector, "uniformly random pipeline per frame")
