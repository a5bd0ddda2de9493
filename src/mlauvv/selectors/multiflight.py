"""Several flights' selection data as one training set, and validation splits by flight.

Frames of one flight are correlated (neighbours see the same ground), so a validation frame
whose neighbours were trained on says little about a new flight: every split here holds out
whole flights.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from mlauvv.errors import ConfigError, DataError
from mlauvv.selectors.targets import SelectionData


def concat_flights(
    datas: Sequence[SelectionData], names: Sequence[str]
) -> tuple[SelectionData, np.ndarray]:
    """The flights' frames stacked, and each frame's flight name (the groups of a split).

    Pipelines and feature names must agree. One penalty for an invalid fix (the largest of the
    flights' own) is charged in all of them, so the same failure costs the same everywhere.
    """
    if not datas or len(datas) != len(names):
        raise DataError("several flights: need at least one flight, each with a name")
    first, first_name = datas[0], names[0]
    for d, nm in zip(datas, names, strict=True):
        if tuple(d.pipelines) != tuple(first.pipelines):
            raise DataError(
                f"flight {nm}: candidate pipelines {list(d.pipelines)} differ from "
                f"{list(first.pipelines)} of flight {first_name}; evaluate all flights with "
                "the same pipelines"
            )
        if d.X is None or tuple(d.feature_names) != tuple(first.feature_names):
            raise DataError(
                f"flight {nm}: features missing or named differently from flight {first_name}"
            )
    # recost() resolves a None penalty to the flight's worst error; resolve it here the same way.
    own = [d.recost(d.criteria).criteria.invalid_error_m for d in datas]
    pen = max(float(p) for p in own if p is not None)
    datas = [d.recost(replace(d.criteria, invalid_error_m=pen)) for d in datas]

    def cat(attr: str) -> np.ndarray:
        return np.concatenate([getattr(d, attr) for d in datas])

    first = datas[0]
    data = replace(
        first,
        frames=cat("frames"),
        frame_names=cat("frame_names"),
        labels=cat("labels"),
        error=cat("error"),
        runtime=cat("runtime"),
        valid=cat("valid"),
        cost=cat("cost"),
        error_filled=cat("error_filled"),
        X=cat("X"),
    )
    groups = np.concatenate(
        [np.full(len(d), nm, dtype=object) for d, nm in zip(datas, names, strict=True)]
    )
    return data, groups


def split_flights(
    groups: np.ndarray, *, val: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """``(train_idx, val_idx)``: ``val`` of the flights held out whole (at least one, not all)."""
    if not 0 < val < 1:
        raise ConfigError(f"split: need 0 < val < 1, got val={val}")
    names = np.array(sorted(set(groups.tolist())), dtype=object)
    if names.size < 2:
        raise DataError(f"split by flight: need at least 2 flights, got {names.size}")
    n_val = int(min(names.size - 1, max(1, round(val * names.size))))
    held = set(rng.permutation(names)[:n_val].tolist())
    is_val = np.array([g in held for g in groups])
    return np.flatnonzero(~is_val), np.flatnonzero(is_val)


def inner_flight_folds(groups: np.ndarray, n_folds: int) -> np.ndarray:
    """``(n,)`` inner fold of each row: the flights (sorted by name) dealt round-robin into
    ``min(n_folds, n_flights)`` folds, so a flight's frames are always in one fold."""
    if n_folds < 2:
        raise ConfigError(f"inner folds: need at least 2, got {n_folds}")
    names = sorted(set(np.asarray(groups).tolist()))
    if len(names) < 2:
        raise DataError(f"inner folds by flight: need at least 2 flights, got {len(names)}")
    fold_of = {nm: i % min(n_folds, len(names)) for i, nm in enumerate(names)}
    return np.array([fold_of[g] for g in np.asarray(groups).tolist()], dtype=np.int64)


def _choose(name: str, scen: Any, tr: np.ndarray, te: np.ndarray, params: Mapping[str, Any],
            regs: Any) -> np.ndarray:  # fmt: skip
    from mlauvv.selectors.foldeval import fit_on, impute, predict_columns

    Xtr, Xte = impute(scen.X[tr], scen.X[te])
    sel = fit_on(name, scen, tr, Xtr, params=params, regs=regs)
    return predict_columns(sel, scen, te, Xte)


def tune_by_flight(
    name: str,
    scen: Any,
    rows: np.ndarray,
    grid: Sequence[Mapping[str, Any]],
    *,
    n_folds: int = 4,
    regs: Any = None,
) -> dict[str, Any]:
    """The ``grid`` entry whose inner-by-flight choices on ``rows`` cost least on average.

    ``scen`` is a flights scenario (:func:`mlauvv.selectors.scenario.flights_scenario`, one fold
    per flight); only ``rows`` (the outer training flights) are ever fitted on or judged, each
    inner fold by a selector fitted on the other inner folds. Ties: the first entry.
    """
    if not grid:
        raise ConfigError(f"tune {name}: empty grid")
    rows = np.asarray(rows, dtype=np.int64)
    inner = inner_flight_folds(scen.folds[rows], n_folds)
    best: tuple[float, dict[str, Any]] | None = None
    for g in grid:
        charged = np.empty(rows.size)
        for f in np.unique(inner):
            tr, te = rows[inner != f], rows[inner == f]
            cols = _choose(name, scen, tr, te, g, regs)
            charged[inner == f] = scen.cost[te, cols]
        score = float(charged.mean())
        if best is None or score < best[0] - 1e-12:
            best = (score, dict(g))
    assert best is not None
    return best[1]


def choices_by_flight(
    name: str,
    scen: Any,
    *,
    grid: Sequence[Mapping[str, Any]] | None = None,
    n_folds: int = 4,
    regs: Any = None,
) -> tuple[np.ndarray, list[dict[str, Any]]]:
    """Leave-one-flight-out choices ``(n,)`` (column indices) of selector ``name``, and the
    parameters each outer fold used: with ``grid``, chosen by :func:`tune_by_flight` on that
    fold's training flights only; the held-out flight is never seen before it is judged."""
    folds = np.asarray(scen.folds)
    out = np.empty(folds.size, dtype=np.int64)
    used = []
    for f in np.unique(folds):
        tr, te = np.flatnonzero(folds != f), np.flatnonzero(folds == f)
        params = tune_by_flight(name, scen, tr, grid, n_folds=n_folds, regs=regs) if grid else {}
        out[te] = _choose(name, scen, tr, te, params, regs)
        used.append(params)
    return out, used
