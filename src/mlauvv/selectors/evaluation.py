"""Judging selectors the way the algorithm-selection field does, and the paper's Tables 2 and 3.

* **hit ratio**: share of validation frames where the selector picks the target pipeline
  (per-class targets use the class map learnt on the *training* part);
* **accumulated error**: sum over frames of the chosen pipeline's error in metres (an invalid
  fix charged the criteria's ``invalid_error_m``), the paper's Table 3 measure;
* **SBS / VBS / closed gap**: on the criteria cost, the single best pipeline chosen on training
  data (SBS), the per-frame best (VBS, the oracle), and ``(SBS - AS) / (SBS - VBS)`` for an
  adaptive selector AS (1: as good as the oracle, 0: no better than SBS, < 0: worse).

Protocol (:func:`run_protocol`): the paper's -- ``val`` (30 %) of the frames held out once,
stratified by class, and each selector trained on ``split`` (30/50/70 %) of all frames drawn
from the rest -- or, given ``val_data`` (another flight), training on ``split`` of ``data`` and
validating on all of ``val_data``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from mlauvv.errors import ConfigError, DataError, InputError
from mlauvv.framework.core.registry import Registries, registries
from mlauvv.selectors.targets import SelectionData, class_best, make_targets, split_frames


def fit_selector(
    name: str,
    data: SelectionData,
    y: np.ndarray,
    *,
    params: Mapping[str, Any] | None = None,
    regs: Registries | None = None,
) -> Any:
    """Create selector ``name`` from the registry and fit it on ``data.X`` and targets ``y``."""
    if data.X is None:
        raise InputError("fit_selector: the selection data has no features attached")
    sel = (regs or registries()).selectors.create(name, **dict(params or {}))
    if getattr(sel, "uses_costs", False):
        return sel.fit(data.X, y, costs=data.cost, candidates=list(data.pipelines))
    return sel.fit(data.X, y)


def predict_selector(selector: Any, data: SelectionData) -> np.ndarray:
    """Pipeline names chosen for ``data``'s frames; refuses names outside ``data.pipelines``."""
    if data.X is None:
        raise InputError("predict_selector: the selection data has no features attached")
    if getattr(selector, "needs_costs_to_predict", False):
        if list(getattr(selector, "candidates_", data.pipelines)) != list(data.pipelines):
            raise DataError("oracle: its candidates differ from this table's pipelines")
        pred = selector.predict(data.X, costs=data.cost)
    else:
        pred = selector.predict(data.X)
    pred = np.asarray(pred).astype(str)
    unknown = sorted(set(pred.tolist()) - set(data.pipelines))
    if unknown:
        raise DataError(f"selector chose pipeline(s) {unknown} that this table has no results for")
    return pred


def _columns(data: SelectionData, pred: np.ndarray) -> np.ndarray:
    col = {p: j for j, p in enumerate(data.pipelines)}
    return np.array([col[p] for p in pred], dtype=np.int64)


def hit_ratio(pred: np.ndarray, target: np.ndarray) -> float:
    """Fraction of equal entries of two ``(n,)`` arrays (n > 0)."""
    pred, target = np.asarray(pred).astype(str), np.asarray(target).astype(str)
    if pred.shape != target.shape or pred.size == 0:
        raise InputError(
            f"hit ratio: need two equal non-empty shapes, got {pred.shape}, {target.shape}"
        )
    return float(np.mean(pred == target))


def accumulated_error(data: SelectionData, pred: np.ndarray) -> float:
    """Sum of the chosen pipelines' errors (m), invalid fixes charged the penalty."""
    return float(data.error_filled[np.arange(len(data)), _columns(data, pred)].sum())


def accumulated_cost(data: SelectionData, pred: np.ndarray) -> float:
    """Sum of the chosen pipelines' criteria costs."""
    return float(data.cost[np.arange(len(data)), _columns(data, pred)].sum())


def single_best(train: SelectionData) -> str:
    """The pipeline with the least accumulated training cost."""
    return train.pipelines[int(np.argmin(train.cost.sum(axis=0)))]


def closed_gap(sbs: float, vbs: float, value: float) -> float:
    """``(SBS - AS) / (SBS - VBS)``; NaN when SBS == VBS (nothing to close)."""
    return float((sbs - value) / (sbs - vbs)) if sbs - vbs > 1e-12 else float("nan")


@dataclass
class SelectorResult:
    selector: str
    split: float
    hit_ratio: float
    accumulated_error: float
    accumulated_cost: float
    closed_gap: float
    n_train: int
    n_val: int


@dataclass
class Report:
    """Everything ``select-eval`` prints; see :func:`run_protocol`."""

    target: str
    splits: list[float]
    results: list[SelectorResult]
    fixed_error: dict[str, float]
    """Validation accumulated error of every fixed pipeline (Table 3, upper part)."""
    sbs: str
    sbs_error: float
    sbs_cost: float
    vbs_error: float
    vbs_cost: float
    n_val: int
    class_maps: dict[float, dict[str, str] | None] = field(default_factory=dict)

    def table2(self) -> dict[str, dict[float, float]]:
        """``selector -> split -> hit ratio``."""
        out: dict[str, dict[float, float]] = {}
        for r in self.results:
            out.setdefault(r.selector, {})[r.split] = r.hit_ratio
        return out

    def at_split(self, split: float) -> list[SelectorResult]:
        return [r for r in self.results if r.split == split]


def _val_targets(val: SelectionData, target: str, class_map: dict[str, str] | None) -> np.ndarray:
    if target == "class":
        missing = sorted(set(val.labels.tolist()) - set(class_map or {}))
        if missing:
            raise DataError(
                f"validation frames of class(es) {missing} have no frames in the training part; "
                "their target pipeline is unknown (more frames, or per-frame targets)"
            )
    y, _ = make_targets(val, target, class_map)
    return y


