"""MCAP run files: :class:`RunWriter` records a flight frame by frame, :func:`read_run` reads it.

Topics and schemas are in :mod:`mlauvv.framework.topics`. The writer puts the ``mlauvv``
metadata record first, so a file killed midway still says what it is; messages go into
compressed chunks of about ``chunk_size`` bytes and the file is flushed after every frame, so
such a file reads back up to its last complete chunk (with a warning). Every number that a
measurement or the fuser's belief holds is written as JSON with Python's shortest round-trip
float repr, so :func:`read_run` rebuilds the :class:`~mlauvv.framework.types.Measurement`
objects bit for bit and replaying them reproduces the logged estimates exactly.
"""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import asdict, dataclass, field, is_dataclass
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Any

import numpy as np
from mcap.records import Channel, Footer, Message, Metadata
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from mlauvv.errors import DataError, RecordingError
from mlauvv.framework import topics as T
from mlauvv.framework.navigator import Choice, Fault, Step
from mlauvv.framework.types import Frame, FrameRecord, Measurement

MCAP_MAGIC = b"\x89MCAP0\r\n"
START_METADATA = "mlauvv.start"
PACKAGES = ("mlauvv", "numpy", "opencv-python-headless", "scikit-learn", "mcap", "protobuf")


class RecordingWarning(UserWarning):
    """A run file was read only in part (truncated or corrupt after some frames)."""


# ------------------------------------------------------------------ JSON encoding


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
        "position": _vec(m.position),
        "covariance": _mat(m.covariance),
        "confidence": _num(m.confidence),
        "runtime_ms": _num(m.runtime_ms),
        "fused": True,  # the navigator hands this very measurement (gated ones invalid) to the fuser
        "extras": jsonable(m.extras),
    }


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
    )


def package_versions() -> dict[str, str]:
    out = {}
    for p in PACKAGES:
        try:
            out[p] = importlib_metadata.version(p)
        except importlib_metadata.PackageNotFoundError:
            out[p] = "not installed"
    return out


