"""Timestamps in any common unit, converted to seconds by one stated rule (or refused).

Numbers: a column of times is in one unit, chosen from its largest magnitude so that any date
from 1973 to 5138 since the Unix epoch, and any time relative to a start, reads right:

======================  ================  =====================================
largest ``|t|``         unit              e.g.
======================  ================  =====================================
below 1e11              seconds           ``12.5`` (relative), ``1718000000.2``
1e11 up to 1e14         milliseconds      ``1718000000200``
1e14 up to 1e17         microseconds      ``1718000000200000``
1e17 up to 1.8e19       nanoseconds       ``1718000000200000000``
above                   refused           (no unit makes it a plausible time)
======================  ================  =====================================

Text: ISO 8601 (``2024-06-10T09:30:00.5``, with ``Z`` or ``+02:00``, or none). Times with a zone
are converted to UTC; times without one are taken as they are (a camera's clock); a column that
mixes zoned and zone-less times is refused, since their order is then unknown. A column mixing
numbers and dates is refused. Results always fit MCAP's unsigned 64-bit nanoseconds.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from datetime import UTC, datetime

from mlauvv.errors import DataError

UNITS = ((1e11, 1.0, "s"), (1e14, 1e-3, "ms"), (1e17, 1e-6, "us"), (1.8e19, 1e-9, "ns"))
MAX_SECONDS = (2**64 - 1) / 1e9
"""The latest time an MCAP log can hold (about year 2554)."""


def numeric_unit(values: Sequence[float], *, where: str) -> tuple[float, str]:
    """``(scale to seconds, unit name)`` of a column of numbers by the rule above."""
    finite = [abs(v) for v in values if math.isfinite(v)]
    if len(finite) != len(values):
        raise DataError(f"{where}: a time is not a finite number")
    top = max(finite, default=0.0)
    for bound, scale, name in UNITS:
        if top < bound:
            return scale, name
    raise DataError(
        f"{where}: time {top:g} is too large for seconds, ms, us or ns since 1970; "
        "give seconds (or ISO 8601 dates)"
    )


def _as_datetime(text: str) -> datetime | None:
    t = text.strip()
    if not t or not (t[0].isdigit() and "-" in t[:8]):
        return None
    try:
        return datetime.fromisoformat(t)
    except ValueError:
        return None


def parse_time_column(
    texts: Sequence[str], *, where: str, rows: Sequence[str] | None = None
) -> tuple[list[float], str]:
    """A column of time texts as seconds; also says which rule applied (for notes/messages).

    Dates become seconds since 1970-01-01 (UTC when they have a zone). ``rows`` names each
    entry in messages (default ``row 1``, ``row 2``...).
    """

    def at(i: int) -> str:
        return rows[i] if rows is not None else f"row {i + 1}"

    numbers: list[float] = []
    dates: list[datetime] = []
    for i, raw in enumerate(texts):
        try:
            numbers.append(float(raw))
            continue
        except ValueError:
            pass
        d = _as_datetime(raw)
        if d is None:
            raise DataError(f"{where}, {at(i)}: {raw!r} is neither a number nor ISO 8601")
        dates.append(d)
    if numbers and dates:
        raise DataError(f"{where}: times mix plain numbers and ISO 8601 dates")
    if dates:
        secs = datetimes_to_seconds(dates, where=where, rows=rows)
        return secs, "ISO 8601 dates, seconds since 1970 (UTC where a zone is given)"
    scale, unit = numeric_unit(numbers, where=where)
    secs = [v * scale for v in numbers]
    check_fits(secs, where=where)
    return secs, f"numbers in {unit} (by magnitude)"


def datetimes_to_seconds(
    dates: Sequence[datetime], *, where: str, rows: Sequence[str] | None = None
) -> list[float]:
    """Seconds since 1970 of ``dates``; all with a zone or all without, else refused."""
    zoned = [d.tzinfo is not None and d.utcoffset() is not None for d in dates]
    if any(zoned) and not all(zoned):
        i = zoned.index(not zoned[0])
        raise DataError(
            f"{where}: times mix those with a time zone and those without (first at "
            f"{rows[i] if rows is not None else f'row {i + 1}'}: {dates[i].isoformat()} after "
            f"{dates[0].isoformat()}); give all a zone"
        )
    if zoned and zoned[0]:
        secs = [d.astimezone(UTC).timestamp() for d in dates]
    else:
        secs = [d.replace(tzinfo=UTC).timestamp() for d in dates]
    check_fits(secs, where=where)
    return secs


def check_fits(seconds: Sequence[float], *, where: str) -> None:
    """Refuse times an MCAP log cannot hold: negative, or past ~2554."""
    for v in seconds:
        if not (math.isfinite(v) and 0 <= v <= MAX_SECONDS):
            raise DataError(
                f"{where}: time {v:g} s is outside what a run log holds (0 s to {MAX_SECONDS:.4g} "
                "s since its epoch)"
            )
