"""Leave one flight out, in flight order: sequential choosers judged on flights they never saw.

For each flight, a chooser is fitted on the other flights, its schedule (how many fallbacks,
which gate) and model parameters picked by inner cross-validation over those flights
(:func:`mlauvv.selectors.multiflight.inner_flight_folds`), and the flight is then flown with
:func:`mlauvv.selectors.sequential.run_sequential`. Choosers (``KINDS``):

* ``single-best``: the candidates in the order of their mean training cost (no features);
* ``lock-rf``: :class:`~mlauvv.selectors.lockcost.LockCostSelector` over the frame's features;
* ``lock-rf+prev``: the same over the frame's features and the previous choice's outcome
  (:func:`mlauvv.selectors.sequential.augmented` rows for training).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from mlauvv.errors import ConfigError
from mlauvv.selectors.multiflight import inner_flight_folds
from mlauvv.selectors.sequential import (
    Outcomes,
    Schedule,
    SequentialResult,
    augmented,
    run_sequential,
)

KINDS = ("single-best", "lock-rf", "lock-rf+prev")
PLAIN = (Schedule(1),)
"""Plain selection: one pipeline a frame."""
FALLBACKS = (Schedule(1), *(Schedule(t, g) for t in (2, 4) for g in (15.0, 25.0, 40.0)))
"""Plain selection or a fallback schedule, for inner cross-validation to choose from."""

Expected = Callable[[np.ndarray, np.ndarray], np.ndarray]


def fit_expected(
    kind: str,
    X: np.ndarray,
    cost: np.ndarray,
    out: Outcomes,
    groups: np.ndarray,
    params: Mapping[str, Any] | None = None,
    *,
    random_state: int = 0,
) -> Expected:
    """``expected(X_rows, states) -> (m, k)`` costs of chooser ``kind`` fitted on these rows."""
    from mlauvv.selectors.foldeval import column_medians
    from mlauvv.selectors.lockcost import LockCostSelector

    if kind not in KINDS:
        raise ConfigError(f"sequential chooser {kind!r}: choose one of {list(KINDS)}")
    k = cost.shape[1]
    if kind == "single-best":
        mean = cost.mean(axis=0)
        return lambda Xq, S: np.tile(mean, (Xq.shape[0], 1))
    med = column_medians(X)

    def fill(A: np.ndarray) -> np.ndarray:
        return np.where(np.isfinite(A), A, med)

    sel = LockCostSelector(tune=False, random_state=random_state, **dict(params or {}))
    cand = [str(j) for j in range(k)]
    if kind == "lock-rf":
        sel.fit(fill(X), np.argmin(cost, axis=1).astype(str), costs=cost, candidates=cand)
        return lambda Xq, S: sel.expected_costs(fill(Xq))
    Xa, ca = augmented(fill(X), cost, out, groups)
    sel.fit(Xa, np.argmin(ca, axis=1).astype(str), costs=ca, candidates=cand)
    return lambda Xq, S: sel.expected_costs(np.hstack([fill(Xq), S]))


def _sub(out: Outcomes, rows: np.ndarray) -> Outcomes:
    return Outcomes(out.valid[rows], out.confidence[rows], out.innovation[rows], out.time[rows])


def lofo_sequential(
    kind: str,
    X: np.ndarray,
    cost: np.ndarray,
    error_filled: np.ndarray,
    out: Outcomes,
    groups: np.ndarray,
    *,
    weights: tuple[float, float],
    schedules: Mapping[str, Sequence[Schedule]],
    grid: Sequence[Mapping[str, Any]] = ({},),
    n_inner: int = 3,
) -> dict[str, tuple[SequentialResult, list[tuple[dict[str, Any], Schedule]]]]:
    """Each flight (``groups``, rows consecutive and in frame order) flown by chooser ``kind``
    fitted on the other flights, once per entry of ``schedules`` (a name -> the schedules that
    inner cross-validation chooses from, with the ``grid`` entry). ``weights`` = ``(error,
    time)`` of the criteria that judge a schedule (all its runs' time charged). Returns per
    name the per-row result and each fold's picks; the inner fits are shared by the names."""
    union = list(dict.fromkeys(s for group in schedules.values() for s in group))
    n = cost.shape[0]
    Picks = list[tuple[dict[str, Any], Schedule]]
    acc: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, Picks]] = {
        name: (np.empty(n, np.int64), np.empty(n, np.int64), np.empty(n), np.empty(n), [])
        for name in schedules
    }
    for f in dict.fromkeys(np.asarray(groups).tolist()):
        te, tr = np.flatnonzero(groups == f), np.flatnonzero(groups != f)
        inner = inner_flight_folds(groups[tr], n_inner)
        total = np.zeros((len(grid), len(union)))  # summed inner cost per (grid entry, schedule)
        tuning = len(grid) > 1 or len(union) > 1
        for gi, g in enumerate(grid if tuning else ()):
            for i in np.unique(inner):
                a, b = tr[inner != i], tr[inner == i]
                fn = fit_expected(kind, X[a], cost[a], _sub(out, a), groups[a], g)
                for si, s in enumerate(union):
                    res = run_sequential(fn, X[b], _sub(out, b), error_filled[b], groups[b], s)
                    total[gi, si] += res.cost(*weights).sum()
        fitted: dict[int, Expected] = {}
        for name, group in schedules.items():
            cols = [union.index(s) for s in group]
            sub = total[:, cols]
            gi, sj = (int(v) for v in np.unravel_index(int(np.argmin(sub)), sub.shape))
            if gi not in fitted:
                fitted[gi] = fit_expected(
                    kind, X[tr], cost[tr], _sub(out, tr), groups[tr], grid[gi]
                )
            s_use = group[sj]
            res = run_sequential(
                fitted[gi], X[te], _sub(out, te), error_filled[te], groups[te], s_use
            )
            used, runs, err, tm, picks = acc[name]
            used[te], runs[te], err[te], tm[te] = res.used, res.runs, res.error, res.time
            picks.append((dict(grid[gi]), s_use))
    return {nm: (SequentialResult(*v[:4]), v[4]) for nm, v in acc.items()}
