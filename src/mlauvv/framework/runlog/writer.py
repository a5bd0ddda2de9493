"""MCAP run files: :class:`RunWriter` records a flight frame by frame, :func:`read_run` reads it.

Topics and schemas are in :mod:`mlauvv.framework.runlog.topics`. The writer puts the ``mlauvv``
metadata record first, so a file killed midway still says what it is; messages go into
compressed chunks of about ``chunk_size`` bytes and the file is flushed after every frame, so
such a file reads back up to its last complete chunk (with a warning). Every number that a
measurement or the fuser's belief holds is written as JSON with Python's shortest round-trip
float repr, so :func:`read_run` rebuilds the :class:`~mlauvv.framework.core.types.Measurement`
objects bit for bit and replaying them reproduces the logged estimates exactly.
"""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import asdict
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Any

import numpy as np
from mcap.writer import CompressionType, Writer

from mlauvv.errors import GeoreferenceError, RecordingError
from mlauvv.framework.core import safeio
from mlauvv.framework.core.steps import Step
from mlauvv.framework.core.types import Frame, FrameRecord
from mlauvv.framework.runlog import topics as T
from mlauvv.framework.runlog.checks import metadata_hash
from mlauvv.framework.runlog.codec import (
    _mat,
    _num,
    _vec,
    decode_measurement,
    encode_measurement,
    jsonable,
)
from mlauvv.framework.runlog.geo import time_origin_ns, wgs84_transform
from mlauvv.framework.runlog.reader import (
    CHANNELS_METADATA,
    MCAP_MAGIC,
    METADATA_HASH_KEY,
    START_METADATA,
    RecordingWarning,
    RunData,
    read_run,
)

__all__ = [
    "MCAP_MAGIC",
    "RecordingWarning",
    "RunData",
    "RunWriter",
    "decode_measurement",
    "encode_measurement",
    "jsonable",
    "package_versions",
    "read_run",
    "run_metadata",
]

PACKAGES = ("mlauvv", "numpy", "opencv-python-headless", "scikit-learn", "mcap", "protobuf")


def package_versions() -> dict[str, str]:
    out = {}
    for p in PACKAGES:
        try:
            out[p] = importlib_metadata.version(p)
        except importlib_metadata.PackageNotFoundError:
            out[p] = "not installed"
    return out


def run_metadata(navigator: Any, flight: Any = None, *, seed: int, **extra: Any) -> dict:
    """The metadata a replay needs, read off a :class:`~mlauvv.framework.navigation.navigator.Navigator`.

    Holds the fuser's name and parameters, the seed of the rng given to ``navigator.run``, the
    navigator config (``init_sigma_m``...), VO and chooser; ``extra`` adds anything else
    (``config=``, ``selector=``...). ``flight`` adds its name, CRS and frame count.
    """

    def plugin(obj: Any) -> dict[str, Any]:
        name = getattr(obj, "name", "") or type(obj).__name__
        params = obj.get_params() if hasattr(obj, "get_params") else {}
        return {"name": name, "params": jsonable(params)}

    md: dict[str, Any] = {
        "seed": int(seed),
        "fuser": plugin(navigator.fuser),
        "vo": plugin(navigator.vo),
        "navigator": jsonable(navigator.config),
        "init_sigma_m": float(navigator.config.init_sigma_m),
        "chooser": {
            "type": type(navigator.chooser).__name__,
            "candidates": list(navigator.chooser.candidates),
        },
        "pipeline_params": jsonable(navigator.pipeline_params or {}),
    }
    if flight is not None:
        md["flight"] = {
            "name": getattr(flight, "name", ""),
            "crs": getattr(flight, "crs", None),
            "n_frames": len(flight),
        }
        origin = time_origin_ns(getattr(flight, "metadata", None))
        if origin is not None:
            # Log times become the flight's real time (Foxglove shows the day it flew).
            md["flight"]["time_origin_ns"] = origin
    md.update(jsonable(extra))
    return md


# ------------------------------------------------------------------ writer