def run_metadata(navigator: Any, flight: Any = None, *, seed: int, **extra: Any) -> dict:
    """The metadata a replay needs, read off a :class:`~mlauvv.framework.navigator.Navigator`.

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
    md.update(jsonable(extra))
    return md


# ------------------------------------------------------------------ writer


def _log_time(step: Step, seq: int) -> int:
    t = float(step.timestamp)
    if not math.isfinite(t) or t < 0:
        raise RecordingError(
            f"recording: frame {step.frame} ({step.name}) has timestamp {t}; MCAP log time must "
            "be a finite, non-negative number of seconds"
        )
    return round(t * 1e9)


def _quat_from_heading(heading: float | None) -> tuple[float, float, float, float]:
    if heading is None or not math.isfinite(heading):
        return 0.0, 0.0, 0.0, 1.0
    # Heading is clockwise from north; ENU yaw is counter-clockwise from east.
    yaw = math.radians(90.0 - float(heading))
    return 0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)


class RunWriter:
    """Writes one run to an MCAP file; use as a context manager.

    ``metadata``: JSON-able dict (see :func:`run_metadata`); keys ``seed``, ``fuser``
    (``{"name", "params"}``) and ``init_sigma_m`` let :func:`read_run` replay fusion;
    ``flight.crs`` (a WGS84/UTM ``EPSG:326zz``/``327zz``) turns on the ``LocationFix`` topics;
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
    ) -> None:
        if not isinstance(metadata, dict):
            raise RecordingError(f"recording {path}: metadata must be a dict")
        if chunk_size < 1 or image_every < 0 or image_max_side < 8 or max_particles < 0:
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
        crs = (self.metadata.get("flight") or {}).get("crs")
        from mlauvv.framework.latlon import parse_utm_crs

        self._utm = parse_utm_crs(crs)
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

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def open(self) -> None:
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = open(self.path, "wb")
        except OSError as exc:
            raise RecordingError(f"recording: cannot write {self.path}: {exc}") from exc
        self._writer = Writer(
            self._fh, chunk_size=self.chunk_size, compression=CompressionType.ZSTD
        )
        self._writer.start(profile="", library="mlauvv")
        data = {"format": T.RUN_FORMAT, "version": str(T.RUN_VERSION)}
        data.update({k: json.dumps(v, sort_keys=True) for k, v in self.metadata.items()})
        self._writer.add_metadata(T.METADATA_NAME, data)
        for t in T.JSON_TOPICS:
            sid = self._writer.register_schema(t.schema_name, "jsonschema", t.schema_bytes)
            self._channels[t.topic] = self._writer.register_channel(t.topic, "json", sid)
        from mcap_protobuf.schema import build_file_descriptor_set

        for p in T.PROTO_TOPICS:
            fds = build_file_descriptor_set(p.message_type).SerializeToString()
            name = p.message_type.DESCRIPTOR.full_name
            sid = self._writer.register_schema(name, "protobuf", fds)
            self._channels[p.topic] = self._writer.register_channel(p.topic, "protobuf", sid)
        self._fh.flush()

    def close(self) -> None:
        if self._writer is not None:
            self._writer.finish()
            self._writer = None
        if self._fh is not None:
            self._fh.close()
            self._fh = None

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
        t_ns = _log_time(step, index)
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
            self._json(T.VO.topic, t_ns, encode_measurement(step.vo, step.frame, index))
        self._json(T.FIX.topic, t_ns, encode_measurement(step.fix, step.frame, index))
        for f in step.faults:
            self._json(T.FAULT.topic, t_ns, {"seq": index, **jsonable(asdict(f))})
        self._write_proto(step, rec, frame, t_ns)
        # /fusion/state goes last: a frame whose fusion message was read is complete.
        self._json(T.FUSION.topic, t_ns, self._fusion_payload(step, index, fuser))
        self.n_frames += 1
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
        heading = None if rec is None else rec.heading
        qx, qy, qz, qw = _quat_from_heading(heading)
        for pos, cov, fix_t, pose_t in (
            (step.truth, None, T.TRUTH_FIX, T.TRUTH_POSE),
            (step.estimate, step.covariance, T.ESTIMATE_FIX, T.ESTIMATE_POSE),
        ):
            if pos is None or not np.isfinite(pos).all():
                continue
            x, y = (np.asarray(pos, float) - self._origin).tolist()
            pose = PoseInFrame(timestamp=stamp, frame_id=T.LOCAL_FRAME)
            pose.pose.position.x, pose.pose.position.y = x, y
            o = pose.pose.orientation
            o.x, o.y, o.z, o.w = qx, qy, qz, qw
            self._proto(pose_t.topic, t_ns, pose)
            if self._utm is not None:
                from mlauvv.framework.latlon import utm_to_latlon

                lat, lon = utm_to_latlon(pos[0], pos[1], zone=self._utm[0], north=self._utm[1])
                loc = LocationFix(
                    timestamp=stamp, frame_id=T.LOCAL_FRAME, latitude=float(lat),
                    longitude=float(lon), altitude=0.0,
                )  # fmt: skip
                if cov is not None and np.isfinite(cov).all():
                    c = np.zeros((3, 3))
                    c[:2, :2] = cov  # UTM grid axes ~ east/north (meridian convergence ignored)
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


# ------------------------------------------------------------------ reader


