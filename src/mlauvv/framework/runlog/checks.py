"""What a run log must hold before :func:`~mlauvv.framework.runlog.reader.read_run` uses it.

Each JSON message is checked against the schema its topic declares in
:mod:`~mlauvv.framework.runlog.topics` (the writer's own), the run metadata against
:data:`METADATA_SCHEMA` plus ranges that keep a replay from allocating what the machine does not
have (``n_particles``). Errors are :class:`~mlauvv.errors.RecordingError` naming the file, the
topic and ``seq`` (or the metadata key) and what was wrong.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from mlauvv.errors import RecordingError
from mlauvv.framework.core import validate as V
from mlauvv.framework.runlog import topics as T

MAX_MESSAGE_BYTES = 64 * 2**20
MAX_SEQ = 2**40  # a trillion frames: far past any flight, far below what int64 arrays hold

_NUM = {"type": ["number", "null", "string"]}
_VEC2 = {"type": "array", "items": _NUM, "minItems": 2, "maxItems": 2}
_PLUGIN = {
    "type": "object",
    "properties": {"name": {"type": "string"}, "params": {"type": "object"}},
    "required": ["name"],
}
METADATA_SCHEMA: dict[str, Any] = {
    "type": "object",
    "properties": {
        "seed": {"type": "integer", "minimum": 0, "maximum": 2**63 - 1},
        "fuser": _PLUGIN,
        "vo": _PLUGIN,
        "navigator": {
            "type": "object",
            "properties": {
                "gate_chi2": {"type": ["number", "null"], "minimum": 0},
                "init_sigma_m": {"type": "number", "exclusiveMinimum": 0, "maximum": 1e7},
            },
        },
        "init_sigma_m": {"type": "number", "exclusiveMinimum": 0, "maximum": 1e7},
        "chooser": {"type": "object"},
        "pipeline_params": {"type": "object"},
        "flight": {
            "type": "object",
            "properties": {
                "name": {"type": "string"},
                "crs": {"type": ["string", "null"]},
                "n_frames": {"type": "integer", "minimum": 0},
            },
        },
        "local_origin": {"anyOf": [_VEC2, {"type": "null"}]},
        "versions": {"type": "object", "additionalProperties": {"type": "string"}},
    },
}
START_SCHEMA: dict[str, Any] = {"anyOf": [_VEC2, {"type": "null"}]}
_BY_TOPIC = {t.topic: t for t in T.JSON_TOPICS}
METADATA_HASH_KEY = "sha256"


def metadata_hash(data: dict[str, str]) -> str:
    """SHA-256 over the run metadata record (sorted key/value pairs, without the hash itself).

    MCAP has no checksum over metadata records; with this a flipped byte is refused, not read.
    """
    body = json.dumps({k: v for k, v in data.items() if k != METADATA_HASH_KEY}, sort_keys=True)
    return hashlib.sha256(body.encode()).hexdigest()


def metadata_value(p: Path, key: str, raw: str) -> Any:
    return V.loads_json(
        raw, where=f"{p}: run metadata {key!r}", error=RecordingError, max_bytes=MAX_MESSAGE_BYTES
    )


def check_metadata(p: Path, md: dict[str, Any]) -> None:
    V.check_schema(md, METADATA_SCHEMA, where=f"{p}: run metadata", error=RecordingError)
    params = (md.get("fuser") or {}).get("params") or {}
    where = f"{p}: run metadata 'fuser.params'"
    if "n_particles" in params:
        V.check_range(params["n_particles"], "n_particles", 1, V.max_particles(), where=where,
                      error=RecordingError, integer=True)  # fmt: skip
    if "q" in params:
        V.check_range(params["q"], "q", 0.0, 3.0, where=where, error=RecordingError)
        if params["q"] == 3.0:
            raise RecordingError(f"{where}: q must be < 3 (the q-Gaussian is not defined at 3)")


def message(p: Path, topic: str, data: bytes, log_time: int) -> dict[str, Any]:
    """The JSON message ``data`` of ``topic``, checked against the topic's schema."""
    at = f"{p}: {topic} message at log time {log_time} ns"
    obj = V.loads_json(data, where=at, error=RecordingError, max_bytes=MAX_MESSAGE_BYTES)
    seq = obj.get("seq") if isinstance(obj, dict) else None
    if isinstance(seq, int) and not isinstance(seq, bool):
        at = f"{p}: {topic} seq {seq}"
    V.check_schema(obj, _BY_TOPIC[topic].schema, where=at, error=RecordingError)
    if "seq" in obj:
        V.check_range(obj["seq"], "seq", 0, MAX_SEQ, where=at, error=RecordingError, integer=True)
    if "frame" in obj:
        V.check_range(obj["frame"], "frame", 0, MAX_SEQ, where=at, error=RecordingError,
                      integer=True)  # fmt: skip
    return obj
