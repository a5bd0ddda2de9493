"""Rice's performance space: the ``PerformanceTable`` of every pipeline on every frame.

One row per (frame, pipeline), columns :data:`COLUMNS`:

========== ======= ===========================================================
column     type    meaning
========== ======= ===========================================================
frame      int     the frame's index in its flight
frame_name str     the frame's name (file stem)
pipeline   str     the pipeline spec, e.g. ``average+mlp+ncc``
label      str     the frame's land-cover label, ``""`` if none
error_m    float   distance of the fix from ground truth (m); NaN if invalid
runtime_ms float   per-frame cost of the pipeline (ms, wall clock)
confidence float   the matcher's confidence (peak-to-sidelobe ratio); NaN if none
valid      bool    whether the pipeline produced a fix
reason     str     why not, when invalid
cpu_ms     float   the same span's CPU time of the process (ms); NaN if not measured
innovation float   distance of the fix from the prior it searched around (m), what a
                   navigator's gate sees; NaN if invalid, without a prior, or not measured
========== ======= ===========================================================

The last two columns (:data:`OPTIONAL_COLUMNS`) came later: a file or rows without them read
as NaN. Wall time moves with the machine's load (other processes on the cores), CPU time much
less, so time-weighted criteria can be made reproducible by weighting ``cpu_ms``
(:meth:`mlauvv.selectors.targets.SelectionData.from_table`, ``time_column``).

Saved as CSV (UTF-8, header row with these names, any column order on read; NaN written as
``nan``; bools as ``true``/``false``; floats with enough digits to round-trip exactly).
``evaluate_flight`` (in :mod:`mlauvv.framework.evaluation.evaluate`) fills the table.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mlauvv.errors import DataError
from mlauvv.framework.core.validate import check_file_size

REQUIRED_COLUMNS: tuple[str, ...] = (
    "frame",
    "frame_name",
    "pipeline",
    "label",
    "error_m",
    "runtime_ms",
    "confidence",
    "valid",
    "reason",
)
OPTIONAL_COLUMNS: tuple[str, ...] = ("cpu_ms", "innovation_m")
"""Columns a table may lack (older files): read as NaN."""
COLUMNS: tuple[str, ...] = REQUIRED_COLUMNS + OPTIONAL_COLUMNS
_INT, _STR, _FLOAT, _BOOL = "int", "str", "float", "bool"
_KINDS = {
    "frame": _INT,
    "frame_name": _STR,
    "pipeline": _STR,
    "label": _STR,
    "error_m": _FLOAT,
    "runtime_ms": _FLOAT,
    "confidence": _FLOAT,
    "valid": _BOOL,
    "reason": _STR,
    "cpu_ms": _FLOAT,
    "innovation_m": _FLOAT,
}
_TRUE, _FALSE = {"true", "1", "yes"}, {"false", "0", "no"}


def _parse(kind: str, text: str, where: str) -> Any:
    t = text.strip()
    if kind == _STR:
        return text
    if kind == _INT:
        try:
            v = int(t)
        except ValueError:
            raise DataError(f"{where}: expected an integer, got {text!r}") from None
        if v < 0:
            raise DataError(f"{where}: frame index must be >= 0, got {v}")
        return v
    if kind == _FLOAT:
        if t == "" or t.lower() == "nan":
            return math.nan
        try:
            return float(t)
        except ValueError:
            raise DataError(f"{where}: expected a number, got {text!r}") from None
    low = t.lower()
    if low in _TRUE:
        return True
    if low in _FALSE:
        return False
    raise DataError(f"{where}: expected true/false, got {text!r}")


def _fmt(kind: str, v: Any) -> str:
    if kind == _FLOAT:
        return "nan" if math.isnan(v) else repr(float(v))
    if kind == _BOOL:
        return "true" if v else "false"
    return str(v)


def _plain(v: Any) -> Any:
    return v.item() if isinstance(v, np.generic) else v


@dataclass(frozen=True, eq=False)
class PerformanceTable:
    """Columnar table, one numpy array per column of :data:`COLUMNS` (all the same length)."""

    columns: Mapping[str, np.ndarray]

    def __post_init__(self) -> None:
        cols = dict(self.columns)
        n_rows = len(next(iter(cols.values()))) if cols else 0
        for c in OPTIONAL_COLUMNS:
            cols.setdefault(c, np.full(n_rows, np.nan))
        if set(cols) != set(COLUMNS):
            raise DataError(
                f"performance table: columns must be {list(COLUMNS)}, got {sorted(cols)}"
            )
        dtypes = {_INT: np.int64, _FLOAT: np.float64, _BOOL: bool, _STR: object}
        fixed = {c: np.asarray(cols[c], dtype=dtypes[_KINDS[c]]).reshape(-1) for c in COLUMNS}
        n = {len(v) for v in fixed.values()}
        if len(n) != 1:
            raise DataError("performance table: columns differ in length")
        object.__setattr__(self, "columns", fixed)
        self._check()

    def _check(self, where: str = "performance table") -> None:
        c = self.columns
        seen: dict[tuple[int, str], int] = {}
        for i in range(len(self)):
            row = f"{where}, row {i + 1}"
            key = (int(c["frame"][i]), str(c["pipeline"][i]))
            if key in seen:
                raise DataError(
                    f"{row}: frame {key[0]} with pipeline {key[1]!r} repeats row {seen[key] + 1}"
                )
            seen[key] = i
            err = c["error_m"][i]
            if c["valid"][i]:
                if not (math.isfinite(err) and err >= 0):
                    raise DataError(f"{row}: a valid row needs a finite error_m >= 0, got {err}")
            elif not str(c["reason"][i]).strip():
                raise DataError(f"{row}: an invalid row needs a reason")
            for col in ("runtime_ms", "cpu_ms", "innovation_m"):
                v = c[col][i]
                if not math.isnan(v) and v < 0:
                    raise DataError(f"{row}: {col} must be >= 0, got {v}")

    # -- construction -------------------------------------------------------------------------
    @classmethod
    def from_rows(cls, rows: Iterable[Mapping[str, Any]]) -> PerformanceTable:
        """A table from dict rows holding every column of :data:`REQUIRED_COLUMNS` (an absent
        optional column is NaN)."""
        rows = list(rows)
        for i, r in enumerate(rows):
            missing = [k for k in REQUIRED_COLUMNS if k not in r]
            if missing:
                raise DataError(f"performance table, row {i + 1}: missing columns {missing}")
        return cls({c: [r.get(c, math.nan) for r in rows] for c in COLUMNS})

    @classmethod
    def empty(cls) -> PerformanceTable:
        return cls.from_rows([])

    @classmethod
    def concat(cls, tables: Sequence[PerformanceTable]) -> PerformanceTable:
        return cls({c: np.concatenate([t.columns[c] for t in tables]) for c in COLUMNS})

    # -- access -------------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.columns["frame"])

    def __getitem__(self, column: str) -> np.ndarray:
        try:
            return self.columns[column]
        except KeyError:
            raise KeyError(f"no column {column!r}; columns: {list(COLUMNS)}") from None

    def rows(self) -> Iterator[dict[str, Any]]:
        """Each row as a dict of plain Python values."""
        for i in range(len(self)):
            yield {c: _plain(self.columns[c][i]) for c in COLUMNS}

    def pipelines(self) -> list[str]:
        """Pipeline specs in order of first appearance."""
        return list(dict.fromkeys(self.columns["pipeline"].tolist()))

    def frames(self) -> np.ndarray:
        """Frame indices in order of first appearance."""
        return np.array(list(dict.fromkeys(self.columns["frame"].tolist())), dtype=np.int64)

    def sorted(self) -> PerformanceTable:
        """Rows ordered by frame, then by pipeline in order of first appearance."""
        order_p = {p: i for i, p in enumerate(self.pipelines())}
        keys = np.array([order_p[p] for p in self.columns["pipeline"]], dtype=np.int64)
        idx = np.lexsort((keys, self.columns["frame"]))
        return PerformanceTable({c: v[idx] for c, v in self.columns.items()})

    def matrix(self, column: str = "error_m") -> tuple[np.ndarray, list[str], np.ndarray]:
        """``(frames (F,), pipelines [P], values (F, P))`` of one numeric column (NaN if absent)."""
        frames, pipes = self.frames(), self.pipelines()
        fi = {int(f): i for i, f in enumerate(frames)}
        pi = {p: j for j, p in enumerate(pipes)}
        out = np.full((len(frames), len(pipes)), np.nan)
        vals = self.columns[column].astype(float)
        for f, p, v in zip(self.columns["frame"], self.columns["pipeline"], vals, strict=True):
            out[fi[int(f)], pi[p]] = v
        return frames, pipes, out

    def equals(
        self, other: PerformanceTable, *, ignore: Iterable[str] = ("runtime_ms", "cpu_ms")
    ) -> bool:
        """Same rows in the same order, NaN equal to NaN, ignoring the ``ignore`` columns."""
        if len(self) != len(other):
            return False
        skip = set(ignore)
        for c in COLUMNS:
            if c in skip:
                continue
            a, b = self.columns[c], other.columns[c]
            if _KINDS[c] == _FLOAT:
                if not np.array_equal(a, b, equal_nan=True):
                    return False
            elif not np.array_equal(a, b):
                return False
        return True

    # -- files --------------------------------------------------------------------------------
    def save_csv(self, path: str | Path) -> Path:
        """Write the table as CSV (see the module docstring); returns the path."""
        from mlauvv.framework.core.safeio import atomic_path

        path = Path(path)
        # Through a temporary file beside ``path``: a failure leaves what was there.
        with atomic_path(path) as tmp, tmp.open("w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(COLUMNS)
            for i in range(len(self)):
                w.writerow([_fmt(_KINDS[c], self.columns[c][i]) for c in COLUMNS])
        return path

    @classmethod
    def load_csv(cls, path: str | Path) -> PerformanceTable:
        """Read a table written by :meth:`save_csv`; :class:`DataError` names file and row."""
        path = Path(path)
        if not path.is_file():
            raise DataError(f"performance table {path}: no such file", path=path)
        check_file_size(path, f"performance table {path}", error=DataError)
        try:
            with path.open(newline="", encoding="utf-8") as fh:
                reader = csv.reader(fh)
                header = next(reader, None)
                if header is None:
                    raise DataError(f"performance table {path}: empty file", path=path)
                header = [h.strip() for h in header]
                missing = [c for c in REQUIRED_COLUMNS if c not in header]
                extra = [h for h in header if h not in COLUMNS]
                if missing or extra or len(set(header)) != len(header):
                    raise DataError(
                        f"performance table {path}: header must name the columns "
                        f"{list(REQUIRED_COLUMNS)} (and optionally {list(OPTIONAL_COLUMNS)}) "
                        f"once each; missing {missing}, unknown {extra}",
                        path=path,
                    )
                cols: dict[str, list[Any]] = {c: [] for c in header}
                for line_no, row in enumerate(reader, start=2):
                    if not row:
                        continue
                    if len(row) != len(header):
                        raise DataError(
                            f"performance table {path}, line {line_no}: {len(row)} fields, "
                            f"expected {len(header)}",
                            path=path,
                        )
                    for name, text in zip(header, row, strict=True):
                        where = f"performance table {path}, line {line_no}, column {name!r}"
                        cols[name].append(_parse(_KINDS[name], text, where))
        except UnicodeDecodeError as exc:
            raise DataError(
                f"performance table {path}: not UTF-8 text ({exc})", path=path
            ) from None
        except csv.Error as exc:
            raise DataError(f"performance table {path}: malformed CSV ({exc})", path=path) from None
        # The row checks run in __init__; name the file (data row N is on line N + 1).
        try:
            return cls(cols)
        except DataError as exc:
            raise DataError(f"{path}: {exc}", path=path) from None


@dataclass(frozen=True)
class ClassSummary:
    """Table 1 of the MLAUVV paper: per pipeline, accumulated error per land-cover class.

    ``accumulated[p][c]`` sums ``error_m`` over the *valid* fixes of class ``c``; ``invalid[p][c]``
    counts the frames where pipeline ``p`` gave no fix (they are not in the sum). ``mean_error``
    and ``mean_runtime_ms`` are over all classes (mean error over valid fixes only).
    """

    pipelines: list[str]
    classes: list[str]
    accumulated: dict[str, dict[str, float]]
    invalid: dict[str, dict[str, int]]
    frames_per_class: dict[str, int]
    mean_error: dict[str, float]
    median_error: dict[str, float]
    mean_runtime_ms: dict[str, float]
    n_invalid: dict[str, int]

    def best_per_class(self) -> dict[str, str]:
        """The pipeline of least accumulated error per class, among those with fewest invalid."""
        out = {}
        for c in self.classes:
            out[c] = min(self.pipelines, key=lambda p: (self.invalid[p][c], self.accumulated[p][c]))
        return out


def class_summary(table: PerformanceTable, classes: Sequence[str] | None = None) -> ClassSummary:
    """Summarise ``table`` per pipeline and land-cover class (unlabelled rows: class ``""``)."""
    from mlauvv.framework.core.types import LAND_COVER_CLASSES

    labels = table["label"].astype(str)
    present = list(dict.fromkeys(labels.tolist()))
    if classes is None:
        classes = [c for c in LAND_COVER_CLASSES if c in present]
        classes += sorted(c for c in present if c not in classes)
    pipes = table.pipelines()
    err, valid, pipe = table["error_m"], table["valid"], table["pipeline"]
    rt = table["runtime_ms"]
    acc: dict[str, dict[str, float]] = {}
    inv: dict[str, dict[str, int]] = {}
    mean_e, med_e, mean_t, n_inv = {}, {}, {}, {}
    for p in pipes:
        sel = pipe == p
        acc[p], inv[p] = {}, {}
        for c in classes:
            m = sel & (labels == c)
            acc[p][c] = float(err[m & valid].sum())
            inv[p][c] = int((m & ~valid).sum())
        ok = err[sel & valid]
        mean_e[p] = float(ok.mean()) if ok.size else math.nan
        med_e[p] = float(np.median(ok)) if ok.size else math.nan
        times = rt[sel][np.isfinite(rt[sel])]
        mean_t[p] = float(times.mean()) if times.size else math.nan
        n_inv[p] = int((sel & ~valid).sum())
    frames = table["frame"]
    per_class = {c: len(set(frames[labels == c].tolist())) for c in classes}
    return ClassSummary(pipes, list(classes), acc, inv, per_class, mean_e, med_e, mean_t, n_inv)