@dataclass
class RunData:
    """A run read back: metadata and per-frame arrays/measurements in flying order."""

    path: Path
    metadata: dict[str, Any]
    start: np.ndarray | None
    local_origin: np.ndarray | None
    frames: list[int] = field(default_factory=list)
    names: list[str] = field(default_factory=list)
    timestamps: np.ndarray = field(default_factory=lambda: np.zeros(0))
    truth: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    estimate: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    covariance: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 2)))
    prediction: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    ess: np.ndarray = field(default_factory=lambda: np.zeros(0))
    status: list[str] = field(default_factory=list)
    fixes: list[Measurement] = field(default_factory=list)
    vo: list[Measurement | None] = field(default_factory=list)
    choices: list[Choice] = field(default_factory=list)
    faults: list[Fault] = field(default_factory=list)
    stage_ms: list[dict[str, float]] = field(default_factory=list)
    fusion: list[dict[str, Any]] = field(default_factory=list)
    truncated: bool = False

    def __len__(self) -> int:
        return len(self.frames)

    @property
    def seed(self) -> int:
        return int(self.metadata.get("seed", 0))

    @property
    def fuser_name(self) -> str:
        return str((self.metadata.get("fuser") or {}).get("name", "nextpf"))

    @property
    def fuser_params(self) -> dict[str, Any]:
        return dict((self.metadata.get("fuser") or {}).get("params") or {})

    @property
    def init_sigma_m(self) -> float:
        return float(self.metadata.get("init_sigma_m", 5.0))

    def steps(self):
        """The run as navigator :class:`Step` objects (no images)."""
        faults: dict[int, list[Fault]] = {}
        for f in self.faults:
            faults.setdefault(f.frame, []).append(f)
        for i in range(len(self)):
            yield Step(
                frame=self.frames[i],
                name=self.names[i],
                timestamp=float(self.timestamps[i]),
                truth=None if not np.isfinite(self.truth[i]).all() else self.truth[i].copy(),
                choice=self.choices[i],
                fix=self.fixes[i],
                vo=self.vo[i],
                prediction=self.prediction[i].copy(),
                estimate=self.estimate[i].copy(),
                covariance=self.covariance[i].copy(),
                ess=float(self.ess[i]),
                fusion_status=self.status[i],
                stage_ms=dict(self.stage_ms[i]),
                faults=faults.get(self.frames[i], []),
            )

    def flight_log(self):
        """A :class:`~mlauvv.framework.flyrun.FlightLog` as ``fly`` would have kept it."""
        from mlauvv.framework.flyrun import FlightLog

        log = FlightLog()
        for s in self.steps():
            log.add(s)
        log.start = None if self.start is None else self.start.copy()
        return log


def refuse_run(
    run: RunData,
    *,
    fuser: str | None = None,
    params: dict[str, Any] | None = None,
    seed: int | None = None,
) -> np.ndarray:
    """Fuse the logged measurements again: ``(N, 2)`` estimates.

    Defaults are the logged fuser, parameters and seed, which reproduce ``run.estimate``
    exactly; ``params`` override single parameters of the logged ones (when ``fuser`` names
    another fuser, only ``params`` are used).
    """
    from mlauvv.framework.flyrun import refuse

    if len(run) == 0:
        raise DataError(f"replay {run.path}: the run has no complete frame to replay")
    if run.start is None:
        raise RecordingError(f"replay {run.path}: the run records no start position")
    name = fuser or run.fuser_name
    base = run.fuser_params if name == run.fuser_name else {}
    return refuse(
        run.flight_log(),
        fuser=name,
        params={**base, **(params or {})},
        seed=run.seed if seed is None else int(seed),
        init_sigma_m=run.init_sigma_m,
    )


def _records(path: Path):
    """``(records, complete, error)``: every record read before the end or the first fault."""
    out, error, complete = [], "", False
    with open(path, "rb") as fh:
        try:
            for rec in StreamReader(fh, validate_crcs=True).records:
                out.append(rec)
                if isinstance(rec, Footer):
                    complete = True
        # A killed run ends anywhere: inside a record, a chunk (CRC/zstd fails) or the footer.
        # Whatever the reader raised, everything before it is good.
        except Exception as exc:
            error = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    return out, complete and not error, error


