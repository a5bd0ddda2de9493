"""One validation layer for what mlauvv reads: size and depth limits before parsing, JSON Schema
checks after, plausible ranges for numbers. Every refusal names the file, the record and what
was wrong, as one :class:`~mlauvv.errors.MlauvvError` (the caller picks the subclass).

Limits are documented here and configurable through environment variables, so a user with a
genuinely larger input can raise them without editing code:

=============================  ==========================  ==========================
limit                          default                     environment variable
=============================  ==========================  ==========================
JSON/TOML nesting depth        64                          ``MLAUVV_MAX_DEPTH``
text file size (JSON, CSV)     256 MiB                     ``MLAUVV_MAX_TEXT_BYTES``
image pixels (one frame)       100 megapixels              ``MLAUVV_MAX_IMAGE_PIXELS``
reference pixels (in memory)   400 megapixels (larger      ``MLAUVV_MAX_REFERENCE_PIXELS``
                               ones are read downsampled)
particles                      10,000,000 and 1/8 of RAM   ``MLAUVV_MAX_PARTICLES``
=============================  ==========================  ==========================

Plausible ranges (:data:`PLAUSIBLE`) of intrinsics, altitude and footprint are fixed: values
outside are unit or typing mistakes (a focal length in micrometres, an altitude in mm).
"""

from __future__ import annotations

import json
import math
import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from mlauvv.errors import MlauvvError

DEFAULTS: dict[str, int] = {
    "MLAUVV_MAX_DEPTH": 64,
    "MLAUVV_MAX_TEXT_BYTES": 256 * 2**20,
    "MLAUVV_MAX_IMAGE_PIXELS": 100_000_000,
    "MLAUVV_MAX_REFERENCE_PIXELS": 400_000_000,
    "MLAUVV_MAX_PARTICLES": 10_000_000,
}
PLAUSIBLE: dict[str, tuple[float, float]] = {
    "focal_px": (1e-3, 1e5),  # a 100,000 px focal length is a 600 mm lens on a 6 um pixel
    "focal_mm": (0.1, 5000.0),
    "sensor_mm": (0.1, 200.0),
    "image_side_px": (1, 100_000),
    "altitude_m": (0.0, 20_000.0),  # above ground; no UAV flies higher
}
"""Ranges outside which a value is a unit or typing mistake, not a camera or flight."""
MAX_FRAME_SIDE_AT_REFERENCE_PX = 20_000
"""A frame warped to the reference's ground sampling distance may be at most this many pixels
on a side (altitude / focal length / reference resolution out of proportion otherwise)."""
PRINCIPAL_POINT_MAX_OFFSET = 0.2
"""A manifest's principal point may be at most this fraction of the image side from its centre
(real cameras: a few per cent); farther, the intrinsics are for another image size."""
SWEEP_MAX = 10_000
"""Most values of q one ``sweep-q`` evaluates."""
BYTES_PER_PARTICLE = 256
"""Working memory of one particle in the NExt-PF (state, weights, resampling copies)."""


def limit(name: str) -> int:
    """The limit ``name`` (see the table above): the environment's value, else the default."""
    raw = os.environ.get(name)
    if raw is None:
        return DEFAULTS[name]
    try:
        v = int(float(raw))
    except ValueError:
        return DEFAULTS[name]
    return v if v > 0 else DEFAULTS[name]


