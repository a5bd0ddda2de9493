"""A selector trained on every instance of an ASlib scenario, with its pre-solving schedule,
as a model file (:mod:`persistence`, ``features.spec`` ``"aslib:<scenario_id>"``).

The schedule (and its backup slot for the runner-up) is chosen as in the fold evaluation
(:func:`foldeval.schedule_for`, from the selector's out-of-sample choices), here on all
instances. Missing feature values are filled
with the column medians, which the model keeps (``criteria.impute``) so that a new instance's
features are filled the same way (:func:`scenario_features`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from mlauvv.errors import ConfigError, DataError
from mlauvv.framework.core.registry import Registries
from mlauvv.selectors.foldeval import (
    NO_FEATURES,
    column_medians,
    fit_on,
    impute,
    out_of_sample_choices,
    schedule_for,
)
from mlauvv.selectors.persistence import ASLIB_SPEC, SelectorModel
from mlauvv.selectors.presolve import Schedule
from mlauvv.selectors.scenario import Scenario


def train_scenario_model(
    scen: Scenario,
    name: str,
    *,
    presolve: bool = True,
    params: Mapping[str, Any] | None = None,
    schedule_search: Mapping[str, Any] | None = None,
    regs: Registries | None = None,
) -> SelectorModel:
    """Selector ``name`` fitted on all of ``scen``, with a schedule where ``presolve``."""
    if name == "oracle":
        raise ConfigError("the oracle needs the runtimes it chooses by; it cannot be saved")
    rows = np.arange(len(scen))
    med = column_medians(scen.X)
    (X,) = impute(scen.X)
    sel = fit_on(name, scen, rows, X, params=params, regs=regs)
    schedule = Schedule()
    if presolve and scen.runtime:
        oos, oos2 = out_of_sample_choices(sel, name, scen, rows, scen.X, params=params, regs=regs)
        feats = name not in NO_FEATURES
        schedule = schedule_for(scen, rows, oos, features=feats, runner_up=oos2 if feats else None,
                                **dict(schedule_search or {}))  # fmt: skip
    crit: dict[str, Any] = {"measure": scen.measure, "impute": [float(v) for v in med]}
    if scen.runtime:
        crit["cutoff"] = float(scen.cutoff or 0.0)
    return SelectorModel(
        selector_name=name, selector=sel, pipelines=list(scen.algorithms),
        feature_spec=f"{ASLIB_SPEC}{scen.scenario_id}", feature_names=list(scen.feature_names),
        target="class", criteria=crit, schedule=schedule,
    )  # fmt: skip


def scenario_features(model: SelectorModel, scen: Scenario) -> np.ndarray:
    """``scen``'s features in the model's column order, missing values filled as in training."""
    col = {f: i for i, f in enumerate(scen.feature_names)}
    missing = [f for f in model.feature_names if f not in col]
    if missing:
        raise DataError(f"scenario {scen.scenario_id} lacks the model's features {missing[:5]}")
    X = scen.X[:, [col[f] for f in model.feature_names]]
    med = np.asarray(model.criteria.get("impute", np.zeros(X.shape[1])), dtype=np.float64)
    if med.shape != (X.shape[1],):
        raise DataError("model criteria.impute does not match its features")
    return np.where(np.isfinite(X), X, med)
