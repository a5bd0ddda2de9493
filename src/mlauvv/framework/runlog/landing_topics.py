"""MCAP topics of a landing run (``mlauvv land``): JSON channels with JSON Schemas, and the
left image with the tracked box and safe areas drawn over it in Foxglove's own schemas.

Log time of every message is the frame's time (``timestamp`` seconds -> ns). Lengths in metres,
angles in degrees, boxes ``[x, y, w, h]`` in left-image pixels. Errors are estimate minus truth;
fields without ground truth are null. The run's parameters and summary go into the metadata
record :data:`METADATA_NAME`. Foxglove plots any number of a JSON topic, e.g.
``/landing/distance.range_m`` against ``/landing/distance.truth_range_m``.
"""

from __future__ import annotations

from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations

from mlauvv.framework.runlog.topics import JsonTopic, ProtoTopic

RUN_FORMAT = "mlauvv-landing-run"
RUN_VERSION = 1
METADATA_NAME = "mlauvv-landing"
"""Name of the MCAP metadata record holding ``format``, ``version``, ``config``, ``summary``."""

_NUM = {"type": ["number", "null"]}
_BOX = {
    "anyOf": [
        {"type": "array", "items": {"type": "integer"}, "minItems": 4, "maxItems": 4},
        {"type": "null"},
    ]
}
_VEC2 = {
    "anyOf": [{"type": "array", "items": _NUM, "minItems": 2, "maxItems": 2}, {"type": "null"}]
}

DISTANCE = JsonTopic(
    "/landing/distance",
    "mlauvv.LandingDistance",
    {
        "type": "object",
        "properties": {
            "frame": {"type": "integer"},
            "source": {"type": "string"},
            "valid": {"type": "boolean"},
            "reason": {"type": "string"},
            "box": _BOX,
            "baseline_m": {"type": "number"},
            "ed_m": _NUM,
            "range_m": _NUM,
            "height_m": _NUM,
            "horizontal_m": _NUM,
            "offset_m": _VEC2,
            "slope_deg": _NUM,
            "n_keypoints": {"type": "integer"},
            "n_inliers": {"type": "integer"},
            "truth_range_m": _NUM,
            "truth_height_m": _NUM,
            "truth_offset_m": _VEC2,
            "range_error_m": _NUM,
            "height_error_m": _NUM,
            "displacement_error_m": _NUM,
            "timings_ms": {"type": "object", "additionalProperties": {"type": "number"}},
        },
        "required": ["frame", "source", "valid", "reason", "box"],
    },
    "stereo distance to the tracked box: Ed, range, height, horizontal offset, errors",
)
TRACK = JsonTopic(
    "/landing/track",
    "mlauvv.LandingTrack",
    {
        "type": "object",
        "properties": {
            "frame": {"type": "integer"},
            "box": _BOX,
            "accepted": {"type": "boolean"},
            "distance": {"type": "integer"},
            "threshold": {"type": "integer"},
            "recentred": {"type": "boolean"},
            "learned": {"type": "boolean"},
            "reason": {"type": "string"},
            "truth_box": _BOX,
            "iou": _NUM,
            "success": {"type": ["boolean", "null"]},
        },
        "required": ["frame", "box", "accepted"],
    },
    "the KNN tracker's box, its classifier distance and (synthetic) IoU with the truth",
)
SAFE_AREAS = JsonTopic(
    "/landing/safe_areas",
    "mlauvv.SafeAreas",
    {
        "type": "object",
        "properties": {
            "frame": {"type": "integer"},
            "candidates": {
                "type": "array",
                "items": {
                    "type": "object",
                    "properties": {
                        "box": _BOX,
                        "score": {"type": "number"},
                        "residual_m": {"type": "number"},
                        "slope_deg": {"type": "number"},
                        "truly_safe": {"type": ["boolean", "null"]},
                    },
                },
            },
            "chosen": _BOX,
        },
        "required": ["frame", "candidates"],
    },
    "ranked safe landing boxes of the first frame and the one chosen for tracking",
)
LEFT_IMAGE = ProtoTopic("/landing/left/image", CompressedImage, "left camera frame (JPEG)")
ANNOTATIONS = ProtoTopic(
    "/landing/left/annotations",
    ImageAnnotations,
    "over the left image: tracked box (green accepted, red lost), truth box (grey), the safe "
    "area candidates (yellow) and the chosen one (cyan) on the first frame, range text",
)
LANDING_TOPICS: tuple[JsonTopic, ...] = (DISTANCE, TRACK, SAFE_AREAS)
LANDING_PROTO_TOPICS: tuple[ProtoTopic, ...] = (LEFT_IMAGE, ANNOTATIONS)
LEFT_FRAME = "left_camera"
