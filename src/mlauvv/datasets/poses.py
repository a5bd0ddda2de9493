"""The poses CSV of a flight folder: one row per frame, validated with row/column in every error.

Columns (header required, order free, extra columns ignored):

* ``file`` (frame file name, matched against the manifest's frames) **or** ``index`` (0-based
  position in the sorted frame list);
* ``time`` (strictly increasing in frame order: seconds, or ms/us/ns since 1970 told apart by
  magnitude, or ISO 8601 dates; see :mod:`mlauvv.framework.core.times`), ``easting``,
  ``northing`` (map metres;
  both empty = position unknown), ``altitude`` (m above ground, > 0);
* optional ``heading`` (degrees clockwise from north; empty = unknown), ``label`` (land-cover
  class; empty = none) and ``name`` (a frame identifier; default: the file's stem).

Row numbers in messages are line numbers of the file (the header is line 1).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from mlauvv.errors import DataError
from mlauvv.framework.core.times import parse_time_column
from mlauvv.framework.core.validate import PLAUSIBLE

REQUIRED = ("time", "easting", "northing", "altitude")
OPTIONAL = ("heading", "label", "name")
COLUMNS = ("file", "index", *REQUIRED, *OPTIONAL)


@dataclass(frozen=True)
class PoseRow:
    """One validated row of a poses CSV."""

    line: int
    """Line number in the CSV (header = 1)."""
    file: str | None
    index: int | None
    time: float
    position: tuple[float, float] | None
    altitude: float
    heading: float | None
    label: str | None
    name: str | None


def _number(text: str, where: str, *, path: Path) -> float:
    try:
        value = float(text)
    except ValueError:
        raise DataError(f"{where}: not a number: {text!r}", path=path) from None
    if not math.isfinite(value):
        raise DataError(f"{where}: {text!r} is not a finite number", path=path)
    return value


def read_poses_csv(path: str | Path) -> list[PoseRow]:
    """Read and validate a poses CSV (see the module docstring for its columns)."""
    p = Path(path)
    if not p.is_file():
        raise DataError(f"poses CSV not found: {p}", path=p)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(f"cannot read poses CSV {p}: {exc}", path=p) from exc
    reader = csv.DictReader(text.splitlines())
    header = [h.strip() for h in (reader.fieldnames or [])]
    if not header:
        raise DataError(f"poses CSV {p} is empty (no header line)", path=p)
    reader.fieldnames = header
    missing = [c for c in REQUIRED if c not in header]
    if "file" not in header and "index" not in header:
        missing.insert(0, "file or index")
    if missing:
        raise DataError(
            f"poses CSV {p}: missing column(s) {', '.join(missing)} (header: {', '.join(header)})",
            path=p,
        )
    rows: list[PoseRow] = []
    times: list[str] = []
    for line, raw in enumerate(reader, start=2):
        rows.append(_row(raw, line, p))
        times.append(str(raw.get("time") or "").strip())
    if not rows:
        raise DataError(f"poses CSV {p} has a header but no rows", path=p)
    try:
        secs, _rule = parse_time_column(
            times, where=f"poses CSV {p.name}, column 'time'", rows=[f"line {r.line}" for r in rows]
        )
    except DataError as exc:
        raise DataError(str(exc), path=p) from None
    return [replace(r, time=t) for r, t in zip(rows, secs, strict=True)]


def _row(raw: dict, line: int, p: Path) -> PoseRow:
    def cell(col: str) -> str:
        v = raw.get(col)
        return "" if v is None else str(v).strip()

    def where(col: str) -> str:
        return f"poses CSV {p.name} line {line}, column {col!r}"

    file = cell("file") or None
    index = None
    if "file" in raw and file is None:
        raise DataError(f"{where('file')}: empty file name", path=p)
    if file is None:
        idx = _number(cell("index"), where("index"), path=p)
        if idx != int(idx) or idx < 0:
            raise DataError(f"{where('index')}: not a non-negative integer: {idx!r}", path=p)
        index = int(idx)
    for col in REQUIRED:
        if col in ("easting", "northing"):
            continue
        if not cell(col):
            raise DataError(f"{where(col)}: empty value", path=p)
    time = 0.0  # the column is converted as a whole (one unit), in read_poses_csv
    e_txt, n_txt = cell("easting"), cell("northing")
    position = None
    if e_txt or n_txt:
        if not (e_txt and n_txt):
            col = "northing" if e_txt else "easting"
            raise DataError(f"{where(col)}: empty while the other coordinate is set", path=p)
        position = (
            _number(e_txt, where("easting"), path=p),
            _number(n_txt, where("northing"), path=p),
        )
    altitude = _number(cell("altitude"), where("altitude"), path=p)
    if altitude <= 0:
        raise DataError(f"{where('altitude')}: altitude above ground must be > 0", path=p)
    top = PLAUSIBLE["altitude_m"][1]
    if altitude > top:
        raise DataError(
            f"{where('altitude')}: {altitude:g} m above ground is not plausible (at most "
            f"{top:g} m; is it in mm or feet?)",
            path=p,
        )
    heading = None
    if cell("heading"):
        # An empty cell is an unknown heading; say so, since NaN is how many tools write one.
        try:
            heading = _number(cell("heading"), where("heading"), path=p)
        except DataError as exc:
            raise DataError(
                f"{exc} (leave the cell empty where the heading is unknown)", path=p
            ) from None
    return PoseRow(
        line=line,
        file=file,
        index=index,
        time=time,
        position=position,
        altitude=altitude,
        heading=heading,
        label=cell("label") or None,
        name=cell("name") or None,
    )


def check_monotonic(rows: Sequence[PoseRow], names: Sequence[str], *, path: Path) -> None:
    """Raise naming the first rows (in frame order) whose timestamps do not increase."""
    bad = [
        (a, b, na, nb)
        for a, b, na, nb in zip(rows, rows[1:], names, names[1:], strict=False)
        if not b.time > a.time
    ]
    if bad:
        shown = "; ".join(
            f"line {a.line} ({na}) t={a.time!r} then line {b.line} ({nb}) t={b.time!r}"
            for a, b, na, nb in bad[:3]
        )
        more = f" and {len(bad) - 3} more" if len(bad) > 3 else ""
        raise DataError(
            f"poses CSV {path.name}: timestamps must increase in frame order: {shown}{more}",
            path=path,
        )


def write_poses_csv(path: Path, rows: Sequence[dict]) -> None:
    """Write rows (dicts with keys among :data:`COLUMNS`, None = empty) with a header."""
    present = [c for c in COLUMNS if c in REQUIRED or any(r.get(c) is not None for r in rows)]
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(present)
        for r in rows:
            w.writerow(["" if r.get(c) is None else _fmt(r[c]) for c in present])


def _fmt(v: object) -> str:
    if isinstance(v, float):
        return repr(v)
    return str(v)
