"""``--json`` output: one JSON document on stdout, nothing else there (schemas: docs/cli-json.md).

Every document has ``"schema": "mlauvv.<command>/<version>"``. Numbers that are not finite are
written as JSON null (NaN) or the strings ``"Infinity"``/``"-Infinity"``, as in run logs.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from mlauvv.framework.core.metrics import ErrorStats
from mlauvv.framework.runlog.codec import jsonable

VERSION = 1


def emit(command: str, doc: dict[str, Any]) -> None:
    """Write ``doc`` (with its schema name) as one line of JSON to stdout."""
    out = {"schema": f"mlauvv.{command}/{VERSION}", **doc}
    sys.stdout.write(json.dumps(jsonable(out), allow_nan=False) + "\n")
    sys.stdout.flush()


def write_file(command: str, doc: dict[str, Any], path: str | Path) -> None:
    """Write ``doc`` (with its schema name) to ``path`` as indented strict JSON, atomically.

    ``json.dumps`` would write NaN (a closed gap where SBS equals VBS) as a bare ``NaN``, which
    strict readers (jq, JavaScript, Go) refuse: non-finite numbers follow the run logs' rule.
    """
    from mlauvv.framework.core import safeio

    out = {"schema": f"mlauvv.{command}/{VERSION}", **doc}
    text = json.dumps(jsonable(out), indent=1, allow_nan=False)
    with safeio.atomic_path(Path(path)) as tmp:
        tmp.write_text(text + "\n", encoding="utf-8")


def stats(method: str, s: ErrorStats) -> dict[str, Any]:
    """A Table 3 row."""
    return {
        "estimator": method,
        "mean_m": s.mean,
        "median_m": s.median,
        "max_m": s.max,
        "rmse_m": s.rmse,
        "frames": s.count,
        "coverage": s.coverage,
    }