def read_run(path: str | Path) -> RunData:
    """Read an mlauvv run file (see :class:`RunWriter`).

    A truncated or partly corrupt file yields the frames before the damage with a
    :class:`RecordingWarning` naming the file and the count; a file that is not MCAP, or an
    MCAP without the ``mlauvv`` metadata record, raises :class:`RecordingError`.
    """
    p = Path(path)
    try:
        with open(p, "rb") as fh:
            head = fh.read(len(MCAP_MAGIC))
    except OSError as exc:
        raise RecordingError(f"replay: cannot read {p}: {exc}", path=p) from exc
    if head != MCAP_MAGIC:
        raise RecordingError(f"{p}: not an MCAP file (bad magic bytes)", path=p)
    records, complete, error = _records(p)
    meta: dict[str, Any] | None = None
    start_md: dict[str, str] = {}
    topics: dict[int, str] = {}
    by_topic: dict[str, list[dict]] = {t.topic: [] for t in T.JSON_TOPICS}
    for rec in records:
        if isinstance(rec, Metadata):
            if rec.name == T.METADATA_NAME and rec.metadata.get("format") == T.RUN_FORMAT:
                meta = dict(rec.metadata)
            elif rec.name == START_METADATA:
                start_md = dict(rec.metadata)
        elif isinstance(rec, Channel):
            topics[rec.id] = rec.topic
        elif isinstance(rec, Message):
            topic = topics.get(rec.channel_id)
            if topic in by_topic:
                by_topic[topic].append(json.loads(rec.data))
    if meta is None and error:
        raise RecordingError(
            f"{p}: truncated or corrupt before its '{T.METADATA_NAME}' run metadata ({error}); "
            "nothing can be recovered",
            path=p,
        )
    if meta is None:
        raise RecordingError(
            f"{p}: an MCAP file but not an mlauvv run (no '{T.METADATA_NAME}' metadata record "
            f"with format {T.RUN_FORMAT!r})",
            path=p,
        )
    version = int(meta.pop("version", "0"))
    if version > T.RUN_VERSION:
        raise RecordingError(f"{p}: run format version {version} is newer than this mlauvv's "
                             f"({T.RUN_VERSION}); upgrade mlauvv", path=p)  # fmt: skip
    meta.pop("format", None)
    try:
        md = {k: json.loads(v) for k, v in meta.items()}
    except json.JSONDecodeError as exc:
        raise RecordingError(f"{p}: run metadata is not valid JSON: {exc}", path=p) from exc
    run = _assemble(p, md, start_md, by_topic)
    if not complete:
        run.truncated = True
        warnings.warn(
            f"{p}: truncated or damaged MCAP ({error or 'no footer'}); recovered "
            f"{len(run)} complete frames",
            RecordingWarning,
            stacklevel=2,
        )
    return run


def _assemble(p: Path, md: dict, start_md: dict, by_topic: dict[str, list[dict]]) -> RunData:
    def index(topic: str) -> dict[int, dict]:
        return {int(m["seq"]): m for m in by_topic[topic]}

    fr, fus, fix, vo, dec = (index(t.topic) for t in (T.FRAME, T.FUSION, T.FIX, T.VO, T.DECISION))
    n = 0
    while n in fus and n in fr and n in fix and n in dec:
        n += 1
    start = _unvec(json.loads(start_md["start"])) if "start" in start_md else None
    origin = start_md.get("local_origin")
    run = RunData(p, md, start, None if origin is None else _unvec(json.loads(origin)))
    run.frames = [int(fr[i]["frame"]) for i in range(n)]
    run.names = [str(fr[i].get("name", "")) for i in range(n)]
    run.timestamps = np.array([float(fr[i]["timestamp"]) for i in range(n)], dtype=float)
    nan2 = [None, None]
    run.truth = np.array([_unvec(fr[i]["truth"] or nan2) for i in range(n)]).reshape(n, 2)
    run.estimate = np.array([_unvec(fus[i]["mean"]) for i in range(n)]).reshape(n, 2)
    run.covariance = np.array([_unmat(fus[i]["covariance"]) for i in range(n)]).reshape(n, 2, 2)
    run.prediction = np.array(
        [_unvec(fus[i].get("prediction") or fus[i]["mean"]) for i in range(n)]
    ).reshape(n, 2)
    run.ess = np.array([_unnum(fus[i].get("ess")) for i in range(n)], dtype=float)
    run.status = [str(fus[i].get("status", "")) for i in range(n)]
    run.fusion = [fus[i] for i in range(n)]
    run.fixes = [decode_measurement(fix[i]) for i in range(n)]
    run.vo = [decode_measurement(vo[i]) if i in vo else None for i in range(n)]
    run.stage_ms = [dict(fr[i].get("stage_ms") or {}) for i in range(n)]
    for i in range(n):
        d = dec[i]
        names = tuple(d.get("feature_order") or d.get("features") or ())
        feats = d.get("features") or {}
        run.choices.append(
            Choice(
                pipeline=str(d["pipeline"]),
                features=np.array([_unnum(feats[k]) for k in names]) if names else None,
                feature_names=names,
                probabilities={k: _unnum(v) for k, v in (d.get("probabilities") or {}).items()},
                runtime_ms=_unnum(d.get("runtime_ms")),
            )
        )
    run.faults = [
        Fault(int(f["frame"]), str(f["stage"]), str(f.get("plugin", "")), str(f["error"]))
        for f in by_topic[T.FAULT.topic]
        if int(f.get("seq", 0)) < n
    ]
    if run.start is None and n:
        # The navigator's default start is the first frame's truth.
        run.start = run.truth[0].copy() if np.isfinite(run.truth[0]).all() else None
    return run
