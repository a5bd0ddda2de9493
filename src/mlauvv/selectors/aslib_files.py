"""The files of an ASlib scenario folder, parsed with liac-arff and PyYAML, errors located.

Every refusal is one :class:`~mlauvv.errors.DataError` naming the file, the line and (for a
value) the column, e.g. ``algorithm_runs.arff, line 12, column 4 (runstatus): 'finished' is
not a runstatus``. Line numbers are the file's own (1-based, comments and blank lines counted).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import arff
import yaml  # type: ignore[import-untyped]

from mlauvv.errors import DataError
from mlauvv.framework.core.validate import check_file_size


@dataclass
class ArffTable:
    """One ARFF file: attribute names/types, data rows, and each row's line in the file."""

    path: Path
    names: list[str]
    types: list[Any]
    """``"NUMERIC"``, ``"STRING"``, ... or the list of a nominal attribute's values."""
    rows: list[list[Any]]
    lines: list[int]

    def find(self, name: str) -> int | None:
        """The column of attribute ``name`` (case-insensitive), or None."""
        low = [n.lower() for n in self.names]
        return low.index(name.lower()) if name.lower() in low else None

    def column(self, name: str) -> int:
        """The column of attribute ``name``; a located error when the file lacks it."""
        c = self.find(name)
        if c is None:
            raise DataError(
                f"{self.path.name}: no attribute {name!r} (has {self.names})", path=self.path
            )
        return c

    def where(self, row: int, col: int | None = None) -> str:
        """``file, line L[, column C (name)]`` for data row ``row``."""
        text = f"{self.path.name}, line {self.lines[row]}"
        if col is not None:
            text += f", column {col + 1} ({self.names[col]})"
        return text


def _data_lines(text_lines: list[str]) -> list[int]:
    """1-based line numbers of the data rows, counted the way liac-arff skips lines."""
    out, in_data = [], False
    for k, raw in enumerate(text_lines, start=1):
        row = raw.strip()
        if not in_data:
            in_data = row.upper().startswith("@DATA")
            continue
        if row and not row.startswith("%"):
            out.append(k)
    return out


def _split(line: str) -> list[str]:
    """Values of one data line (ARFF quoting is close enough to CSV's for locating a value)."""
    try:
        return next(csv.reader([line], quotechar="'", skipinitialspace=True, escapechar="\\"))
    except (csv.Error, StopIteration):
        return []


def _locate_bad_value(path: Path, text_lines: list[str], line: int, exc: Exception) -> str:
    """Which column of ``line`` liac-arff refused, and why, as one message."""
    head = arff.load(text_lines[: _data_start(text_lines)] or [""])
    vals = _split(text_lines[line - 1]) if 0 < line <= len(text_lines) else []
    for c, ((name, typ), v) in enumerate(zip(head["attributes"], vals, strict=False)):
        v = v.strip()
        if v == "?":
            continue
        if isinstance(typ, list):
            if v.strip("'\"") not in typ:
                return (
                    f"{path.name}, line {line}, column {c + 1} ({name}): {v!r} is not one of {typ}"
                )
        elif typ.upper() in ("NUMERIC", "REAL", "INTEGER"):
            try:
                float(v)
            except ValueError:
                return f"{path.name}, line {line}, column {c + 1} ({name}): {v!r} is not a number"
    if vals and len(vals) != len(head["attributes"]):
        return (
            f"{path.name}, line {line}: {len(vals)} values for {len(head['attributes'])} attributes"
        )
    return f"{path.name}, line {line}: {exc}"


def _data_start(text_lines: list[str]) -> int:
    for k, raw in enumerate(text_lines):
        if raw.strip().upper().startswith("@DATA"):
            return k + 1
    return len(text_lines)


def _read_text(path: Path) -> str:
    """A scenario file's text, refused before reading when it is missing or over the size limit."""
    if not path.is_file():
        raise DataError(f"{path}: no such file (an ASlib scenario needs it)", path=path)
    check_file_size(path, str(path), error=DataError)
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(f"{path}: cannot read: {exc}", path=path) from exc


