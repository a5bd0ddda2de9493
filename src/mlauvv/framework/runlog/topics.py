"""Every MCAP topic of an mlauvv run, with its schema, in one place.

Protobuf topics use Foxglove's well-known schemas (``foxglove-schemas-protobuf``) so that
Foxglove shows images and positions without configuration; the others are JSON with a JSON
Schema; each schema is written once, however many channels share it. Log time of every message
is the frame's time (``timestamp`` seconds -> ns) plus the flight's time origin when it is known
(``flight.time_origin_ns`` of the run metadata: Foxglove then shows the day it flew), never the
wall clock. ``LocationFix.heading`` is radians clockwise from north: the frame's heading prior
for the truth, the heading the fix found (else the prior) for the estimate. Positions in JSON are map metres in the flight's CRS; ``PoseInFrame`` positions are
metres in the local frame ``LOCAL_FRAME`` (x east, y north, origin ``flight.local_origin`` of the
run metadata).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame

RUN_FORMAT = "mlauvv-run"
RUN_VERSION = 1
METADATA_NAME = "mlauvv"
"""Name of the MCAP metadata record that marks a file as an mlauvv run."""
LOCAL_FRAME = "local_enu"

# Non-finite numbers are not JSON: NaN is written as null, +-inf as "Infinity"/"-Infinity".
_NUM = {"type": ["number", "null", "string"]}
_VEC2 = {"type": "array", "items": _NUM, "minItems": 2, "maxItems": 2}
_SEQ = {"type": "integer", "description": "0, 1, ... in flying order (frame may skip)"}
_VEC2_OR_NULL = {"anyOf": [_VEC2, {"type": "null"}]}
_COV = {
    "anyOf": [{"type": "array", "items": _VEC2, "minItems": 2, "maxItems": 2}, {"type": "null"}]
}

_MEASUREMENT = {
    "type": "object",
    "properties": {
        "frame": {"type": "integer"},
        "seq": _SEQ,
        "kind": {"enum": ["absolute", "displacement"]},
        "source": {"type": "string"},
        "valid": {"type": "boolean"},
        "reason": {"type": "string"},
        "status": {
            "enum": ["ok", "invalid", "gated", "relocalised"],
            "description": "what the navigator did with it (older logs: derived from reason)",
        },
        "position": _VEC2_OR_NULL,
        "covariance": _COV,
        "confidence": _NUM,
        "runtime_ms": _NUM,
        "fused": {"type": "boolean", "description": "handed to the fuser as is (not gated)"},
        "extras": {"type": "object"},
        "raw": {
            "type": ["object", "null"],
            "description": "VO only: the plugin's own output when the navigator coasted",
        },
    },
    "required": ["frame", "seq", "kind", "source", "valid", "reason", "position", "fused"],
}


@dataclass(frozen=True)
class JsonTopic:
    topic: str
    schema_name: str
    schema: dict[str, Any]
    description: str

    @property
    def schema_bytes(self) -> bytes:
        return json.dumps({"title": self.schema_name, **self.schema}, sort_keys=True).encode()


@dataclass(frozen=True)
class ProtoTopic:
    topic: str
    message_type: type
    description: str


IMAGE = ProtoTopic("/camera/image", CompressedImage, "decimated camera frame (JPEG)")
TRUTH_FIX = ProtoTopic("/truth/location", LocationFix, "ground truth, WGS84, heading prior")
ESTIMATE_FIX = ProtoTopic(
    "/estimate/location", LocationFix, "fused estimate, WGS84, covariance, heading"
)
TRUTH_POSE = ProtoTopic("/truth/pose", PoseInFrame, "ground truth in the local metric frame")
ESTIMATE_POSE = ProtoTopic("/estimate/pose", PoseInFrame, "fused estimate, local metric frame")

FRAME = JsonTopic(
    "/frame",
    "mlauvv.Frame",
    {
        "type": "object",
        "properties": {
            "frame": {"type": "integer"},
            "seq": _SEQ,
            "name": {"type": "string"},
            "timestamp": {"type": "number"},
            "altitude": {"type": ["number", "null"]},
            "heading": {"type": ["number", "null"]},
            "label": {"type": ["string", "null"]},
            "truth": _VEC2_OR_NULL,
            "stage_ms": {"type": "object", "additionalProperties": {"type": "number"}},
        },
        "required": ["frame", "seq", "timestamp", "truth"],
    },
    "per-frame record: index, name, time, priors, truth (map metres)",
)
DECISION = JsonTopic(
    "/selector/decision",
    "mlauvv.Decision",
    {
        "type": "object",
        "properties": {
            "frame": {"type": "integer"},
            "seq": _SEQ,
            "pipeline": {"type": "string"},
            "features": {"type": "object", "additionalProperties": _NUM},
            "feature_order": {"type": "array", "items": {"type": "string"}},
            "probabilities": {"type": "object", "additionalProperties": _NUM},
            "runtime_ms": _NUM,
        },
        "required": ["frame", "seq", "pipeline"],
    },
    "the selector's pipeline choice with its features and class probabilities",
)
FIX = JsonTopic("/measurement/fix", "mlauvv.Measurement", _MEASUREMENT, "absolute CV fix")
VO = JsonTopic("/measurement/vo", "mlauvv.Measurement", _MEASUREMENT, "VO displacement")
FUSION = JsonTopic(
    "/fusion/state",
    "mlauvv.FusionState",
    {
        "type": "object",
        "properties": {
            "frame": {"type": "integer"},
            "seq": _SEQ,
            "mean": _VEC2,
            "covariance": _COV,
            "prediction": _VEC2,
            "ess": _NUM,
            "q": {"type": "number"},
            "log_weights": {"type": "array", "items": _NUM},
            "n_particles": {"type": "integer"},
            "status": {"type": "string"},
            "resampled": {"type": "boolean"},
            "ellipse95": {"type": "array", "items": {"type": "number"}},
            "particles": {"type": "array", "items": _VEC2},
            "error_m": {
                "type": ["number", "null"],
                "description": "distance from mean to truth (null without truth), for plots",
            },
            "sigma_m": {"type": "number", "description": "sqrt(trace(covariance) / 2), for plots"},
        },
        "required": ["frame", "seq", "mean", "covariance", "status"],
    },
    "the fuser's belief after the frame: mean, covariance, ESS, optional particle subsample",
)
FAULT = JsonTopic(
    "/navigator/fault",
    "mlauvv.Fault",
    {
        "type": "object",
        "properties": {
            "frame": {"type": "integer"},
            "seq": _SEQ,
            "stage": {"type": "string"},
            "plugin": {"type": "string"},
            "error": {"type": "string"},
        },
        "required": ["frame", "stage", "error"],
    },
    "a plugin that raised, contained by the navigator",
)

JSON_TOPICS: tuple[JsonTopic, ...] = (FRAME, DECISION, FIX, VO, FUSION, FAULT)
PROTO_TOPICS: tuple[ProtoTopic, ...] = (IMAGE, TRUTH_FIX, ESTIMATE_FIX, TRUTH_POSE, ESTIMATE_POSE)
ALL_TOPICS: dict[str, JsonTopic | ProtoTopic] = {t.topic: t for t in JSON_TOPICS + PROTO_TOPICS}