def _log_time(step: Step, seq: int, origin_ns: int = 0) -> int:
    t = float(step.timestamp)
    if not math.isfinite(t) or t < 0:
        raise RecordingError(
            f"recording: frame {step.frame} ({step.name}) has timestamp {t}; MCAP log time must "
            "be a finite, non-negative number of seconds"
        )
    ns = origin_ns + round(t * 1e9)
    if ns >= 2**64:
        raise RecordingError(
            f"recording: frame {step.frame} ({step.name}) has timestamp {t:g} s, past MCAP's "
            "unsigned 64-bit nanoseconds (year 2554); was it given in ms or ns?"
        )
    return ns


def _quat_from_heading(heading: float | None) -> tuple[float, float, float, float]:
    if heading is None or not math.isfinite(heading):
        return 0.0, 0.0, 0.0, 1.0
    # Heading is clockwise from north; ENU yaw is counter-clockwise from east.
    yaw = math.radians(90.0 - float(heading))
    return 0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)


def _estimate_heading(step: Step, prior: float | None) -> float | None:
    """The heading the fix found (``extras["heading_deg"]``) when it is valid, else the prior."""
    fix = step.fix
    h = (fix.extras or {}).get("heading_deg") if fix is not None and fix.valid else None
    if isinstance(h, (int, float)) and math.isfinite(h):
        return float(h)
    return prior