def read_arff_table(path: Path) -> ArffTable:
    """Parse ``path`` with liac-arff; a refusal names the file, line and column."""
    text = _read_text(path)
    text_lines = text.replace("\r", "").split("\n")
    try:
        doc = arff.load(text_lines)  # a list, not a str: liac-arff then keeps line numbers
    except arff.ArffException as exc:
        line = getattr(exc, "line", -1)
        if isinstance(exc, arff.BadNominalValue | arff.BadNumericalValue | arff.BadDataFormat):
            try:
                msg = _locate_bad_value(path, text_lines, line, exc)
            except arff.ArffException:
                msg = f"{path.name}, line {line}: {exc}"
        else:
            msg = f"{path.name}, line {line}: {exc}"
        raise DataError(f"{msg} ({path})", path=path) from exc
    names = [str(a[0]) for a in doc["attributes"]]
    types = [a[1] for a in doc["attributes"]]
    lines = _data_lines(text_lines)
    return ArffTable(path, names, types, list(doc["data"]), lines[: len(doc["data"])])


def number(table: ArffTable, row: int, col: int, *, allow_missing: bool = True) -> float:
    """The float at ``(row, col)``; NaN for ``?`` where allowed, else a located error."""
    v = table.rows[row][col]
    if v is None:
        if allow_missing:
            return float("nan")
        raise DataError(f"{table.where(row, col)}: missing value '?' is not allowed here")
    try:
        return float(v)
    except (TypeError, ValueError):
        raise DataError(f"{table.where(row, col)}: {v!r} is not a number") from None


def read_description(path: Path) -> dict[str, Any]:
    """``description.txt`` as a mapping (PyYAML ``safe_load``: plain data, no objects)."""
    text = _read_text(path)
    try:
        doc = yaml.safe_load(text)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark
        where = f", line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise DataError(f"{path.name}{where}: not valid YAML: {exc.problem} ({path})") from exc
    except yaml.YAMLError as exc:
        raise DataError(f"{path}: not valid YAML: {exc}", path=path) from exc
    except RecursionError:
        raise DataError(f"{path}: not valid YAML: nested too deeply", path=path) from None
    if not isinstance(doc, dict):
        raise DataError(f"{path.name}: expected a YAML mapping at the top ({path})", path=path)
    return doc


def key_line(path: Path, key: str) -> int:
    """The line where top-level ``key:`` starts in a YAML file (for messages), or 0."""
    try:
        for k, raw in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
            if raw.startswith(f"{key}:"):
                return k
    except OSError:
        pass
    return 0


def as_list(v: Any) -> list[Any]:
    """ASlib values may be a list or a scalar (``maximize: false`` or ``[false]``)."""
    if v is None:
        return []
    return list(v) if isinstance(v, list | tuple) else [v]


def as_cutoff(v: Any, path: Path, key: str) -> float | None:
    """A cutoff: a number, possibly quoted; ``?``, None, 0 or empty mean "not given"."""
    v = as_list(v)[0] if isinstance(v, list) else v
    if v is None or (isinstance(v, str) and v.strip() in ("", "?", "None", "null")):
        return None
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise DataError(
            f"{path.name}, line {key_line(path, key)}: {key} {v!r} is not a number ({path})",
            path=path,
        ) from None
    return f if f > 0 else None


def as_bool(v: Any, path: Path, key: str) -> bool:
    v = as_list(v)
    v = v[0] if v else False
    if isinstance(v, bool):
        return v
    if isinstance(v, str) and v.strip().lower() in ("true", "false", "yes", "no"):
        return v.strip().lower() in ("true", "yes")
    raise DataError(
        f"{path.name}, line {key_line(path, key)}: {key} {v!r} is not true/false ({path})",
        path=path,
    )
