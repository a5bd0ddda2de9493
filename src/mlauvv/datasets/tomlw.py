"""A minimal TOML writer for flight manifests (the standard library only reads TOML).

Supports what manifests hold: strings, booleans, ints, floats (``nan``/``inf`` included), lists
of those, and tables nested in tables. Floats are written with ``repr`` so that they read back
bit-identical.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping
from typing import Any

from mlauvv.errors import InputError

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def _key(k: str) -> str:
    return k if _BARE_KEY.match(k) else json.dumps(k)


def _scalar(v: Any, where: str) -> str:
    if hasattr(v, "item") and not isinstance(v, (str, bytes)):  # numpy scalar
        v = v.item()
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)  # always has "." or an exponent: a valid TOML float
    if isinstance(v, str):
        return json.dumps(v)  # JSON basic-string escapes are valid TOML basic-string escapes
    if isinstance(v, (list, tuple)) or (hasattr(v, "tolist") and hasattr(v, "shape")):
        items = v.tolist() if hasattr(v, "tolist") else list(v)
        return "[" + ", ".join(_scalar(x, where) for x in items) + "]"
    raise InputError(f"{where}: cannot write a {type(v).__name__} value to TOML")


def dumps(doc: Mapping[str, Any]) -> str:
    """TOML text for ``doc``; keys whose value is None are left out (TOML has no null)."""
    lines: list[str] = []
    _table(doc, (), lines)
    return "\n".join(lines).strip() + "\n"


def _table(doc: Mapping[str, Any], path: tuple[str, ...], lines: list[str]) -> None:
    scalars = [(k, v) for k, v in doc.items() if v is not None and not isinstance(v, Mapping)]
    tables = [(k, v) for k, v in doc.items() if isinstance(v, Mapping)]
    if path and (scalars or not tables):
        lines.append("")
        lines.append("[" + ".".join(_key(p) for p in path) + "]")
    for k, v in scalars:
        where = ".".join((*path, str(k)))
        lines.append(f"{_key(str(k))} = {_scalar(v, where)}")
    for k, v in tables:
        _table(v, (*path, str(k)), lines)