class RunWriter:
    """Writes one run to an MCAP file; use as a context manager.

    ``metadata``: JSON-able dict (see :func:`run_metadata`); keys ``seed``, ``fuser``
    (``{"name", "params"}``) and ``init_sigma_m`` let :func:`read_run` replay fusion;
    ``flight.crs`` (any CRS pyproj knows) turns on the ``LocationFix`` topics;
    ``flight.time_origin_ns`` (Unix ns of the flight's time 0) makes log times real times;
    ``local_origin`` (map metres) fixes the origin of the ``PoseInFrame`` topics (default: the
    first frame's truth, or its estimate, rounded to the metre). Package versions are added.
    ``image_every`` / ``image_max_side`` / ``jpeg_quality`` decimate the camera topic
    (``image_every=0`` logs no image); ``max_particles`` caps the particle subsample of
    ``/fusion/state`` (0: none).
    """

    def __init__(
        self,
        path: str | Path,
        *,
        metadata: dict[str, Any],
        chunk_size: int = 256 * 1024,
        image_every: int = 1,
        image_max_side: int = 360,
        jpeg_quality: int = 80,
        max_particles: int = 0,
        flush_every: int = 1,
    ) -> None:
        if not isinstance(metadata, dict):
            raise RecordingError(f"recording {path}: metadata must be a dict")
        if (
            chunk_size < 1
            or image_every < 0
            or image_max_side < 8
            or max_particles < 0
            or flush_every < 0
        ):
            raise RecordingError(
                f"recording {path}: need chunk_size >= 1, image_every >= 0, "
                "image_max_side >= 8, max_particles >= 0"
            )
        self.path = Path(path)
        self.metadata = {**jsonable(metadata), "versions": package_versions()}
        self.chunk_size = int(chunk_size)
        self.image_every = int(image_every)
        self.image_max_side = int(image_max_side)
        self.jpeg_quality = int(jpeg_quality)
        self.max_particles = int(max_particles)
        fl = self.metadata.get("flight") or {}
        try:
            self._to_wgs84 = wgs84_transform(fl.get("crs"))
        except GeoreferenceError as exc:
            # A CRS pyproj does not know only costs the map topics, not the run.
            warnings.warn(f"recording {path}: no LocationFix topics: {exc}", RecordingWarning,
                          stacklevel=2)  # fmt: skip
            self._to_wgs84 = None
        self._t0_ns = int(fl.get("time_origin_ns") or 0)
        self.flush_every = int(flush_every)
        self._out: safeio.AtomicOutput | None = None
        self.kept: Path | None = None
        origin = self.metadata.get("local_origin")
        self._origin = None if origin is None else np.asarray(origin, float).reshape(2)
        self._fh = None
        self._writer: Writer | None = None
        self._channels: dict[str, int] = {}
        self.n_frames = 0

    # context manager ------------------------------------------------------------
    def __enter__(self) -> RunWriter:
        self.open()
        return self

    def __exit__(self, exc_type: Any, *exc: Any) -> None:
        interrupted = exc_type is not None and issubclass(
            exc_type, KeyboardInterrupt | safeio.Interrupted | safeio.Terminated
        )
        if exc_type is None or interrupted:
            self.close(partial=interrupted or safeio.interrupt_signal() is not None)
            return
        # The run failed: a complete-looking log of part of it would replay as if it were the
        # whole flight, so the temporary file goes and what was at ``path`` stays.
        try:
            self._finish_writer()
        except OSError:
            pass  # the disk that refused a message refuses the summary too; reported below
        finally:
            if self._out is not None:
                self._out.discard()
                self._out = None
        err = exc[0] if exc else None
        if isinstance(err, OSError) and err.filename is None:
            # A failed write (disk full...) names no file by itself.
            raise RecordingError(
                f"recording {self.path}: {err.strerror or err}; the file was not written"
                + (" (what was there is untouched)" if self.path.exists() else ""),
                path=self.path,
            ) from err

    def open(self) -> None:
        try:
            self._out = safeio.AtomicOutput(self.path)
            self._fh = open(self._out.tmp, "wb")
        except OSError as exc:
            if self._out is not None:
                self._out.discard()
                self._out = None
            raise RecordingError(f"recording: cannot write {self.path}: {exc}") from exc
        self._writer = Writer(
            self._fh, chunk_size=self.chunk_size, compression=CompressionType.ZSTD
        )
        self._writer.start(profile="", library="mlauvv")
        self._write_header()
        self._register(self.TOPICS)
        self._fh.flush()

    TOPICS: tuple[T.JsonTopic | T.ProtoTopic, ...] = T.JSON_TOPICS + T.PROTO_TOPICS
    """The channels a run file has; every schema among them is written once."""

    def _write_header(self) -> None:
        data = {"format": T.RUN_FORMAT, "version": str(T.RUN_VERSION)}
        data.update({k: json.dumps(v, sort_keys=True) for k, v in self.metadata.items()})
        data[METADATA_HASH_KEY] = metadata_hash(data)
        self._writer.add_metadata(T.METADATA_NAME, data)

    def _register(self, topics) -> None:
        from mcap_protobuf.schema import build_file_descriptor_set

        schemas: dict[tuple[str, str], int] = {}
        for t in topics:
            if isinstance(t, T.JsonTopic):
                key, data, enc = (t.schema_name, "jsonschema"), t.schema_bytes, "json"
            else:
                name = t.message_type.DESCRIPTOR.full_name
                key, enc = (name, "protobuf"), "protobuf"
                data = build_file_descriptor_set(t.message_type).SerializeToString()
            if key not in schemas:  # one schema record per message type, shared by its channels
                schemas[key] = self._writer.register_schema(key[0], key[1], data)
            self._channels[t.topic] = self._writer.register_channel(t.topic, enc, schemas[key])
        # Channel records live in the first chunk; this copy outside any chunk lets a reader
        # use later chunks when that one is damaged.
        self._writer.add_metadata(
            CHANNELS_METADATA, {topic: str(cid) for topic, cid in self._channels.items()}
        )

    def _finish_writer(self) -> None:
        try:
            if self._writer is not None:
                self._writer.finish()
        finally:
            self._writer = None
            if self._fh is not None:
                self._fh.close()
                self._fh = None

    def close(self, *, partial: bool = False) -> None:
        """Finish the file (summary and footer) and move it into place.

        ``partial``: the run was interrupted; see :meth:`safeio.AtomicOutput.keep`.
        """
        try:
            self._finish_writer()
        except BaseException:
            if self._out is not None:
                self._out.discard()
                self._out = None
            raise
        if self._out is not None:
            self.kept = self._out.keep() if partial else self._out.commit()
            self._out = None

    # messages ------------------------------------------------------------------
    def _json(self, topic: str, t_ns: int, payload: dict[str, Any]) -> None:
        data = json.dumps(payload, allow_nan=False).encode()
        self._writer.add_message(self._channels[topic], t_ns, data, t_ns)

    def _proto(self, topic: str, t_ns: int, msg: Any) -> None:
        self._writer.add_message(self._channels[topic], t_ns, msg.SerializeToString(), t_ns)

    def write_step(
        self,
        index: int,
        frame: Frame | FrameRecord | None,
        step: Step,
        *,
        fuser: Any = None,
        start: Any = None,
    ) -> None:
        """Log one navigator :class:`Step` (``index``: 0, 1, ... in flying order).

        ``frame`` (a Frame, or only its record) adds altitude, heading and label, and the image
        when it is a Frame (else ``step.image`` if the navigator kept it). ``fuser``: the
        fuser after the step, for the particle subsample. ``start`` (index 0 only): the
        position the fuser was initialised at (``navigator.start_``), if not the first truth.
        """
        if self._writer is None:
            raise RecordingError(f"recording {self.path}: write_step outside 'with RunWriter'")
        if index != self.n_frames:
            raise RecordingError(
                f"recording {self.path}: step index {index} out of order (expected {self.n_frames})"
            )
        t_ns = _log_time(step, index, self._t0_ns)
        rec = frame.record if isinstance(frame, Frame) else frame
        if index == 0:
            self._write_start(step, start)
        self._json(
            T.FRAME.topic,
            t_ns,
            {
                "frame": int(step.frame),
                "seq": index,
                "name": step.name,
                "timestamp": float(step.timestamp),
                "altitude": None if rec is None else _num(rec.altitude),
                "heading": None if rec is None or rec.heading is None else _num(rec.heading),
                "label": None if rec is None else rec.label,
                "truth": _vec(step.truth),
                "stage_ms": jsonable(step.stage_ms),
            },
        )
        self._write_decision(step, index, t_ns)
        if step.vo is not None:
            vo = encode_measurement(step.vo, step.frame, index)
            raw = getattr(step, "vo_raw", None)
            # When the navigator coasts, ``vo`` is its substitute; the plugin's output rides along.
            vo["raw"] = None if raw is None else encode_measurement(raw, step.frame, index)
            self._json(T.VO.topic, t_ns, vo)
        self._json(T.FIX.topic, t_ns, encode_measurement(step.fix, step.frame, index))
        for f in step.faults:
            self._json(T.FAULT.topic, t_ns, {"seq": index, **jsonable(asdict(f))})
        self._write_proto(step, rec, frame, t_ns)
        # /fusion/state goes last: a frame whose fusion message was read is complete.
        self._json(T.FUSION.topic, t_ns, self._fusion_payload(step, index, fuser))
        self.n_frames += 1
        if self.flush_every and self.n_frames % self.flush_every == 0:
            # Ends the chunk: a run killed now reads back up to this frame (mcap >= 1.2).
            getattr(self._writer, "flush", self._fh.flush)()
        self._fh.flush()

    def _write_start(self, step: Step, start: Any) -> None:
        s = step.truth if start is None else np.asarray(start, float).reshape(2)
        if self._origin is None:
            base = step.truth if step.truth is not None else step.estimate
            self._origin = np.round(np.asarray(base, float))
        self._writer.add_metadata(
            START_METADATA,
            {"start": json.dumps(_vec(s)), "local_origin": json.dumps(_vec(self._origin))},
        )

    def _write_decision(self, step: Step, index: int, t_ns: int) -> None:
        c = step.choice
        feats: dict[str, Any] = {}
        if c.features is not None:
            vals = np.asarray(c.features, float).reshape(-1)
            names = list(c.feature_names) or [f"f{i}" for i in range(vals.size)]
            if len(names) != vals.size:
                names = [f"f{i}" for i in range(vals.size)]
            feats = {n: _num(v) for n, v in zip(names, vals, strict=True)}
        self._json(
            T.DECISION.topic,
            t_ns,
            {
                "frame": int(step.frame),
                "seq": index,
                "pipeline": c.pipeline,
                "features": feats,
                "feature_order": list(feats),
                "probabilities": {k: _num(v) for k, v in c.probabilities.items()},
                "runtime_ms": _num(c.runtime_ms),
            },
        )

    def _fusion_payload(self, step: Step, index: int, fuser: Any) -> dict[str, Any]:
        cov = np.asarray(step.covariance, float)
        out: dict[str, Any] = {
            "frame": int(step.frame),
            "seq": index,
            "mean": _vec(step.estimate),
            "covariance": _mat(cov),
            "prediction": _vec(step.prediction),
            "ess": _num(step.ess),
            "status": step.fusion_status,
            # Derived scalars, so that Foxglove plots error and uncertainty without arithmetic.
            "error_m": None
            if step.truth is None or not np.isfinite(step.truth).all()
            else _num(np.hypot(*(np.asarray(step.estimate, float) - step.truth))),
            "sigma_m": _num(np.sqrt(max(np.trace(cov), 0.0) / 2))
            if np.isfinite(cov).all()
            else None,
        }
        if fuser is not None and hasattr(fuser, "summary"):
            s = fuser.summary(max_particles=self.max_particles)
            for k in ("n_particles", "ellipse95", "particles", "log_weights", "q"):
                if k in s:
                    out[k] = jsonable(s[k])
        return out

    def _write_proto(self, step: Step, rec, frame, t_ns: int) -> None:
        from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
        from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix
        from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
        from google.protobuf.timestamp_pb2 import Timestamp

        stamp = Timestamp(seconds=t_ns // 1_000_000_000, nanos=t_ns % 1_000_000_000)
        image = frame.image if isinstance(frame, Frame) else step.image
        if image is not None and self.image_every and self.n_frames % self.image_every == 0:
            jpeg = self._jpeg(image)
            self._proto(
                T.IMAGE.topic,
                t_ns,
                CompressedImage(timestamp=stamp, frame_id="camera", data=jpeg, format="jpeg"),
            )
        prior = None if rec is None else rec.heading
        for pos, cov, fix_t, pose_t, heading in (
            (step.truth, None, T.TRUTH_FIX, T.TRUTH_POSE, prior),
            (step.estimate, step.covariance, T.ESTIMATE_FIX, T.ESTIMATE_POSE,
             _estimate_heading(step, prior)),
        ):  # fmt: skip
            if pos is None or not np.isfinite(pos).all():
                continue
            x, y = (np.asarray(pos, float) - self._origin).tolist()
            qx, qy, qz, qw = _quat_from_heading(heading)
            pose = PoseInFrame(timestamp=stamp, frame_id=T.LOCAL_FRAME)
            pose.pose.position.x, pose.pose.position.y = x, y
            o = pose.pose.orientation
            o.x, o.y, o.z, o.w = qx, qy, qz, qw
            self._proto(pose_t.topic, t_ns, pose)
            if self._to_wgs84 is not None:
                lon, lat = self._to_wgs84(pos[0], pos[1])
                loc = LocationFix(
                    timestamp=stamp, frame_id=T.LOCAL_FRAME, latitude=float(lat),
                    longitude=float(lon), altitude=0.0,
                )  # fmt: skip
                if heading is not None and math.isfinite(heading):
                    loc.heading = math.radians(
                        float(heading) % 360.0
                    )  # radians clockwise from north
                if cov is not None and np.isfinite(cov).all():
                    c = np.zeros((3, 3))
                    c[:2, :2] = cov  # grid axes ~ east/north (meridian convergence ignored)
                    loc.position_covariance.extend(c.ravel().tolist())
                    loc.position_covariance_type = LocationFix.PositionCovarianceType.KNOWN
                self._proto(fix_t.topic, t_ns, loc)

    def _jpeg(self, image: np.ndarray) -> bytes:
        import cv2

        h, w = image.shape[:2]
        f = min(1.0, self.image_max_side / max(h, w))
        if f < 1.0:
            image = cv2.resize(image, None, fx=f, fy=f, interpolation=cv2.INTER_AREA)
        ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality])
        if not ok:
            raise RecordingError(f"recording {self.path}: JPEG encoding failed")
        return buf.tobytes()
