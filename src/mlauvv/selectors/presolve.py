"""Static pre-solving schedules (3S, flexfolio, AutoFolio): run a few algorithms briefly first.

A :class:`Schedule` is a list of slots ``(algorithm, budget seconds)`` run one after the other
*before* the features are computed. Accounting (exact, per instance, runtime scenarios only):

* the first slot whose algorithm solves the instance (runstatus ok, runtime <= its budget)
  ends the run: the instance costs the budgets of the slots before it plus that runtime;
  no feature cost, no selection;
* an instance no slot solves pays the whole schedule's time ``P``, then what it would have
  paid without a schedule (feature cost if the selector uses features, the selected
  algorithm's runtime; a feature step that presolves it costs its cumulative feature time),
  and all that against the one cutoff: ``P + features + runtime > cutoff`` is a timeout,
  charged PAR10's 10 x cutoff;
* a ``backup`` of ``B`` seconds (a per-instance slot, as in 3S or SUNNY's schedules of the
  neighbours' solvers): after the features, the selector's *runner-up* runs for ``B``
  seconds before its first choice. Where the runner-up solves within ``B`` the instance costs
  ``P + features + its runtime``; else ``P + features + B + the first choice's runtime``,
  again against the cutoff. A selector's second guess is often right where its first is
  wrong, and one rescued timeout pays ``B`` on many instances.

:func:`choose_schedule` picks the schedule on *training* instances only: the one that least
costs there given the selector's *out-of-sample* choices (out-of-bag or inner-CV choices;
in-sample ones would make selection look better than it is and pre-solving look worse), among
"every useful algorithm for one budget b" (b from a log grid) or none; a greedy search over
per-slot budgets is an option.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from mlauvv.errors import ConfigError, ModelFileError


@dataclass(frozen=True)
class Slot:
    algorithm: str
    budget: float
    """Seconds the algorithm runs before it is stopped."""


@dataclass(frozen=True)
class Schedule:
    """Slots run in order before feature computation; empty: no pre-solving."""

    slots: tuple[Slot, ...] = ()
    backup: float = 0.0
    """Seconds the selector's runner-up runs after the features (0: no backup slot)."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.backup) and self.backup >= 0):
            raise ConfigError(f"schedule: backup must be seconds >= 0, got {self.backup!r}")

    @property
    def total(self) -> float:
        """``P``: what an instance that no slot solves has spent before its features."""
        return float(sum(s.budget for s in self.slots))

    def __bool__(self) -> bool:
        return bool(self.slots) or self.backup > 0

    def describe(self) -> str:
        text = ", ".join(f"{s.algorithm} {s.budget:.3g} s" for s in self.slots) or "none"
        return text + (f"; runner-up {self.backup:.3g} s" if self.backup > 0 else "")

    def to_json(self) -> list[dict[str, Any]]:
        return [{"algorithm": s.algorithm, "budget": s.budget} for s in self.slots]

    @classmethod
    def from_json(cls, doc: Any, *, algorithms: list[str] | None = None) -> Schedule:
        """The schedule of a model file; :class:`ModelFileError` (one line) if malformed."""
        if doc is None:
            return cls()
        if not isinstance(doc, list):
            raise ModelFileError("'schedule' must be a list of {algorithm, budget} slots or null")
        slots = []
        for i, s in enumerate(doc):
            if not isinstance(s, dict) or set(s) != {"algorithm", "budget"}:
                raise ModelFileError(
                    f"'schedule' slot {i} must be an object with exactly 'algorithm' and 'budget'"
                )
            a, b = s["algorithm"], s["budget"]
            if not isinstance(a, str) or not a:
                raise ModelFileError(f"'schedule' slot {i}: algorithm must be a name, got {a!r}")
            if algorithms is not None and a not in algorithms:
                raise ModelFileError(
                    f"'schedule' slot {i}: algorithm {a!r} is not among the model's {algorithms}"
                )
            if (
                isinstance(b, bool)
                or not isinstance(b, int | float)
                or not (math.isfinite(b) and b > 0)
            ):
                raise ModelFileError(f"'schedule' slot {i}: budget must be seconds > 0, got {b!r}")
            slots.append(Slot(a, float(b)))
        if len({s.algorithm for s in slots}) != len(slots):
            raise ModelFileError("'schedule' names an algorithm twice")
        return cls(tuple(slots))

    def check(self, algorithms: list[str], cutoff: float) -> None:
        for s in self.slots:
            if s.algorithm not in algorithms:
                raise ConfigError(f"schedule: {s.algorithm!r} is not among {algorithms}")
        if self.total + self.backup >= cutoff:
            raise ConfigError(
                f"schedule: its {self.total + self.backup:g} s reach the cutoff {cutoff:g} s "
                "(nothing left)"
            )


