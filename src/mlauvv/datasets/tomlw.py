"""Writing flight manifests as TOML (the standard library only reads it), through tomli-w.

What manifests hold is made plain first: numpy scalars and arrays become Python numbers and
lists, and keys whose value is None are left out (TOML has no null). Floats are written with
``repr`` by tomli-w (``nan``/``inf`` included), so they read back bit-identical.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import tomli_w

from mlauvv.errors import InputError


def _plain(v: Any, where: str) -> Any:
    if isinstance(v, Mapping):
        return {str(k): _plain(x, f"{where}.{k}" if where else str(k)) for k, x in v.items()
                if x is not None}  # fmt: skip
    if hasattr(v, "tolist") and not isinstance(v, str | bytes):  # numpy scalar or array
        v = v.tolist()
    if isinstance(v, list | tuple):
        return [_plain(x, where) for x in v]
    if isinstance(v, bool | int | float | str):
        return v
    raise InputError(f"{where}: cannot write a {type(v).__name__} value to TOML")


def dumps(doc: Mapping[str, Any]) -> str:
    """TOML text for ``doc``; keys whose value is None are left out (TOML has no null)."""
    return tomli_w.dumps(_plain(doc, ""))
