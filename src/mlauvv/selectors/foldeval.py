"""Cross-validated evaluation of selectors on a :class:`Scenario` (ASlib folder or flights).

For each fold ``f`` of ``scenario.folds`` every selector is trained on the other folds and
chooses an algorithm for each instance of ``f``; the choices are charged with
:meth:`Scenario.charged` (feature costs included for selectors that use features). Reported per
selector, over all instances: the mean cost (PAR10 for runtime scenarios), the solved count and
the closed gap ``(SBS - AS) / (SBS - VBS)``.

SBS convention (stated, as the ASlib/LLAMA pages do): the single algorithm with the least mean
cost over *all* instances, without feature costs; VBS: each instance's best algorithm, without
feature costs. The ``single-best`` *selector* instead picks on the training folds (deployable),
and is reported as a row like any other.

Missing feature values are imputed with the training folds' column medians (0 where a column
is missing everywhere), learnt on the training folds only.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from mlauvv.errors import ConfigError, DataError
from mlauvv.framework.core.registry import Registries, registries
from mlauvv.selectors.scenario import Scenario

NO_FEATURES = ("single-best", "oracle", "random")
"""Selectors that do not compute features, so are not charged feature costs."""


@dataclass
class SelectorScore:
    selector: str
    cost: float
    """Mean charged cost over all instances (PAR10 for runtime scenarios)."""
    solved: int
    closed_gap: float
    seconds: float
    choices: dict[str, int] = field(default_factory=dict)
    cpu_seconds: float = float("nan")
    """CPU time of this process for the selector (wall time misleads on a shared machine)."""
    extras: dict[str, float] = field(default_factory=dict)
    """Sum over instances of each of the scenario's extra measures (e.g. error_m)."""

    @property
    def par10(self) -> float:
        return self.cost


@dataclass
class ScenarioReport:
    scenario_id: str
    measure: str
    runtime: bool
    n_instances: int
    n_folds: int
    sbs: str
    sbs_cost: float
    sbs_solved: int
    vbs_cost: float
    vbs_solved: int
    scores: list[SelectorScore]
    seconds: float
    feature_costs: bool
    fixed: dict[str, float] = field(default_factory=dict)
    """Mean cost of always running each algorithm."""
    fixed_extras: dict[str, dict[str, float]] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        doc = asdict(self)
        key = "par10" if self.runtime else "cost"
        doc["selectors"] = {
            s.selector: {
                key: s.cost,
                "solved": s.solved,
                "closed_gap": s.closed_gap,
                "seconds": s.seconds,
                "cpu_seconds": s.cpu_seconds,
                "choices": s.choices,
                **({"extras": s.extras} if s.extras else {}),
            }
            for s in self.scores
        }
        del doc["scores"]
        return doc


def closed_gap(sbs: float, vbs: float, value: float) -> float:
    """``(SBS - AS) / (SBS - VBS)``; NaN when SBS == VBS (nothing to close)."""
    return float((sbs - value) / (sbs - vbs)) if sbs - vbs > 1e-12 else float("nan")


def impute(train: np.ndarray, *others: np.ndarray) -> list[np.ndarray]:
    """Fill NaN with the training columns' medians (0 where a column has no value at all)."""
    with np.errstate(all="ignore"):
        med = np.nanmedian(np.where(np.isfinite(train), train, np.nan), axis=0) if len(train) else 0
    med = np.where(np.isfinite(med), med, 0.0)
    return [np.where(np.isfinite(a), a, med) for a in (train, *others)]


def fit_on(
    name: str,
    scen: Scenario,
    rows: np.ndarray,
    X: np.ndarray,
    *,
    params: Mapping[str, Any] | None = None,
    regs: Registries | None = None,
):
    """Selector ``name`` fitted on ``X`` (imputed features of ``rows``) and their costs."""
    sel = (regs or registries()).selectors.create(name, **dict(params or {}))
    cost = scen.cost[rows]
    y = np.asarray(scen.algorithms)[np.argmin(cost, axis=1)]
    if getattr(sel, "uses_costs", False):
        return sel.fit(X, y, costs=cost, candidates=list(scen.algorithms))
    return sel.fit(X, y)