def backup_from_json(doc: Any) -> float:
    """A model file's ``backup`` (seconds > 0, or null: none); :class:`ModelFileError` if not."""
    if doc is None:
        return 0.0
    if (
        isinstance(doc, bool)
        or not isinstance(doc, int | float)
        or not (math.isfinite(doc) and doc > 0)
    ):
        raise ModelFileError(f"'backup' must be seconds > 0 or null, got {doc!r}")
    return float(doc)


def with_backup(
    base: np.ndarray,
    first: np.ndarray,
    second: np.ndarray,
    cost: np.ndarray,
    spent: np.ndarray,
    budget: float,
    cutoff: float,
    penalty: float,
) -> np.ndarray:
    """What instances pay when the runner-up ``second`` runs ``budget`` s before ``first``.

    ``base`` ``(n,)``: their cost without the backup (the first choice's runtime + ``spent``,
    or the penalty); ``cost`` ``(n, k)`` PAR10 of every algorithm; ``spent`` ``(n,)`` what
    each had spent before the selected algorithms ran (its features), NaN where the instance
    never reaches them (a feature step solved it: ``base`` stays).
    """
    rows = np.arange(base.shape[0])
    c2 = cost[rows, second]
    runs = np.isfinite(spent) & (second != first)
    spent = np.nan_to_num(spent)
    t = np.where(c2 <= budget, spent + c2, np.where(base < penalty, base + budget, penalty))
    t = np.where(t > cutoff, penalty, t)
    return np.where(runs, t, base)


def presolved_at(cost: np.ndarray, columns: list[int], budgets: list[float]) -> np.ndarray:
    """``(n,)`` time at which the slots ``(columns[s], budgets[s])`` solve each instance, NaN
    where none does. ``cost`` is the PAR10 matrix: a solved run's runtime, else the penalty
    (which exceeds any budget below the cutoff, so a failed run never counts as solved)."""
    n = cost.shape[0]
    at = np.full(n, np.nan)
    spent = 0.0
    for j, b in zip(columns, budgets, strict=True):
        hit = np.isnan(at) & (cost[:, j] <= b)
        at[hit] = spent + cost[hit, j]
        spent += b
    return at


def after_presolve(after: np.ndarray, spent: float, cutoff: float, penalty: float) -> np.ndarray:
    """What unsolved instances pay: ``spent`` + their cost without a schedule ``after`` (a
    solved run's feature + algorithm time, or the penalty), a timeout past the cutoff."""
    total = after + spent
    return np.where((after >= penalty) | (total > cutoff), penalty, total)


def _mean_cost(
    cost: np.ndarray,
    after: np.ndarray,
    sched: Schedule,
    algorithms: list[str],
    cutoff: float,
    penalty: float,
) -> float:
    cols = [algorithms.index(x.algorithm) for x in sched.slots]
    at = presolved_at(cost, cols, [x.budget for x in sched.slots])
    rest = after_presolve(after, sched.total, cutoff, penalty)
    return float(np.where(np.isfinite(at), at, rest).mean())


