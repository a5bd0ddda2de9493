"""An algorithm-selection scenario: what ASlib folders and flight tables both become.

``cost`` ``(n, k)`` is what a selector minimises: PAR10 for runtime scenarios (a run that is
not ``ok`` or exceeds the cutoff costs 10 x cutoff), the performance itself for quality
scenarios (negated where ``maximize``), the criteria cost for a flight. ``feature_cost``
``(n,)`` is what computing the used feature steps costs per instance (runtime scenarios only);
``presolved_cost`` ``(n,)`` is the cost at which a feature step already solved the instance
(NaN where none did). ``folds`` ``(n,)`` are the cv.arff folds (1..F) or, for flights, one fold
per flight.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mlauvv.errors import ConfigError, DataError
from mlauvv.selectors.presolve import Schedule, after_presolve, presolved_at, with_backup

PAR_FACTOR = 10.0


@dataclass
class Scenario:
    scenario_id: str
    instances: list[str]
    algorithms: list[str]
    performance: np.ndarray
    """``(n, k)`` the raw performance measure (mean over repetitions); NaN where missing."""
    ok: np.ndarray
    """``(n, k)`` bool: every repetition of the run had runstatus ``ok``."""
    X: np.ndarray
    """``(n, d)`` float64 features of the used steps; NaN where a value is missing."""
    feature_names: list[str]
    folds: np.ndarray
    performance_type: str = "runtime"
    measure: str = "runtime"
    maximize: bool = False
    cutoff: float | None = None
    feature_cost: np.ndarray | None = None
    presolved_cost: np.ndarray | None = None
    used_steps: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    extras: dict[str, np.ndarray] = field(default_factory=dict)
    """Other ``(n, k)`` measures reported beside the cost (a flight's error_m, runtime_ms)."""
    cost: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        n, k = self.performance.shape
        if self.ok.shape != (n, k) or self.X.shape[0] != n or self.folds.shape != (n,):
            raise DataError(f"scenario {self.scenario_id}: inconsistent array shapes")
        if self.performance_type not in ("runtime", "solution_quality"):
            raise ConfigError(
                f"scenario {self.scenario_id}: performance_type {self.performance_type!r} is not "
                "runtime or solution_quality"
            )
        if self.feature_cost is None:
            self.feature_cost = np.zeros(n)
        if self.presolved_cost is None:
            self.presolved_cost = np.full(n, np.nan)
        self.cost = self._cost_matrix()

    def _fc(self) -> np.ndarray:
        assert self.feature_cost is not None  # set in __post_init__
        return self.feature_cost

    def _pre(self) -> np.ndarray:
        assert self.presolved_cost is not None  # set in __post_init__
        return self.presolved_cost

    @property
    def runtime(self) -> bool:
        return self.performance_type == "runtime"

    @property
    def penalty(self) -> float:
        """PAR10's charge for an unsolved instance (runtime scenarios)."""
        return PAR_FACTOR * float(self.cutoff) if self.cutoff is not None else float("nan")

    def _cost_matrix(self) -> np.ndarray:
        perf = np.asarray(self.performance, dtype=np.float64)
        if self.runtime:
            if self.cutoff is None:
                raise DataError(f"scenario {self.scenario_id}: a runtime scenario needs a cutoff")
            # Recomputed from runstatus: some scenarios store a timeout as the cutoff, others as
            # 10 x cutoff already; both become 10 x cutoff here, and so does a run over the cutoff.
            solved = self.ok & np.isfinite(perf) & (perf <= self.cutoff)
            return np.where(solved, perf, self.penalty)
        cost = -perf if self.maximize else perf.copy()
        bad = ~np.isfinite(cost)
        if bad.all():
            raise DataError(f"scenario {self.scenario_id}: no run has a value")
        # Quality scenarios have no PAR penalty: a failed run keeps the value it was given (an
        # exported flight gives its invalid fixes the penalty error); one without a value is
        # charged the worst value seen, so a selector cannot gain by picking failures.
        cost[bad] = np.max(cost[~bad])
        return cost

    def __len__(self) -> int:
        return len(self.instances)

    # -- what a choice costs ---------------------------------------------------------------
    def sbs_vbs(self) -> tuple[int, float, float]:
        """``(column of the single best solver, its mean cost, the virtual best's mean cost)``
        over all instances (the ASlib/LLAMA convention; an SBS picked on training folds only
        makes gaps look better)."""
        j = int(np.argmin(self.cost.mean(axis=0)))
        return j, float(self.cost[:, j].mean()), float(self.cost.min(axis=1).mean())

    def charged(
        self,
        rows: np.ndarray,
        choice: np.ndarray,
        *,
        features: bool = True,
        schedule: Schedule | None = None,
        runner_up: np.ndarray | None = None,
    ) -> np.ndarray:
        """Cost of running algorithm column ``choice[i]`` on instance ``rows[i]``.

        With ``features`` (a selector that needs features) a runtime scenario charges the
        feature cost: feature time + runtime over the cutoff is a timeout, and an instance that
        a feature step presolved costs that step's cumulative feature time. A pre-solving
        ``schedule`` runs first (runtime scenarios; accounting in :mod:`presolve`); its backup
        slot, if any, runs the selector's ``runner_up`` columns after the features.
        """
        rows, choice = np.asarray(rows), np.asarray(choice)
        base = self.cost[rows, choice]
        cut = float(self.cutoff or 0.0)
        pre = self._pre()[rows]
        if self.runtime and features:
            fc = self._fc()[rows]
            total = np.where(base < self.penalty, base + fc, self.penalty)
            total = np.where(total > cut, self.penalty, total)
            base = np.where(np.isfinite(pre), np.where(pre <= cut, pre, self.penalty), total)
        if not (schedule and self.runtime):
            return base
        schedule.check(self.algorithms, cut)
        if schedule.backup > 0:
            if runner_up is None:
                raise ConfigError("a schedule with a backup slot needs the selector's runner-up")
            # What each instance spent before the selected algorithms: its features (NaN where
            # a feature step solved it, so that it never gets there).
            spent = self._fc()[rows] if features else np.zeros(rows.shape[0])
            spent = np.where(features & np.isfinite(pre), np.nan, spent)
            base = with_backup(base, choice, np.asarray(runner_up), self.cost[rows], spent,
                               schedule.backup, cut, self.penalty)  # fmt: skip
        cols = [self.algorithms.index(s.algorithm) for s in schedule.slots]
        at = presolved_at(self.cost[rows], cols, [s.budget for s in schedule.slots])
        rest = after_presolve(base, schedule.total, cut, self.penalty)
        return np.where(np.isfinite(at), at, rest)

    def solved(self, rows: np.ndarray, charged: np.ndarray) -> np.ndarray:
        """Which charged costs are solved runs (runtime) -- all True for quality scenarios."""
        if not self.runtime:
            return np.ones(len(rows), dtype=bool)
        return np.asarray(charged) < self.penalty

    def subset(self, rows: np.ndarray) -> Scenario:
        rows = np.asarray(rows)
        return Scenario(
            scenario_id=self.scenario_id, instances=[self.instances[i] for i in rows],
            algorithms=list(self.algorithms), performance=self.performance[rows],
            ok=self.ok[rows], X=self.X[rows], feature_names=list(self.feature_names),
            folds=self.folds[rows], performance_type=self.performance_type, measure=self.measure,
            maximize=self.maximize, cutoff=self.cutoff, feature_cost=self._fc()[rows],
            presolved_cost=self._pre()[rows], used_steps=list(self.used_steps),
            notes=list(self.notes), extras={k: v[rows] for k, v in self.extras.items()},
        )  # fmt: skip

    def summary(self) -> str:
        kind = f"runtime, cutoff {self.cutoff:g}" if self.runtime else "solution quality"
        return (
            f"{self.scenario_id}: {len(self)} instances, {len(self.algorithms)} algorithms, "
            f"{len(self.feature_names)} features ({kind}), {len(np.unique(self.folds))} folds"
        )


def scenario_from_selection(data, *, folds: np.ndarray, scenario_id: str = "flight") -> Scenario:
    """A flight's :class:`~mlauvv.selectors.targets.SelectionData` as a quality scenario.

    The criteria cost (error and time weights, an invalid fix charged the penalty) is the
    performance; ``folds`` ``(n,)`` say which frames are judged together (one per flight, so
    that frames of one flight are never on both sides).
    """
    if data.X is None:
        raise DataError("a flight scenario needs features attached to its selection data")
    folds = np.asarray(folds, dtype=np.int64)
    if folds.shape != (len(data),):
        raise DataError(f"flight scenario: {folds.shape} folds for {len(data)} frames")
    return Scenario(
        scenario_id=scenario_id,
        instances=[str(f) for f in data.frames],
        algorithms=list(data.pipelines),
        performance=np.asarray(data.cost, dtype=np.float64),
        ok=np.ones(data.cost.shape, dtype=bool),
        X=np.asarray(data.X, dtype=np.float64),
        feature_names=list(data.feature_names),
        folds=folds,
        performance_type="solution_quality",
        measure=f"cost({data.criteria})",
        extras={
            "error_m": np.asarray(data.error_filled, dtype=np.float64),
            "runtime_ms": np.nan_to_num(np.asarray(data.runtime, dtype=np.float64), nan=0.0),
        },
    )


def flights_scenario(datas, names, *, scenario_id: str = "flights") -> Scenario:
    """Several flights' selection data as one scenario with one fold per flight.

    Pipelines and feature names must agree; one penalty for an invalid fix (the largest of the
    flights' own) is charged in all of them, so the same failure costs the same everywhere.
    """
    from dataclasses import replace

    if len(datas) < 2 or len(datas) != len(names):
        raise DataError("a multi-flight scenario needs at least 2 flights, each with a name")
    first = datas[0]
    for d, nm in zip(datas, names, strict=True):
        if tuple(d.pipelines) != tuple(first.pipelines):
            raise DataError(
                f"flight {nm}: pipelines {list(d.pipelines)} differ from {list(first.pipelines)}"
            )
        if d.X is None or tuple(d.feature_names) != tuple(first.feature_names):
            raise DataError(f"flight {nm}: features missing or named differently")
    pen = max(float(d.criteria.invalid_error_m) for d in datas)
    datas = [d.recost(replace(d.criteria, invalid_error_m=pen)) for d in datas]
    parts = [
        scenario_from_selection(d, folds=np.full(len(d), i + 1), scenario_id=nm)
        for i, (d, nm) in enumerate(zip(datas, names, strict=True))
    ]
    return Scenario(
        scenario_id=scenario_id,
        instances=[f"{nm}:{s}" for p, nm in zip(parts, names, strict=True) for s in p.instances],
        algorithms=list(first.pipelines),
        performance=np.vstack([p.performance for p in parts]),
        ok=np.vstack([p.ok for p in parts]),
        X=np.vstack([p.X for p in parts]),
        feature_names=list(first.feature_names),
        folds=np.concatenate([p.folds for p in parts]),
        performance_type="solution_quality",
        measure=parts[0].measure,
        extras={k: np.vstack([p.extras[k] for p in parts]) for k in parts[0].extras},
    )
