"""The MCAP file of a landing run, written by the run writer (:class:`RunWriter`) machinery.

Same file handling, chunking and schema-once registration as a navigation run; the channels
are :mod:`.landing_topics`. The ``mlauvv-landing`` metadata record (config, summary) is written
last, when the summary is known; a run that stops part way leaves no file (as for ``fly``).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

import numpy as np

from mlauvv.errors import RecordingError
from mlauvv.framework.runlog import landing_topics as L
from mlauvv.framework.runlog.writer import RunWriter, package_versions

_GREEN, _RED, _GREY = (0.1, 0.9, 0.2, 1.0), (0.95, 0.1, 0.1, 1.0), (0.7, 0.7, 0.7, 0.9)
_YELLOW, _CYAN, _WHITE = (1.0, 0.85, 0.0, 0.9), (0.0, 0.9, 1.0, 1.0), (1.0, 1.0, 1.0, 1.0)


class LandingWriter(RunWriter):
    """Writes a landing run; use as a context manager, then :meth:`finish` with the metadata."""

    TOPICS = L.LANDING_TOPICS + L.LANDING_PROTO_TOPICS

    def __init__(self, path, *, image_every: int = 1, image_max_side: int = 640, **kw: Any):
        super().__init__(path, metadata={}, image_every=image_every,
                         image_max_side=image_max_side, **kw)  # fmt: skip
        self._n_images = 0

    def _write_header(self) -> None:
        """Nothing up front: the landing record goes last, with the run's summary."""

    def put(self, topic: L.JsonTopic, t_s: float, msg: dict[str, Any]) -> None:
        self._json(topic.topic, self._ns(t_s), msg)

    def _ns(self, t_s: float) -> int:
        return self._t0_ns + round(float(t_s) * 1e9)

    def frame(
        self,
        t_s: float,
        left: np.ndarray,
        *,
        box: Any = None,
        accepted: bool | None = None,
        truth_box: Any = None,
        candidates: Sequence[Any] = (),
        chosen: Any = None,
        text: str = "",
    ) -> None:
        """The left image and its annotations (boxes ``[x, y, w, h]`` in its pixels)."""
        from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
        from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
        from google.protobuf.timestamp_pb2 import Timestamp

        if not self.image_every or self._n_images % self.image_every:
            self._n_images += 1
            return
        self._n_images += 1
        t_ns = self._ns(t_s)
        stamp = Timestamp(seconds=t_ns // 1_000_000_000, nanos=t_ns % 1_000_000_000)
        h, w = left.shape[:2]
        f = min(1.0, self.image_max_side / max(h, w))  # annotations scale with the image
        img = CompressedImage(timestamp=stamp, frame_id=L.LEFT_FRAME, data=self._jpeg(left),
                              format="jpeg")  # fmt: skip
        self._proto(L.LEFT_IMAGE.topic, t_ns, img)
        ann = ImageAnnotations()
        for b in candidates:
            _box(ann, stamp, b, f, _YELLOW, 1.0)
        if chosen is not None:
            _box(ann, stamp, chosen, f, _CYAN, 2.0)
        if truth_box is not None:
            _box(ann, stamp, truth_box, f, _GREY, 1.0)
        if box is not None:
            _box(ann, stamp, box, f, _GREEN if accepted in (True, None) else _RED, 2.0)
            if text:
                t = ann.texts.add(timestamp=stamp, text=text, font_size=14.0)
                t.position.x, t.position.y = f * box[0], max(0.0, f * box[1] - 16.0)
                _rgba(t.text_color, _WHITE)
                _rgba(t.background_color, (0.0, 0.0, 0.0, 0.6))
        self._proto(L.ANNOTATIONS.topic, t_ns, ann)

    def finish(self, metadata: dict[str, str]) -> None:
        """Write the ``mlauvv-landing`` record (``format``, ``version``, config, summary...)."""
        if self._writer is None:
            raise RecordingError(f"recording {self.path}: finish outside 'with LandingWriter'")
        data = {**metadata, "versions": json.dumps(package_versions())}
        self._writer.add_metadata(L.METADATA_NAME, data)


def _rgba(c: Any, v: tuple[float, float, float, float]) -> None:
    c.r, c.g, c.b, c.a = v


def _box(ann: Any, stamp: Any, box: Any, f: float, colour, thickness: float) -> None:
    from foxglove_schemas_protobuf.PointsAnnotation_pb2 import PointsAnnotation

    x, y, w, h = (float(v) * f for v in box)
    p = ann.points.add(timestamp=stamp, type=PointsAnnotation.Type.LINE_LOOP, thickness=thickness)
    for px, py in ((x, y), (x + w, y), (x + w, y + h), (x, y + h)):
        pt = p.points.add()
        pt.x, pt.y = px, py
    _rgba(p.outline_color, colour)
