"""From a performance table to what a selector learns: cost matrix, targets and splits.

A :class:`SelectionData` holds, for ``n`` frames and ``k`` candidate pipelines (sorted by name):
``error`` ``(n, k)`` float64 (NaN where the fix was invalid), ``runtime`` ``(n, k)`` ms, ``valid``
``(n, k)`` bool, ``cost`` ``(n, k)`` float64 -- the criteria-weighted score that selectors
minimise, always finite -- and optionally the features ``X`` ``(n, d)`` float64.

Criteria (Rice's criteria space) weight the performance columns:
``cost = w_error * error_m + w_time * runtime_ms``, parsed from ``"error=1,time_ms=0.05"``.
An invalid fix has no error in metres; it is charged ``invalid_error_m``, by default the worst
finite error anywhere in the table ("as bad as the worst fix seen"), so that a pipeline that
often fails cannot look good by failing.

Targets: *per class* (the paper): each land-cover class is assigned the pipeline with the least
accumulated cost over the class's frames, and each frame is labelled with its class's pipeline;
*per frame*: each frame's own cheapest pipeline. Ties go to the first name in sorted order.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd

from mlauvv.errors import ConfigError, DataError, InputError
from mlauvv.framework.evaluation.performance import REQUIRED_COLUMNS

# Criteria moved to criteria.py; re-exported here, where callers import it from.
from mlauvv.selectors.criteria import CRITERIA_COLUMNS as CRITERIA_COLUMNS
from mlauvv.selectors.criteria import Criteria as Criteria

# The PerformanceTable column contract (one row per frame x pipeline), defined once.
TABLE_COLUMNS = REQUIRED_COLUMNS


def table_frame(table: object) -> pd.DataFrame:
    """The rows of a performance table as a DataFrame with the contract's columns, checked.

    Accepts a DataFrame, a CSV path, or an object with ``to_dataframe()`` / ``.df``.
    """
    if isinstance(table, str | Path):
        from mlauvv.framework.evaluation.performance import PerformanceTable

        # The table's own reader: its format (nan, true/false, row checks) stays defined in
        # one place, and its errors name the file and line.
        pt = PerformanceTable.load_csv(table)
        df, where = pd.DataFrame({c: pt.columns[c] for c in pt.columns}), str(table)
    elif isinstance(table, pd.DataFrame):
        df, where = table, "performance table"
    elif isinstance(getattr(table, "columns", None), Mapping):
        # framework.performance.PerformanceTable: a mapping of column -> numpy array.
        df, where = pd.DataFrame({c: table.columns[c] for c in table.columns}), "performance table"
    elif callable(getattr(table, "to_dataframe", None)):
        df, where = table.to_dataframe(), "performance table"
    elif isinstance(getattr(table, "df", None), pd.DataFrame):
        df, where = table.df, "performance table"
    else:
        raise InputError(
            f"expected a performance table (DataFrame or CSV path), got {type(table).__name__}"
        )
    missing = [c for c in TABLE_COLUMNS if c not in df.columns]
    if missing:
        raise DataError(f"{where}: missing columns {missing}; expected {list(TABLE_COLUMNS)}")
    if len(df) == 0:
        raise DataError(f"{where}: the table is empty (no frame x pipeline rows)")
    df = df.copy()
    df["label"] = df["label"].fillna("").astype(str)
    df["frame_name"] = df["frame_name"].fillna("").astype(str)
    df["pipeline"] = df["pipeline"].astype(str)
    try:
        df["frame"] = df["frame"].astype(np.int64)
        for c in ("error_m", "runtime_ms", "confidence"):
            df[c] = pd.to_numeric(df[c], errors="raise").astype(np.float64)
    except (ValueError, TypeError) as exc:
        raise DataError(f"{where}: non-numeric frame/error_m/runtime_ms/confidence: {exc}") from exc
    if df["valid"].dtype != bool:
        df["valid"] = (
            df["valid"]
            .astype(str)
            .str.strip()
            .str.lower()
            .map({"true": True, "false": False, "1": True, "0": False})
        )
        if df["valid"].isna().any():
            raise DataError(f"{where}: column 'valid' must hold true/false")
    dup = df.duplicated(["frame", "pipeline"])
    if dup.any():
        r = df[dup].iloc[0]
        raise DataError(f"{where}: frame {r.frame} has pipeline {r.pipeline!r} twice")
    return df


@dataclass(frozen=True)
class SelectionData:
    """Frames x candidate pipelines, aligned arrays (see module docstring for shapes)."""

    frames: np.ndarray
    frame_names: np.ndarray
    labels: np.ndarray
    pipelines: tuple[str, ...]
    error: np.ndarray
    runtime: np.ndarray
    valid: np.ndarray
    cost: np.ndarray
    error_filled: np.ndarray
    criteria: Criteria = field(default_factory=Criteria)
    X: np.ndarray | None = None
    feature_names: tuple[str, ...] = ()

    def __len__(self) -> int:
        return int(self.frames.shape[0])

    def subset(self, idx: np.ndarray | Sequence[int]) -> SelectionData:
        idx = np.asarray(idx, dtype=np.int64)
        return replace(
            self,
            frames=self.frames[idx],
            frame_names=self.frame_names[idx],
            labels=self.labels[idx],
            error=self.error[idx],
            runtime=self.runtime[idx],
            valid=self.valid[idx],
            cost=self.cost[idx],
            error_filled=self.error_filled[idx],
            X=None if self.X is None else self.X[idx],
        )

    def with_features(
        self, features: pd.DataFrame, *, names: Sequence[str] | None = None
    ) -> SelectionData:
        """Attach features from a DataFrame with a ``frame`` column plus one column per feature.

        Every frame of this data must have a row; ``frame_name`` and ``label`` columns, when
        present, must agree with the table's (features of another flight are refused).
        """
        if "frame" not in features.columns:
            raise DataError("feature table: missing column 'frame'")
        names = (
            list(names)
            if names is not None
            else [c for c in features.columns if c not in ("frame", "frame_name", "label")]
        )
        missing = [c for c in names if c not in features.columns]
        if missing:
            raise DataError(f"feature table: missing feature columns {missing}")
        by_frame = features.set_index("frame")
        absent = [int(f) for f in self.frames if f not in by_frame.index]
        if absent:
            raise DataError(
                f"feature table: no features for frames {absent[:10]} of the performance table"
            )
        rows = by_frame.loc[self.frames]
        if "frame_name" in rows.columns:
            fn = rows["frame_name"].fillna("").astype(str).to_numpy()
            bad = np.flatnonzero((fn != self.frame_names) & (fn != "") & (self.frame_names != ""))
            if bad.size:
                i = int(bad[0])
                raise DataError(
                    f"feature table: frame {int(self.frames[i])} is {str(fn[i])!r} there but "
                    f"{str(self.frame_names[i])!r} in the performance table (features of another flight?)"
                )
        if "label" in rows.columns:
            lab = rows["label"].fillna("").astype(str).to_numpy()
            bad = np.flatnonzero((lab != self.labels) & (lab != "") & (self.labels != ""))
            if bad.size:
                i = int(bad[0])
                raise DataError(
                    f"feature table: {bad.size} frame(s) disagree on the label, e.g. frame "
                    f"{int(self.frames[i])} is {str(lab[i])!r} there but {str(self.labels[i])!r} in the "
                    "performance table (features of another flight, or of another version of "
                    "it? make both tables again)"
                )
        X = rows[names].to_numpy(dtype=np.float64)
        return replace(self, X=X, feature_names=tuple(names))

    @classmethod
    def from_table(
        cls,
        table: object,
        criteria: Criteria | None = None,
        *,
        drop_incomplete: bool = False,
        time_column: str = "runtime_ms",
    ) -> SelectionData:
        """Build from a performance table (see :func:`table_frame`).

        A frame that lacks a row for some pipeline is an error naming the frame and pipeline,
        unless ``drop_incomplete`` drops such frames (at least one complete frame must remain).
        ``time_column`` is the column that the criteria's time weight charges: ``runtime_ms``
        (wall clock) or ``cpu_ms`` (CPU time, steadier under machine load).
        """
        criteria = criteria or Criteria()
        criteria.check()
        if time_column not in ("runtime_ms", "cpu_ms"):
            raise ConfigError(f"time column must be 'runtime_ms' or 'cpu_ms', got {time_column!r}")
        df = table_frame(table)
        if time_column not in df.columns:
            raise DataError(
                f"performance table: no column {time_column!r} (made before it was recorded? "
                "evaluate the flight again)"
            )
        pipelines = tuple(sorted(df["pipeline"].unique()))
        frames = np.array(sorted(df["frame"].unique()), dtype=np.int64)
        counts = df.groupby("frame")["pipeline"].nunique()
        incomplete = counts[counts < len(pipelines)].index.to_numpy()
        if incomplete.size:
            f0 = int(incomplete[0])
            have = set(df.loc[df["frame"] == f0, "pipeline"])
            lacking = [p for p in pipelines if p not in have]
            if not drop_incomplete:
                raise DataError(
                    f"performance table: {incomplete.size} frame(s) lack some pipeline, e.g. frame "
                    f"{f0} has no row for {lacking}; re-run evaluate or drop them (drop_incomplete)"
                )
            frames = np.setdiff1d(frames, incomplete)
            if frames.size == 0:
                raise DataError("performance table: no frame has a row for every pipeline")
            df = df[df["frame"].isin(frames)]
        df = df.sort_values(["frame", "pipeline"])
        n, k = frames.size, len(pipelines)

        def grid(col: str) -> np.ndarray:
            return df[col].to_numpy().reshape(n, k)

        error = grid("error_m").astype(np.float64)
        valid = grid("valid").astype(bool) & np.isfinite(error)
        runtime = pd.to_numeric(df[time_column]).to_numpy(np.float64).reshape(n, k)
        first = df.groupby("frame", sort=True).first()
        blank = np.zeros((n, k))
        return cls(
            frames=frames,
            frame_names=first["frame_name"].to_numpy(dtype=str),
            labels=first["label"].to_numpy(dtype=str),
            pipelines=pipelines,
            error=np.where(valid, error, np.nan),
            runtime=runtime,
            valid=valid,
            cost=blank,
            error_filled=blank,
        ).recost(criteria)

    def recost(self, criteria: Criteria) -> SelectionData:
        """The same frames under other criteria (cost and penalty recomputed)."""
        criteria.check()
        if criteria.time_ms > 0 and not np.all(np.isfinite(self.runtime)):
            r = np.argwhere(~np.isfinite(self.runtime))[0]
            raise DataError(
                f"performance table: frame {self.frames[r[0]]}, {self.pipelines[r[1]]}: "
                "runtime_ms is not finite but the criteria weight time"
            )
        penalty = criteria.invalid_error_m
        if penalty is None:
            finite = self.error[self.valid]
            if finite.size == 0:
                raise DataError("performance table: no valid fix at all, cannot rank pipelines")
            penalty = float(finite.max())
        error_filled = np.where(self.valid, self.error, penalty)
        # Unweighted runtime may be NaN (not measured); it must not turn the cost into NaN.
        runtime = np.nan_to_num(self.runtime, nan=0.0)
        cost = criteria.error * error_filled + criteria.time_ms * runtime
        return replace(
            self,
            cost=cost,
            error_filled=error_filled,
            criteria=replace(criteria, invalid_error_m=penalty),
        )


def per_frame_targets(data: SelectionData) -> np.ndarray:
    """Each frame's cheapest pipeline, ``(n,)`` str."""
    if len(data) == 0:
        raise DataError("per-frame targets: no frames")
    return np.asarray(data.pipelines)[np.argmin(data.cost, axis=1)]


