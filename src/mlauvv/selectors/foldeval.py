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

Pre-solving (``presolve="on"`` or ``"both"``, runtime scenarios): per fold, a static schedule
(:mod:`presolve`) is chosen on the training folds from the selector's out-of-sample choices
there (its out-of-bag ones where it has them, ``auto``'s inner-fold ones, else those of
``inner_folds`` inner folds) and run before the selector on the test fold; with ``backup``
(default) the selectors that use features may also get a backup slot for their runner-up
after the features (:mod:`presolve`), its budget chosen on the same training choices. With ``"both"`` every selector (but the oracle)
is reported twice, ``NAME`` without and ``NAME+presolve`` with its schedules, from the same
fits.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from mlauvv.errors import ConfigError, DataError
from mlauvv.framework.core.registry import Registries, registries
from mlauvv.selectors.presolve import Schedule, choose_schedule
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
    schedules: list[list[dict[str, Any]]] | None = None
    """Per fold, the pre-solving schedule used (None: the selector ran without one)."""
    backups: list[float] | None = None
    """Per fold, the backup slot's seconds for the runner-up (0: none)."""

    @property
    def schedule(self) -> str:
        """What the schedule column says: ``-`` without; else folds with one and mean total,
        and folds with a backup slot and its mean budget."""
        if self.schedules is None:
            return "-"
        used = [sum(float(x["budget"]) for x in f) for f in self.schedules if f]
        text = (
            f"{len(used)}/{len(self.schedules)} folds, mean {np.mean(used):.3g} s"
            if used
            else f"none of {len(self.schedules)} folds"
        )
        b = [x for x in self.backups or [] if x > 0]
        return text + (f"; runner-up {len(b)} folds, mean {np.mean(b):.3g} s" if b else "")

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
                "schedule": s.schedule,
                "schedules": s.schedules,
                "backups": s.backups,
                **({"extras": s.extras} if s.extras else {}),
            }
            for s in self.scores
        }
        del doc["scores"]
        return doc


def closed_gap(sbs: float, vbs: float, value: float) -> float:
    """``(SBS - AS) / (SBS - VBS)``; NaN when SBS == VBS (nothing to close)."""
    return float((sbs - value) / (sbs - vbs)) if sbs - vbs > 1e-12 else float("nan")


def column_medians(train: np.ndarray) -> np.ndarray:
    """The training columns' medians over finite values (0 where a column has none)."""
    if not len(train):
        return np.zeros(train.shape[1] if train.ndim == 2 else 0)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # an all-NaN column: 0 below
        med = np.nanmedian(np.where(np.isfinite(train), train, np.nan), axis=0)
    return np.where(np.isfinite(med), med, 0.0)


def impute(train: np.ndarray, *others: np.ndarray) -> list[np.ndarray]:
    """Fill NaN with the training columns' medians (0 where a column has no value at all)."""
    med = column_medians(train)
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


