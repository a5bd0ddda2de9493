"""Feature tables: the features of a flight's frames, stored as CSV beside the performance table.

Why a file: the performance table stores frame *indices*; training needs each frame's features,
and recomputing them means re-opening (or re-rendering) the flight. ``mlauvv features FLIGHT
--out T.features.csv`` computes them once; ``mlauvv train --table T.csv`` then finds
``T.features.csv`` beside the table (or takes ``--features-table`` / ``--flight``).

CSV layout: header ``frame,frame_name,label,<feature names...>``, one row per frame, floats
written with ``repr`` precision (exact round trip). The extractor spec is not stored; the column
names must equal the spec's ``feature_names`` (checked on use). ``frame_name`` and ``label``
identify the frames: a performance table whose names or labels disagree is refused (features of
another flight, or of an older version of a synthetic flight whose frames kept their names).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from mlauvv.errors import DataError, InputError
from mlauvv.framework.core.features import make_features
from mlauvv.framework.core.registry import Registries

ID_COLUMNS = ("frame", "frame_name", "label")
"""Columns of a feature table that identify a frame rather than describe it."""


def default_feature_path(table_path: str | Path) -> Path:
    """``run/perf.csv`` -> ``run/perf.features.csv``."""
    p = Path(table_path)
    return p.with_name(p.stem + ".features.csv")


def compute_feature_table(
    flight: Sequence,
    *,
    spec: str = "stats8",
    frames: Sequence[int] | None = None,
    regs: Registries | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> pd.DataFrame:
    """Features of ``frames`` (frame indices; None: all) of a :class:`Flight`.

    An extractor's :class:`InputError` (e.g. a constant frame for ``moments``) is re-raised
    naming the frame.
    """
    fs = make_features(spec, regs=regs)
    records = list(flight.records)
    pos = {int(r.index): i for i, r in enumerate(records)}
    wanted = sorted(pos) if frames is None else sorted({int(f) for f in frames})
    absent = [f for f in wanted if f not in pos]
    if absent:
        raise DataError(f"flight {getattr(flight, 'name', '')!r} has no frames {absent[:10]}")
    rows, names, labels = [], [], []
    for k, f in enumerate(wanted):
        frame = flight[pos[f]]
        try:
            rows.append(fs.extract(frame.gray))
        except InputError as exc:
            raise InputError(f"frame {f} ({frame.name}): {exc}") from exc
        names.append(frame.name)
        labels.append(records[pos[f]].label or "")
        if progress is not None:
            progress(k + 1, len(wanted))
    X = np.vstack(rows) if rows else np.empty((0, len(fs.feature_names)))
    df = pd.DataFrame(X, columns=fs.feature_names)
    df.insert(0, "label", labels)
    df.insert(0, "frame_name", names)
    df.insert(0, "frame", np.asarray(wanted, dtype=np.int64))
    return df


def write_feature_table(df: pd.DataFrame, path: str | Path) -> Path:
    from mlauvv.framework.core.safeio import atomic_path

    path = Path(path)
    with atomic_path(path) as tmp:  # a failed write leaves what was at ``path``
        df.to_csv(tmp, index=False, float_format="%.17g")
    return path


def read_feature_table(path: str | Path, names: Sequence[str] | None = None) -> pd.DataFrame:
    """Read and check a feature table; ``names`` (e.g. a spec's feature names) must be present."""
    path = Path(path)
    if not path.is_file():
        raise DataError(
            f"feature table {path}: no such file (make one with 'mlauvv features FLIGHT --out {path}')",
            path=path,
        )
    try:
        df = pd.read_csv(path, keep_default_na=False, dtype={"frame_name": str, "label": str})
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise DataError(f"feature table {path}: not a readable CSV: {exc}", path=path) from exc
    if "frame" not in df.columns:
        raise DataError(f"feature table {path}: missing column 'frame'", path=path)
    feat_cols = [c for c in df.columns if c not in ID_COLUMNS]
    if names is not None:
        missing = [n for n in names if n not in feat_cols]
        if missing:
            raise DataError(
                f"feature table {path}: missing feature columns {missing} (made with another "
                "--features spec?)",
                path=path,
            )
        feat_cols = list(names)
    if not feat_cols or len(df) == 0:
        raise DataError(f"feature table {path}: no features or no rows", path=path)
    try:
        df["frame"] = df["frame"].astype(np.int64)
        vals = df[feat_cols].apply(pd.to_numeric, errors="raise").to_numpy(dtype=np.float64)
    except (ValueError, TypeError) as exc:
        raise DataError(
            f"feature table {path}: {_first_bad_cell(df, feat_cols)}", path=path
        ) from exc
    bad = np.flatnonzero(~np.all(np.isfinite(vals), axis=1))
    if bad.size:
        raise DataError(
            f"feature table {path}: frame {int(df['frame'].iloc[bad[0]])} has NaN/inf features",
            path=path,
        )
    if df["frame"].duplicated().any():
        raise DataError(f"feature table {path}: a frame appears twice", path=path)
    df[feat_cols] = vals
    return df


def _first_bad_cell(df: pd.DataFrame, feat_cols: list[str]) -> str:
    """Where the first value that is not a number sits, as ``line N, column 'c': 'v'``."""
    for col in ["frame", *feat_cols]:
        parsed = pd.to_numeric(df[col], errors="coerce")
        bad = np.flatnonzero(parsed.isna().to_numpy() | ~np.isfinite(parsed.to_numpy(float)))
        if col == "frame" and not bad.size:
            frac = parsed.to_numpy(float) % 1 != 0
            bad = np.flatnonzero(frac)
        if bad.size:
            i = int(bad[0])
            return f"line {i + 2}, column {col!r}: {df[col].iloc[i]!r} is not a finite number"
    return "non-numeric values"