def class_best(data: SelectionData, classes: Sequence[str] | None = None) -> dict[str, str]:
    """``label -> pipeline`` with the least accumulated cost over the label's frames (Table 1).

    ``classes`` (e.g. ``LAND_COVER_CLASSES``) must each have at least one frame; frames without
    a label are refused, since per-class targets need every frame labelled.
    """
    if len(data) == 0:
        raise DataError("per-class targets: no frames")
    unlabelled = np.flatnonzero(data.labels == "")
    if unlabelled.size:
        f = data.frames[unlabelled[0]]
        raise DataError(
            f"per-class targets: {unlabelled.size} frame(s) have no land-cover label (e.g. frame "
            f"{f}); label them or use per-frame targets (--target frame)"
        )
    present = sorted(set(data.labels.tolist()))
    wanted = list(classes) if classes is not None else present
    empty = [c for c in wanted if c not in present]
    if empty:
        raise DataError(
            f"per-class targets: class(es) {empty} have no frames (present: {present}); cannot "
            "pick a pipeline for a class never seen"
        )
    out = {}
    for c in wanted:
        acc = data.cost[data.labels == c].sum(axis=0)
        out[c] = data.pipelines[int(np.argmin(acc))]
    return out


def per_class_targets(
    data: SelectionData, class_map: Mapping[str, str] | None = None
) -> np.ndarray:
    """Each frame labelled with its class's pipeline, ``(n,)`` str (``class_map`` or computed)."""
    class_map = dict(class_map) if class_map is not None else class_best(data)
    unknown = sorted(set(data.labels.tolist()) - set(class_map))
    if unknown:
        raise DataError(f"per-class targets: class(es) {unknown} have no assigned pipeline")
    return np.array([class_map[c] for c in data.labels], dtype=str)


