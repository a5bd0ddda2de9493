"""``--json`` output: one JSON document on stdout, nothing else there (schemas: docs/cli-json.md).

Every document has ``"schema": "mlauvv.<command>/<version>"``. Numbers that are not finite are
written as JSON null (NaN) or the strings ``"Infinity"``/``"-Infinity"``, as in run logs.
"""

from __future__ import annotations

import json
import sys
from typing import Any

from mlauvv.framework.core.metrics import ErrorStats
from mlauvv.framework.runlog.codec import jsonable

VERSION = 1


def emit(command: str, doc: dict[str, Any]) -> None:
    """Write ``doc`` (with its schema name) as one line of JSON to stdout."""
    out = {"schema": f"mlauvv.{command}/{VERSION}", **doc}
    sys.stdout.write(json.dumps(jsonable(out), allow_nan=False) + "\n")
    sys.stdout.flush()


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