def predict_columns(sel: Any, scen: Scenario, rows: np.ndarray, X: np.ndarray) -> np.ndarray:
    if getattr(sel, "needs_costs_to_predict", False):
        pred = sel.predict(X, costs=scen.cost[rows])
    else:
        pred = sel.predict(X)
    col = {a: j for j, a in enumerate(scen.algorithms)}
    pred = np.asarray(pred).astype(str)
    unknown = sorted(set(pred.tolist()) - set(col))
    if unknown:
        raise DataError(f"selector chose algorithm(s) {unknown} that the scenario does not have")
    return np.array([col[p] for p in pred], dtype=np.int64)


def evaluate_scenario(
    scen: Scenario,
    selectors: Sequence[str],
    *,
    params: Mapping[str, Mapping[str, Any]] | None = None,
    feature_costs: bool = True,
    regs: Registries | None = None,
    progress: Callable[[str, int, int], None] | None = None,
) -> ScenarioReport:
    """Run every selector over the scenario's folds (see the module docstring)."""
    if not selectors:
        raise ConfigError("select-eval: give at least one selector")
    folds = np.unique(scen.folds)
    if folds.size < 2:
        raise DataError(f"scenario {scen.scenario_id}: needs at least 2 folds, has {folds.size}")
    t_all = time.perf_counter()
    n = len(scen)
    sbs_j = int(np.argmin(scen.cost.mean(axis=0)))
    all_rows = np.arange(n)
    sbs_cost = scen.cost[:, sbs_j]
    vbs_cost = scen.cost.min(axis=1)
    sbs_mean, vbs_mean = float(sbs_cost.mean()), float(vbs_cost.mean())
    params = params or {}
    scores = []
    for name in dict.fromkeys(selectors):
        t0, c0 = time.perf_counter(), time.process_time()
        charged = np.empty(n)
        chosen = np.empty(n, dtype=np.int64)
        for fi, f in enumerate(folds):
            if progress is not None:
                progress(name, fi, folds.size)
            te, tr = all_rows[scen.folds == f], all_rows[scen.folds != f]
            Xtr, Xte = impute(scen.X[tr], scen.X[te])
            sel = fit_on(name, scen, tr, Xtr, params=params.get(name), regs=regs)
            cols = predict_columns(sel, scen, te, Xte)
            chosen[te] = cols
            charged[te] = scen.charged(te, cols, features=feature_costs and name not in NO_FEATURES)
        mean = float(charged.mean())
        names, counts = np.unique(chosen, return_counts=True)
        scores.append(
            SelectorScore(
                selector=name,
                cost=mean,
                solved=int(scen.solved(all_rows, charged).sum()),
                closed_gap=closed_gap(sbs_mean, vbs_mean, mean),
                seconds=time.perf_counter() - t0,
                cpu_seconds=time.process_time() - c0,
                choices={scen.algorithms[j]: int(c) for j, c in zip(names, counts, strict=True)},
                extras={k: float(v[all_rows, chosen].sum()) for k, v in scen.extras.items()},
            )
        )
    return ScenarioReport(
        scenario_id=scen.scenario_id, measure=scen.measure, runtime=scen.runtime,
        n_instances=n, n_folds=int(folds.size), sbs=scen.algorithms[sbs_j], sbs_cost=sbs_mean,
        sbs_solved=int(scen.solved(all_rows, sbs_cost).sum()), vbs_cost=vbs_mean,
        vbs_solved=int(scen.solved(all_rows, vbs_cost).sum()), scores=scores,
        seconds=time.perf_counter() - t_all, feature_costs=feature_costs,
        fixed={a: float(scen.cost[:, j].mean()) for j, a in enumerate(scen.algorithms)},
        fixed_extras={
            k: {a: float(v[:, j].sum()) for j, a in enumerate(scen.algorithms)}
            for k, v in scen.extras.items()
        },
    )  # fmt: skip