def total_memory() -> int | None:
    """Physical memory in bytes (None where the OS does not say)."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return None


def max_particles() -> int:
    """Particles a filter may hold: the configured maximum, and at most 1/8 of the RAM."""
    cap = limit("MLAUVV_MAX_PARTICLES")
    mem = total_memory()
    if mem:
        cap = min(cap, mem // 8 // BYTES_PER_PARTICLE)
    return max(cap, 1)


# ------------------------------------------------------------------ JSON

_STRING = re.compile(rb'"(?:[^"\\]|\\.)*"', re.S)


def json_depth(data: bytes | str) -> int:
    """Nesting depth of JSON text, counted without parsing it (brackets outside strings)."""
    raw = data.encode() if isinstance(data, str) else bytes(data)
    bare = _STRING.sub(b'""', raw)
    arr = np.frombuffer(bare, dtype=np.uint8)
    step = np.isin(arr, (ord("["), ord("{"))).astype(np.int64)
    step -= np.isin(arr, (ord("]"), ord("}"))).astype(np.int64)
    return int(np.cumsum(step).max()) if step.size else 0


def loads_json(
    data: bytes | str,
    *,
    where: str,
    error: type[MlauvvError],
    max_bytes: int | None = None,
    max_depth: int | None = None,
) -> Any:
    """``json.loads`` with the size and depth limits checked first; NaN/Infinity refused."""
    max_bytes = limit("MLAUVV_MAX_TEXT_BYTES") if max_bytes is None else max_bytes
    max_depth = limit("MLAUVV_MAX_DEPTH") if max_depth is None else max_depth
    if len(data) > max_bytes:
        raise error(f"{where}: {len(data)} bytes, more than the limit of {max_bytes}")
    depth = json_depth(data)
    if depth > max_depth:
        raise error(f"{where}: JSON nested {depth} deep, more than the limit of {max_depth}")

    def constant(name: str) -> Any:
        raise ValueError(f"{name} is not a JSON number")

    def number(text: str) -> float:
        v = float(text)
        if not math.isfinite(v):
            raise ValueError(f"{text[:20]} overflows a double")
        return v

    try:
        return json.loads(data, parse_constant=constant, parse_float=number)
    except UnicodeDecodeError as exc:
        raise error(f"{where}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except json.JSONDecodeError as exc:
        raise error(
            f"{where}: not valid JSON at line {exc.lineno} column {exc.colno}: {exc.msg}"
        ) from None
    except (ValueError, RecursionError) as exc:
        raise error(f"{where}: {exc}") from None


def check_file_size(
    path: Path, where: str, *, max_bytes: int | None = None, error: type[MlauvvError]
) -> int:
    """``path``'s size in bytes, refused (``error`` naming ``where``) before anything reads it
    when over ``max_bytes`` (default: the ``MLAUVV_MAX_TEXT_BYTES`` limit)."""
    cap = limit("MLAUVV_MAX_TEXT_BYTES") if max_bytes is None else max_bytes
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise error(f"{where}: cannot read: {exc.strerror or exc}") from exc
    if size > cap:
        raise error(f"{where}: {size} bytes is over the {cap}-byte limit for this file")
    return size


_validators: dict[int, Any] = {}


def check_schema(obj: Any, schema: dict, *, where: str, error: type[MlauvvError]) -> None:
    """Refuse ``obj`` unless it matches JSON Schema ``schema``, naming the first wrong field."""
    from jsonschema import Draft202012Validator

    v = _validators.get(id(schema))
    if v is None:
        v = _validators[id(schema)] = Draft202012Validator(schema)
    err = next(iter(v.iter_errors(obj)), None)
    if err is None:
        return
    field = "/".join(str(p) for p in err.absolute_path)
    msg = err.message if len(err.message) < 160 else err.message[:157] + "..."
    raise error(f"{where}: {field + ': ' if field else ''}{msg}")


# ------------------------------------------------------------------ numbers


def check_range(
    value: Any,
    name: str,
    lo: float,
    hi: float,
    *,
    where: str,
    error: type[MlauvvError],
    integer: bool = False,
    unit: str = "",
) -> float:
    """``value`` as a number in ``[lo, hi]``; anything else is ``error`` naming ``name``."""
    if isinstance(value, bool):
        ok = False
    elif integer:
        ok = isinstance(value, (int, np.integer)) or (
            isinstance(value, float) and value.is_integer()
        )
    else:
        ok = isinstance(value, (int, float, np.integer, np.floating))
    u = f" {unit}" if unit else ""
    if not ok or not math.isfinite(float(value)) or not lo <= float(value) <= hi:
        kind = "an integer" if integer else "a number"
        raise error(f"{where}: {name} is {value!r}; expected {kind} in [{lo:g}, {hi:g}]{u}")
    return int(value) if integer else float(value)


def check_particles(n: object, option: str, *, error: type[MlauvvError]) -> int:
    """``n`` as a particle count in [1, :func:`max_particles`] (what memory can hold)."""
    return int(check_range(n, option, 1, max_particles(), where="particles", error=error,
                           integer=True))  # fmt: skip