def _train_part(data: SelectionData, split: float, rng: np.random.Generator) -> np.ndarray:
    if split >= 1.0:
        return np.arange(len(data))
    tr, _ = split_frames(data.labels, train=split, val=1.0 - split, rng=rng)
    return tr


def run_protocol(
    data: SelectionData,
    *,
    selectors: Sequence[str] = ("mlp", "bayes-net"),
    splits: Sequence[float] = (0.3, 0.5, 0.7),
    val: float = 0.3,
    target: str = "class",
    seed: int = 0,
    val_data: SelectionData | None = None,
    params: Mapping[str, Mapping[str, Any]] | None = None,
    regs: Registries | None = None,
) -> Report:
    """Train every selector at every split and judge it on the validation frames.

    Baselines ``single-best``, ``oracle`` and ``random`` are always added. The same validation
    frames serve every split; the same seed gives the same report.
    """
    if not splits:
        raise ConfigError("select-eval: give at least one training split")
    if data.X is None or (val_data is not None and val_data.X is None):
        raise InputError("select-eval: features must be attached to the selection data")
    params = params or {}
    if val_data is None:
        if max(splits) + val > 1 + 1e-9:
            raise ConfigError(f"split {max(splits)} + validation {val} exceed all frames")
        _, va = split_frames(
            data.labels, train=max(splits), val=val, rng=np.random.default_rng(seed)
        )
        pool = np.setdiff1d(np.arange(len(data)), va)
        vdata = data.subset(va)
    else:
        if tuple(val_data.pipelines) != tuple(data.pipelines):
            raise DataError(
                f"validation table has pipelines {list(val_data.pipelines)}, training table "
                f"{list(data.pipelines)}: they must match"
            )
        if val_data.feature_names != data.feature_names:
            raise DataError("validation and training features differ in names")
        pen_a, pen_b = data.criteria.invalid_error_m, val_data.criteria.invalid_error_m
        if pen_a != pen_b:
            # Each table defaults its penalty to its own worst error; one penalty for both, or
            # the same failure would cost differently in training and validation.
            pen = max(pen_a, pen_b)
            data = data.recost(replace(data.criteria, invalid_error_m=pen))
            val_data = val_data.recost(replace(val_data.criteria, invalid_error_m=pen))
        pool, vdata = None, val_data
    names = list(dict.fromkeys([*selectors, "single-best", "oracle", "random"]))
    results: list[SelectorResult] = []
    class_maps: dict[float, dict[str, str] | None] = {}
    sbs_at_max = None
    for split in splits:
        rng = np.random.default_rng(seed)
        if pool is None:
            tr = _train_part(data, split, rng)
        else:
            # The paper: training sets are drawn from the non-validation frames, `split` of all.
            # The same seed gives split_frames the same per-class permutation as the validation
            # draw above, so the training part is taken from after the validation frames.
            tr, _ = split_frames(data.labels, train=split, val=val, rng=rng)
            if np.intersect1d(tr, va).size:  # pragma: no cover - guards the comment above
                raise DataError("select-eval: training and validation frames overlap")
        train = data.subset(tr)
        y_tr, cmap = make_targets(train, target)
        class_maps[split] = cmap
        y_va = _val_targets(vdata, target, cmap)
        sbs = single_best(train)
        sbs_cost = accumulated_cost(vdata, np.full(len(vdata), sbs))
        vbs_cost = float(vdata.cost.min(axis=1).sum())
        if split == max(splits):
            sbs_at_max = (sbs, sbs_cost)
        for name in names:
            sel = fit_selector(name, train, y_tr, params=params.get(name), regs=regs)
            pred = predict_selector(sel, vdata)
            results.append(
                SelectorResult(
                    selector=name,
                    split=float(split),
                    hit_ratio=hit_ratio(pred, y_va),
                    accumulated_error=accumulated_error(vdata, pred),
                    accumulated_cost=accumulated_cost(vdata, pred),
                    closed_gap=closed_gap(sbs_cost, vbs_cost, accumulated_cost(vdata, pred)),
                    n_train=len(train),
                    n_val=len(vdata),
                )
            )
    sbs, sbs_cost = sbs_at_max
    n = len(vdata)
    return Report(
        target=target,
        splits=[float(s) for s in splits],
        results=results,
        fixed_error={
            p: float(vdata.error_filled[:, j].sum()) for j, p in enumerate(vdata.pipelines)
        },
        sbs=sbs,
        sbs_error=accumulated_error(vdata, np.full(n, sbs)),
        sbs_cost=sbs_cost,
        vbs_error=float(vdata.error_filled[np.arange(n), np.argmin(vdata.cost, axis=1)].sum()),
        vbs_cost=float(vdata.cost.min(axis=1).sum()),
        n_val=n,
        class_maps=class_maps,
    )


def per_class_table(data: SelectionData) -> dict[str, dict[str, float]]:
    """The paper's Table 1: ``pipeline -> class -> accumulated error`` over ``data``."""
    classes = sorted(set(data.labels.tolist()))
    return {
        p: {c: float(data.error_filled[data.labels == c, j].sum()) for c in classes}
        for j, p in enumerate(data.pipelines)
    }


__all__ = [
    "Report",
    "SelectorResult",
    "accumulated_cost",
    "accumulated_error",
    "class_best",
    "closed_gap",
    "fit_selector",
    "hit_ratio",
    "per_class_table",
    "predict_selector",
    "run_protocol",
    "single_best",
]
