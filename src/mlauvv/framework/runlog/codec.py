"""JSON encoding of run messages: exact floats, non-finite numbers, measurements.

Python's float repr is the shortest string that reads back to the same double, so the JSON
written here round-trips every number bit for bit; NaN and infinities, which strict JSON lacks,
become null and "Infinity"/"-Infinity".
"""

from __future__ import annotations

import math
from dataclasses import asdict, is_dataclass
from typing import Any

import numpy as np

from mlauvv.framework.core.types import MEASUREMENT_STATUSES, Measurement


def _num(x: Any) -> float | str | None:
    """A float for JSON: NaN -> null, +-inf -> "Infinity"/"-Infinity" (strict JSON has neither)."""
    v = float(x)
    if math.isfinite(v):
        return v
    if math.isnan(v):
        return None
    return "Infinity" if v > 0 else "-Infinity"


def _unnum(v: Any) -> float:
    if v is None:
        return math.nan
    if isinstance(v, str):
        return {"Infinity": math.inf, "-Infinity": -math.inf}.get(v, math.nan)
    return float(v)


def jsonable(obj: Any) -> Any:
    """``obj`` as plain JSON values (numpy, tuples, paths and dataclasses converted)."""
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return _num(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, set, frozenset)):
        return [jsonable(v) for v in obj]
    if is_dataclass(obj) and not isinstance(obj, type):
        return jsonable(asdict(obj))
    return str(obj)  # a path, an enum, an object: its text is what a reader can use


def _vec(a: Any) -> list | None:
    return None if a is None else [_num(v) for v in np.asarray(a, float).reshape(-1)]


def _mat(a: Any) -> list | None:
    return None if a is None else [[_num(v) for v in row] for row in np.asarray(a, float)]


def _unvec(v: Any) -> np.ndarray | None:
    return None if v is None else np.array([_unnum(x) for x in v], dtype=float)


def _unmat(v: Any) -> np.ndarray | None:
    return None if v is None else np.array([[_unnum(x) for x in r] for r in v], dtype=float)


def encode_measurement(m: Measurement, frame: int, seq: int) -> dict[str, Any]:
    return {
        "frame": int(frame),
        "seq": int(seq),
        "kind": m.kind,
        "source": m.source,
        "valid": bool(m.valid),
        "reason": m.reason,
        "status": m.status,
        "position": _vec(m.position),
        "covariance": _mat(m.covariance),
        "confidence": _num(m.confidence),
        "runtime_ms": _num(m.runtime_ms),
        "fused": True,  # the navigator hands this very measurement (gated ones invalid) to the fuser
        "extras": jsonable(m.extras),
    }


# Logs written before ``status`` existed said it in the reason's first words.
_LEGACY_PREFIXES = {True: ("relocalisation", "relocalised"), False: ("gated: innovation", "gated")}


def _status(d: dict[str, Any]) -> str:
    """The logged status, or for an old log the one its reason implies."""
    status = d.get("status")
    if status in MEASUREMENT_STATUSES:
        return status
    valid = bool(d["valid"])
    prefix, derived = _LEGACY_PREFIXES[valid]
    if str(d.get("reason", "")).startswith(prefix):
        return derived
    return "ok" if valid else "invalid"


def decode_measurement(d: dict[str, Any]) -> Measurement:
    return Measurement(
        position=_unvec(d["position"]),
        covariance=_unmat(d.get("covariance")),
        confidence=_unnum(d.get("confidence")),
        valid=bool(d["valid"]),
        reason=d.get("reason", ""),
        source=d.get("source", ""),
        runtime_ms=_unnum(d.get("runtime_ms")),
        kind=d.get("kind", "absolute"),
        extras=dict(d.get("extras") or {}),
        status=_status(d),
    )
