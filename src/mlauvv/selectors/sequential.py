"""Selection in flight order: the chooser of frame ``t`` sees what frame ``t - 1`` told it.

Ground type changes slowly along a track, so whether a pipeline holds on one frame says much
about the next (dev flights: a ``gradorient`` chain that locked stays locked with P 0.89, one
that slipped re-locks with P 0.5). In flight only the pipeline that *ran* is observed, so the
context of frame ``t`` is that pipeline's outcome at ``t - 1``: which one ran, whether it gave a
fix, its confidence, and its innovation (the fix's distance from the prior it searched around,
what a navigator's gate sees). :func:`state_vector` makes that context; :data:`NO_STATE` is the
first frame's.

Training, without replaying any policy: every frame of the training flights appears once per
candidate that *could* have run at ``t - 1`` (:func:`augmented`), so a model learns the effect
of each possible previous choice from the full tables. Judging is sequential
(:func:`run_sequential`): a flight's frames in order, each choice made from the frame's own
features and the outcome of the previous choice only.

A gate turns the ranking into a fallback schedule: run the best-ranked candidate; if its fix
is refused (invalid, or innovation above ``gate_m``), run the next, up to ``tries``; the first
accepted fix is used (none accepted: the one of least innovation). Every run is charged its
time, so with a time weight the fallback must pay for itself.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from mlauvv.errors import ConfigError, DataError

NO_STATE = -1
"""The previous-choice index of a flight's first frame (nothing ran before it)."""
_NO_VALUE = -1.0  # confidence / innovation of "nothing ran": outside both columns' ranges


def state_names(candidates: Sequence[str]) -> list[str]:
    """Names of the context columns :func:`state_vector` appends to a frame's features."""
    return [f"prev_is_{c}" for c in candidates] + [
        "prev_valid",
        "prev_confidence",
        "prev_innovation_m",
    ]


@dataclass(frozen=True)
class Outcomes:
    """What running each candidate on each frame shows in flight, ``(n, k)`` arrays: ``valid``,
    ``confidence`` (NaN if none), ``innovation`` (m, NaN if invalid), and ``time`` (the time
    column the criteria charge, ms)."""

    valid: np.ndarray
    confidence: np.ndarray
    innovation: np.ndarray
    time: np.ndarray

    def __post_init__(self) -> None:
        shapes = {a.shape for a in (self.valid, self.confidence, self.innovation, self.time)}
        if len(shapes) != 1 or len(next(iter(shapes))) != 2:
            raise DataError(
                f"outcomes: valid, confidence, innovation, time differ in shape {shapes}"
            )

    def accepted(self, row: int, j: int, gate_m: float) -> bool:
        """Whether a navigator with a gate of ``gate_m`` metres takes candidate ``j``'s fix."""
        return bool(self.valid[row, j]) and float(self.innovation[row, j]) <= gate_m


def state_vector(out: Outcomes, row: int, j: int) -> np.ndarray:
    """The context a frame gets from candidate ``j`` having run on ``row`` (the frame before);
    ``j == NO_STATE``: nothing ran (the first frame)."""
    k = out.valid.shape[1]
    v = np.zeros(k + 3)
    if j == NO_STATE:
        v[k + 1 :] = _NO_VALUE
        return v
    v[j] = 1.0
    v[k] = float(out.valid[row, j])
    conf, inn = float(out.confidence[row, j]), float(out.innovation[row, j])
    v[k + 1] = conf if np.isfinite(conf) else _NO_VALUE
    # An invalid fix has no innovation; charge it as farther than any gate.
    v[k + 2] = inn if np.isfinite(inn) else 1e6
    return v


def _previous(groups: np.ndarray) -> np.ndarray:
    """Row of the frame before each row in its flight (rows of a flight in frame order), -1 first."""
    prev = np.arange(groups.size) - 1
    prev[0] = -1
    prev[1:][groups[1:] != groups[:-1]] = -1
    return prev