TARGETS = ("class", "frame")


def make_targets(
    data: SelectionData, target: str, class_map: Mapping[str, str] | None = None
) -> tuple[np.ndarray, dict[str, str] | None]:
    """``(y, class_map)`` for ``target`` in :data:`TARGETS` (class_map None for per-frame)."""
    if target == "class":
        cm = dict(class_map) if class_map is not None else class_best(data)
        return per_class_targets(data, cm), cm
    if target == "frame":
        return per_frame_targets(data), None
    raise ConfigError(f"unknown target {target!r}; valid: {list(TARGETS)}")


def split_frames(
    labels: np.ndarray, *, train: float, val: float = 0.3, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """The paper's protocol: ``val`` of the frames held out, ``train`` of them taken for training.

    Stratified by label (frames without a label form their own stratum). Returns sorted index
    arrays ``(train_idx, val_idx)``; they never overlap. A stratum of one frame goes to training.
    """
    if not 0 < val < 1 or not 0 < train < 1 + 1e-9 or train + val > 1 + 1e-9:
        raise ConfigError(
            f"split: need 0 < val < 1, 0 < train and train + val <= 1, got train={train}, val={val}"
        )
    labels = np.asarray(labels)
    if labels.size < 2:
        raise DataError(f"split: need at least 2 frames, got {labels.size}")
    tr, va = [], []
    for lab in sorted(set(labels.tolist())):
        idx = rng.permutation(np.flatnonzero(labels == lab))
        m = idx.size
        n_val = min(m - 1, round(val * m)) if m > 1 else 0
        n_tr = max(1, min(m - n_val, round(train * m)))
        va.append(idx[:n_val])
        tr.append(idx[n_val : n_val + n_tr])
    tr_idx, va_idx = np.sort(np.concatenate(tr)), np.sort(np.concatenate(va))
    if va_idx.size == 0:
        raise DataError("split: no frame left for validation (too few frames per class)")
    return tr_idx, va_idx