def uniform_schedule(cost: np.ndarray, algorithms: list[str], budget: float) -> Schedule:
    """Every algorithm that solves a training instance within ``budget``, each for ``budget``
    seconds, the one that solves most first (ties: the scenario's order)."""
    solves = (cost <= budget).sum(axis=0)
    order = np.argsort(-solves, kind="stable")
    return Schedule(tuple(Slot(algorithms[j], float(budget)) for j in order if solves[j] > 0))


def choose_schedule(
    cost: np.ndarray,
    after: np.ndarray,
    algorithms: list[str],
    *,
    cutoff: float,
    penalty: float,
    search: str = "uniform",
    max_share: float = 0.1,
    grid: int = 24,
    max_slots: int = 3,
    min_gain: float = 0.002,
) -> Schedule:
    """The schedule for training instances that least costs there (module docstring).

    ``cost`` ``(n, k)`` PAR10 of every algorithm, ``after`` ``(n,)`` what each instance costs
    without a schedule under the selector's out-of-sample choice (feature time included).
    ``search``: ``"uniform"`` (default) -- one budget ``b`` for every algorithm that solves a
    training instance within it, ``b`` from a log grid of ``grid`` values between 1/10000 and
    1/50 of the cutoff, the whole schedule within ``max_share`` of it, or no schedule;
    ``"greedy"`` -- up to ``max_slots`` slots of their own budgets, appended while one lowers
    the training cost by ``min_gain`` (relative). On the shared ASlib scenarios the greedy
    schedules fit the few training instances that each slot rescues (QBF-2011, pairwise-rf:
    0.930 closed gap against 0.941 uniform), so one shared budget is the default.
    """
    if not 0 < max_share < 1 or max_slots < 0 or grid < 1 or search not in ("uniform", "greedy"):
        raise ConfigError(
            f"schedule search {search!r} (uniform or greedy): max_share {max_share} must be in "
            f"(0, 1), max_slots {max_slots} >= 0, grid {grid} >= 1"
        )
    n, k = cost.shape
    if n == 0:
        return Schedule()
    limit = max_share * cutoff
    if search == "uniform":
        best, pick = _mean_cost(cost, after, Schedule(), algorithms, cutoff, penalty), Schedule()
        for b in cutoff * np.geomspace(1e-4, 0.02, grid):
            sched = uniform_schedule(cost, algorithms, float(b))
            if not sched or sched.total > limit:
                continue
            mean = _mean_cost(cost, after, sched, algorithms, cutoff, penalty)
            if mean < best:
                best, pick = mean, sched
        return pick
    # Budgets on a log grid from 1/1000 of the limit: an instance solved in 0.3 s should
    # not force a 10 s slot, and a grid (not the training runtimes themselves) keeps the
    # budgets from fitting single instances.
    budgets = limit * np.geomspace(1e-3, 1.0, grid)
    solved_at = np.full(n, np.nan)
    spent = 0.0
    best = float(after_presolve(after, 0.0, cutoff, penalty).mean())
    slots: list[Slot] = []
    used: set[int] = set()
    for _ in range(max_slots):
        open_ = np.isnan(solved_at)
        done = float(np.nansum(solved_at))
        cand: tuple[float, int, float] | None = None
        for j in range(k):
            if j in used:
                continue
            cj = cost[:, j]
            for b in budgets[budgets <= limit - spent + 1e-9]:
                hit = open_ & (cj <= b)
                rest = open_ & ~hit
                mean = (
                    done
                    + float((spent + cj[hit]).sum())
                    + float(after_presolve(after[rest], spent + b, cutoff, penalty).sum())
                ) / n
                if cand is None or mean < cand[0]:
                    cand = (mean, j, float(b))
        if cand is None or cand[0] > best * (1.0 - min_gain):
            break
        best, j, b = cand
        hit = np.isnan(solved_at) & (cost[:, j] <= b)
        solved_at[hit] = spent + cost[hit, j]
        spent += b
        used.add(j)
        slots.append(Slot(algorithms[j], b))
    return Schedule(tuple(slots))