def augmented(
    X: np.ndarray, cost: np.ndarray, out: Outcomes, groups: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Training rows ``(X_aug, cost_aug)``: each frame once per candidate that could have run on
    the frame before it (once, with :data:`NO_STATE`, for a flight's first frame).

    ``groups`` names each row's flight; a flight's rows must be consecutive and in frame order.
    """
    _check_groups(groups)
    k = cost.shape[1]
    prev = _previous(groups)
    xs, cs = [], []
    for r in range(X.shape[0]):
        for j in [NO_STATE] if prev[r] < 0 else range(k):
            xs.append(np.concatenate([X[r], state_vector(out, int(prev[r]), j)]))
            cs.append(cost[r])
    return np.asarray(xs), np.asarray(cs)


def _check_groups(groups: np.ndarray) -> None:
    g = np.asarray(groups)
    starts = np.flatnonzero(np.r_[True, g[1:] != g[:-1]])
    if len(set(g[starts].tolist())) != starts.size:
        raise DataError("sequential selection: each flight's rows must be consecutive")


@dataclass(frozen=True)
class Schedule:
    """``tries`` candidates at most per frame, the next one run while the fix is refused by a
    gate of ``gate_m`` metres (``tries=1``: plain selection, the gate unused)."""

    tries: int = 1
    gate_m: float = float("inf")

    def __post_init__(self) -> None:
        if int(self.tries) < 1:
            raise ConfigError(f"schedule: tries must be >= 1, got {self.tries}")
        if not self.gate_m > 0:
            raise ConfigError(f"schedule: gate must be > 0 m, got {self.gate_m}")


@dataclass(frozen=True)
class SequentialResult:
    """Per frame: ``used`` (the candidate whose fix is reported), ``runs`` (how many ran),
    ``error`` (the reported fix's error, an invalid one charged the penalty) and ``time`` (all
    runs' time, ms)."""

    used: np.ndarray
    runs: np.ndarray
    error: np.ndarray
    time: np.ndarray

    def cost(self, w_error: float, w_time: float) -> np.ndarray:
        return w_error * self.error + w_time * self.time


def run_sequential(
    expected: Callable[[np.ndarray, np.ndarray], np.ndarray],
    X: np.ndarray,
    out: Outcomes,
    error_filled: np.ndarray,
    groups: np.ndarray,
    schedule: Schedule = Schedule(),
) -> SequentialResult:
    """Fly each flight's rows in order: rank the candidates by ``expected(X_rows, states)``
    (``(m, k)`` expected costs of rows ``X_rows`` with context ``states``, lower first) and run
    ``schedule``; the context of the next frame is the outcome of the candidate used.

    Only the outcomes of candidates that ran are read (what flight can see). Ranking every row
    under every possible context up front gives the same choices as one call per frame.
    """
    _check_groups(groups)
    n, k = error_filled.shape
    prev = _previous(groups)
    # All (row, previous candidate) contexts at once: one model call instead of n.
    rows, ctx, states = [], [], []
    for r in range(n):
        for j in [NO_STATE] if prev[r] < 0 else range(k):
            rows.append(r)
            ctx.append(j)
            states.append(state_vector(out, int(prev[r]), j))
    e = np.asarray(expected(X[np.asarray(rows)], np.asarray(states)))
    lookup = {(r, j): i for i, (r, j) in enumerate(zip(rows, ctx, strict=True))}
    used = np.empty(n, dtype=np.int64)
    runs = np.empty(n, dtype=np.int64)
    err, tm = np.empty(n), np.zeros(n)
    last = NO_STATE
    for r in range(n):
        if prev[r] < 0:
            last = NO_STATE
        order = np.argsort(e[lookup[(r, last)]], kind="stable")[: int(schedule.tries)]
        pick = None
        for i, j in enumerate(order):
            tm[r] += out.time[r, j]
            if out.accepted(r, int(j), schedule.gate_m):
                pick, runs[r] = int(j), i + 1
                break
        if pick is None:  # none accepted: report the fix nearest the prior (it is observable)
            runs[r] = order.size
            inn = np.where(np.isfinite(out.innovation[r, order]), out.innovation[r, order], np.inf)
            pick = int(order[int(np.argmin(inn))])
        used[r], err[r], last = pick, error_filled[r, pick], pick
    return SequentialResult(used, runs, err, tm)