def ranked_columns(
    sel: Any, scen: Scenario, rows: np.ndarray, X: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``(first, runner_up)`` columns: the selector's choice and its second-ranked candidate
    (by ``predict_proba``; the choice itself where it ranks nothing else)."""
    first = predict_columns(sel, scen, rows, X)
    classes = getattr(sel, "classes_", None)
    if getattr(sel, "needs_costs_to_predict", False) or classes is None or len(classes) < 2:
        return first, first.copy()
    from mlauvv.selectors.costsensitive import top_two

    _, second = top_two(np.asarray(sel.predict_proba(X), dtype=np.float64))
    col = {a: j for j, a in enumerate(scen.algorithms)}
    runner = np.array([col[str(c)] for c in np.asarray(classes)[second]], dtype=np.int64)
    return first, runner


def out_of_sample_choices(
    sel: Any,
    name: str,
    scen: Scenario,
    rows: np.ndarray,
    X: np.ndarray,
    *,
    params: Mapping[str, Any] | None = None,
    regs: Registries | None = None,
    inner_folds: int = 3,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """``(choices, runner_ups)`` columns for the training ``rows`` that no model trained on
    them made: the fitted selector's out-of-bag ones (``oob_choice_``, ``oob_runner_up_``,
    over its ``classes_``) where it has them, else those of ``inner_folds`` seeded inner folds
    (one fit each)."""
    oob = getattr(sel, "oob_choice_", None)  # auto: its chosen approach's inner-fold ones
    if oob is not None and len(oob) == len(rows):
        col = {a: j for j, a in enumerate(scen.algorithms)}
        cls = np.asarray(sel.classes_)
        runner = getattr(sel, "oob_runner_up_", oob)
        return (
            np.array([col[str(c)] for c in cls[np.asarray(oob)]], dtype=np.int64),
            np.array([col[str(c)] for c in cls[np.asarray(runner)]], dtype=np.int64),
        )
    from sklearn.model_selection import KFold

    out = np.empty(len(rows), dtype=np.int64)
    out2 = np.empty(len(rows), dtype=np.int64)
    k = max(2, min(inner_folds, len(rows)))
    for a, b in KFold(k, shuffle=True, random_state=seed).split(rows):
        Xa, Xb = impute(X[a], X[b])
        inner = fit_on(name, scen, rows[a], Xa, params=params, regs=regs)
        out[b], out2[b] = ranked_columns(inner, scen, rows[b], Xb)
    return out, out2


BACKUP_SHARES = (0.0, *np.geomspace(0.002, 0.15, 14).tolist())
"""Backup-slot budgets tried, as shares of the cutoff (0: none)."""

SCHEDULE_KINDS = ("none", "static", "backup")
"""What a schedule may hold, simplest first: nothing, static slots, static slots + backup."""


def _search(
    scen: Scenario,
    rows: np.ndarray,
    choice: np.ndarray,
    runner_up: np.ndarray | None,
    kind: str,
    features: bool,
    search: Mapping[str, Any],
) -> Schedule:
    """The schedule of ``kind`` that least costs on ``rows`` (their out-of-sample choices)."""
    if kind == "none" or len(rows) == 0:
        return Schedule()
    cutoff = float(scen.cutoff or 0.0)
    shares = BACKUP_SHARES if kind == "backup" else (0.0,)
    best: tuple[float, Schedule] | None = None
    for share in shares:
        backup = Schedule(backup=share * cutoff)
        after = scen.charged(rows, choice, features=features, schedule=backup or None,
                             runner_up=runner_up)  # fmt: skip
        static = choose_schedule(scen.cost[rows], after, scen.algorithms, cutoff=cutoff,
                                 penalty=scen.penalty, **search)  # fmt: skip
        sched = Schedule(static.slots, backup=backup.backup)
        mean = float(scen.charged(rows, choice, features=features, schedule=sched,
                                  runner_up=runner_up).mean())  # fmt: skip
        if best is None or mean < best[0]:
            best = (mean, sched)
    assert best is not None
    return best[1]


def schedule_for(
    scen: Scenario,
    rows: np.ndarray,
    choice: np.ndarray,
    *,
    features: bool,
    runner_up: np.ndarray | None = None,
    check_folds: int = 5,
    seed: int = 0,
    **search: Any,
) -> Schedule:
    """The pre-solving schedule for training ``rows`` given out-of-sample ``choice`` (and, where
    given, ``runner_up``: then a backup slot of a budget in :data:`BACKUP_SHARES` of the
    cutoff may be added).

    Which kind of schedule (:data:`SCHEDULE_KINDS`) is decided by ``check_folds`` seeded folds
    of the training rows: each kind's search runs on the other folds and is charged on the
    held-out one; the kind with the least total wins (ties: the simpler), then its search runs
    on all rows. Choosing a schedule and judging it on the same instances favours the richer
    kinds (on CSP-2010 an in-sample backup slot cost pairwise-rf 0.06 of closed gap).
    """
    if not scen.runtime or len(rows) == 0:
        return Schedule()
    kinds = [k for k in SCHEDULE_KINDS if k != "backup" or runner_up is not None]
    rows, choice = np.asarray(rows), np.asarray(choice)
    pick = kinds[-1]
    if check_folds >= 2 and len(rows) >= 2 * check_folds:
        from sklearn.model_selection import KFold

        paid = dict.fromkeys(kinds, 0.0)
        for a, b in KFold(check_folds, shuffle=True, random_state=seed).split(rows):
            r2a = None if runner_up is None else runner_up[a]
            r2b = None if runner_up is None else runner_up[b]
            for k in kinds:
                s = _search(scen, rows[a], choice[a], r2a, k, features, search)
                paid[k] += float(scen.charged(rows[b], choice[b], features=features,
                                              schedule=s or None, runner_up=r2b).sum())  # fmt: skip
        pick = min(kinds, key=lambda k: paid[k])
    return _search(scen, rows, choice, runner_up, pick, features, search)


def _score(
    scen: Scenario, name: str, charged: np.ndarray, chosen: np.ndarray, seconds: tuple, gap
) -> SelectorScore:
    all_rows = np.arange(len(scen))
    mean = float(charged.mean())
    names, counts = np.unique(chosen, return_counts=True)
    return SelectorScore(
        selector=name, cost=mean, solved=int(scen.solved(all_rows, charged).sum()),
        closed_gap=gap(mean), seconds=seconds[0], cpu_seconds=seconds[1],
        choices={scen.algorithms[j]: int(c) for j, c in zip(names, counts, strict=True)},
        extras={k: float(v[all_rows, chosen].sum()) for k, v in scen.extras.items()},
    )  # fmt: skip


PRESOLVE = ("off", "on", "both")


def evaluate_scenario(
    scen: Scenario,
    selectors: Sequence[str],
    *,
    params: Mapping[str, Mapping[str, Any]] | None = None,
    feature_costs: bool = True,
    presolve: str = "off",
    schedule_search: Mapping[str, Any] | None = None,
    backup: bool = True,
    regs: Registries | None = None,
    progress: Callable[[str, int, int], None] | None = None,
) -> ScenarioReport:
    """Run every selector over the scenario's folds (see the module docstring)."""
    if not selectors:
        raise ConfigError("select-eval: give at least one selector")
    if presolve not in PRESOLVE:
        raise ConfigError(f"presolve {presolve!r} must be one of {list(PRESOLVE)}")
    folds = np.unique(scen.folds)
    if folds.size < 2:
        raise DataError(f"scenario {scen.scenario_id}: needs at least 2 folds, has {folds.size}")
    t_all = time.perf_counter()
    n = len(scen)
    sbs_j, sbs_mean, vbs_mean = scen.sbs_vbs()
    all_rows = np.arange(n)
    sbs_cost = scen.cost[:, sbs_j]
    vbs_cost = scen.cost.min(axis=1)
    params = params or {}
    search = dict(schedule_search or {})
    scores = []
    for name in dict.fromkeys(selectors):
        t0, c0 = time.perf_counter(), time.process_time()
        feats = feature_costs and name not in NO_FEATURES
        # Schedules only where they can mean something: runtime scenarios, not the oracle.
        sched = presolve != "off" and scen.runtime and name != "oracle"
        charged, chosen = np.empty(n), np.empty(n, dtype=np.int64)
        charged_s = np.empty(n)
        schedules: list[list[dict[str, Any]]] = []
        backups: list[float] = []
        for fi, f in enumerate(folds):
            if progress is not None:
                progress(name, fi, folds.size)
            te, tr = all_rows[scen.folds == f], all_rows[scen.folds != f]
            Xtr, Xte = impute(scen.X[tr], scen.X[te])
            sel = fit_on(name, scen, tr, Xtr, params=params.get(name), regs=regs)
            cols, runner = ranked_columns(sel, scen, te, Xte)
            chosen[te] = cols
            charged[te] = scen.charged(te, cols, features=feats)
            if sched:
                oos, oos2 = out_of_sample_choices(sel, name, scen, tr, scen.X[tr],
                                                  params=params.get(name), regs=regs)  # fmt: skip
                # A backup slot only for selectors that rank the candidates by features.
                s = schedule_for(scen, tr, oos, features=feats,
                                 runner_up=oos2 if feats and backup else None, **search)  # fmt: skip
                schedules.append(s.to_json())
                backups.append(s.backup)
                charged_s[te] = scen.charged(te, cols, features=feats, schedule=s,
                                             runner_up=runner)  # fmt: skip
        secs = (time.perf_counter() - t0, time.process_time() - c0)
        gap = lambda v: closed_gap(sbs_mean, vbs_mean, v)  # noqa: E731
        if presolve != "on" or not sched:
            scores.append(_score(scen, name, charged, chosen, secs, gap))
        if sched:
            row = _score(scen, f"{name}+presolve", charged_s, chosen, secs, gap)
            row.schedules, row.backups = schedules, backups
            scores.append(row)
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
