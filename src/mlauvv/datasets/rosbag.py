"""ROS 2 (and ROS 1) bags as flights, read with the ``rosbags`` library (pure Python).

A bag is a rosbag2 folder (``metadata.yaml`` beside ``.mcap`` or ``.db3`` files), a single
``.mcap`` or ``.db3`` file, or a ROS 1 ``.bag``. :func:`bag_topics` lists its topics,
:func:`choose_topics` picks the camera (``sensor_msgs/msg/Image`` or ``CompressedImage``),
GNSS (``NavSatFix``), camera-info and attitude (``QuaternionStamped``, ``Imu``,
``PoseStamped``, ``Odometry``) topics, and :class:`BagFrames` decodes one frame at a time
from the bag, so a flight folder can point at a bag without extracting it (``[frames] bag``,
see :mod:`.manifest`). Frames are addressed by their log time (ns), which is unique per topic
in every bag this module writes or has met; the frame list is the camera topic in log-time order.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mlauvv.datasets.rosbag_image import decode_image
from mlauvv.errors import DataError, ImageReadError, InputError

IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
GNSS_TYPES = ("sensor_msgs/msg/NavSatFix",)
INFO_TYPES = ("sensor_msgs/msg/CameraInfo",)
ATTITUDE_TYPES = (
    "geometry_msgs/msg/QuaternionStamped",
    "sensor_msgs/msg/Imu",
    "geometry_msgs/msg/PoseStamped",
    "nav_msgs/msg/Odometry",
)
ROLES = {"image": IMAGE_TYPES, "gnss": GNSS_TYPES, "info": INFO_TYPES, "attitude": ATTITUDE_TYPES}
_MCAP_MAGIC = b"\x89MCAP0\r\n"
_SQLITE_MAGIC = b"SQLite format 3\x00"
_ROS1_MAGIC = b"#ROSBAG V2.0"


def bag_kind(path: str | Path) -> str | None:
    """``"mcap"``, ``"sqlite3"``, ``"ros1"`` when ``path`` is a bag (file or rosbag2 folder), else None.

    An MCAP written by ``mlauvv`` itself (a run log) is not a bag: its profile is not ``ros2``/``ros1``.
    """
    p = Path(path).expanduser()
    if p.is_dir():
        meta = p / "metadata.yaml"
        if not meta.is_file():
            return None
        try:
            text = meta.read_text(encoding="utf-8", errors="replace")
        except OSError:
            return None
        return "sqlite3" if "sqlite3" in text else "mcap"
    try:
        with open(p, "rb") as fh:
            head = fh.read(64)
    except OSError:
        return None
    if head.startswith(_SQLITE_MAGIC):
        return "sqlite3"
    if head.startswith(_ROS1_MAGIC):
        return "ros1"
    if head.startswith(_MCAP_MAGIC):
        # The header record follows the magic: op 0x01, u64 length, profile string.
        if len(head) > 17 and head[8] == 0x01:
            n = int.from_bytes(head[17:21], "little")
            profile = head[21 : 21 + n].decode("utf-8", "replace")
            return "mcap" if profile in ("ros2", "ros1") else None
    return None


def bag_hint(path: Path) -> str | None:
    """The message telling a user that ``path`` is a bag and how to import it (None: not a bag)."""
    kind = bag_kind(path)
    if kind is None:
        return None
    what = "a ROS 1 bag" if kind == "ros1" else f"a ROS 2 bag ({kind} storage)"
    return (
        f"{path} is {what}, not a flight folder; import it with `mlauvv flight import {path}` "
        "(add --reference IMAGE for the map to match against)"
    )


def open_reader(path: str | Path) -> Any:
    """An open-able ``rosbags`` AnyReader on ``path`` (a bag file or rosbag2 folder)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    p = Path(path).expanduser()
    if bag_kind(p) is None:
        raise DataError(f"{p} is not a ROS bag (rosbag2 folder, .mcap, .db3 or .bag)", path=p)
    # Bags without embedded definitions (sqlite3) use the standard message types.
    return AnyReader([p], default_typestore=get_typestore(Stores.LATEST))


@dataclass(frozen=True)
class BagTopic:
    name: str
    msgtype: str
    count: int


def bag_topics(path: str | Path) -> list[BagTopic]:
    """Every topic of the bag with its message type and count, sorted by name."""
    p = Path(path)
    try:
        with open_reader(p) as r:
            return [
                BagTopic(n, t.msgtype or "?", int(t.msgcount)) for n, t in sorted(r.topics.items())
            ]
    except DataError:
        raise
    except Exception as exc:  # rosbags raises its own errors (and yaml/sqlite ones) on bad bags
        raise DataError(f"cannot read ROS bag {p}: {exc}", path=p) from exc


def choose_topics(
    topics: list[BagTopic], given: dict[str, str | None], *, path: Path
) -> dict[str, str | None]:
    """``{"image", "gnss", "info", "attitude"} -> topic`` (None where the bag has none).

    ``given`` names topics chosen by the user (checked against the bag and the role's types);
    otherwise the topic of the role's type with the most messages is taken. A bag without a
    camera or a GNSS topic is refused: there is nothing to fly or nothing to score against.
    """
    by_name = {t.name: t for t in topics}
    out: dict[str, str | None] = {}
    for role, types in ROLES.items():
        want = given.get(role)
        if want is not None:
            t = by_name.get(want)
            if t is None:
                raise InputError(
                    f"--{role}-topic {want!r}: no such topic in {path} (topics: "
                    f"{', '.join(by_name) or 'none'})"
                )
            if t.msgtype not in types:
                raise InputError(
                    f"--{role}-topic {want!r} is {t.msgtype}; expected one of {', '.join(types)}"
                )
            out[role] = want
            continue
        cands = [t for t in topics if t.msgtype in types and t.count > 0]
        out[role] = max(cands, key=lambda t: (t.count, t.name)).name if cands else None
    listing = "; ".join(f"{t.name} ({t.msgtype}, {t.count})" for t in topics) or "none"
    if out["image"] is None:
        raise DataError(
            f"{path}: no camera topic (sensor_msgs/msg/Image or CompressedImage) with messages; "
            f"topics: {listing}",
            path=path,
        )
    if out["gnss"] is None:
        raise DataError(
            f"{path}: no GNSS topic (sensor_msgs/msg/NavSatFix) with messages, so the frames have "
            f"no positions; topics: {listing}",
            path=path,
        )
    return out


def _stamp_ns(msg: Any, log_ns: int) -> int:
    h = getattr(msg, "header", None)
    if h is None:
        return log_ns
    ns = int(h.stamp.sec) * 1_000_000_000 + int(h.stamp.nanosec)
    return ns if ns > 0 else log_ns


def heading_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Heading (degrees clockwise from north) of an ENU orientation (REP 103: yaw from east, CCW)."""
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return (90.0 - math.degrees(yaw)) % 360.0


def _orientation(msg: Any) -> Any:
    for path in ("quaternion", "orientation", "pose.orientation", "pose.pose.orientation"):
        obj = msg
        for part in path.split("."):
            obj = getattr(obj, part, None)
        if obj is not None:
            return obj
    return None


@dataclass
class BagSeries:
    """What import needs from a bag, as arrays (times are header stamps in ns, log times for frames)."""

    frame_log_ns: np.ndarray
    frame_stamp_ns: np.ndarray
    frame_size: tuple[int, int]
    gray: bool
    gnss_ns: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    alt: np.ndarray
    attitude_ns: np.ndarray
    heading: np.ndarray
    camera_k: tuple[float, float, float, float] | None
    camera_size: tuple[int, int] | None


def read_series(
    path: str | Path,
    topics: dict[str, str | None],
    *,
    progress: Callable[[int, int], None] | None = None,
) -> BagSeries:
    """One pass over the chosen topics: frame times, fixes, headings and the camera matrix.

    Images are not decoded except the first (for its size and colour); fixes without a fix
    (``status.status < 0``) or with non-finite coordinates are left out.
    """
    p = Path(path)
    log_ns, stamp_ns = [], []
    g_ns, lat, lon, alt = [], [], [], []
    a_ns, heading = [], []
    k = size = None
    first = None
    try:
        with open_reader(p) as r:
            conns = [c for c in r.connections if c.topic in {v for v in topics.values() if v}]
            total = sum(c.msgcount for c in conns)
            for i, (c, t, raw) in enumerate(r.messages(connections=conns)):
                if c.topic == topics["image"]:
                    msg = r.deserialize(raw, c.msgtype)
                    if first is None:
                        first = decode_image(msg, c.msgtype, where=f"{p} {c.topic} at {t} ns")
                    log_ns.append(t)
                    stamp_ns.append(_stamp_ns(msg, t))
                elif c.topic == topics["gnss"]:
                    msg = r.deserialize(raw, c.msgtype)
                    ok = int(msg.status.status) >= 0 and math.isfinite(msg.latitude + msg.longitude)
                    if ok and not (abs(msg.latitude) <= 90.0 and abs(msg.longitude) <= 180.0):
                        # A fix that claims to be valid but lies off the globe is a broken
                        # driver or a unit mix-up (radians, 1e7 integers): interpolating it
                        # would put frames anywhere, so refuse rather than drop it silently.
                        raise DataError(
                            f"{p} {c.topic} at {t} ns: NavSatFix latitude {msg.latitude} / "
                            f"longitude {msg.longitude} is off the globe (degrees expected)",
                            path=p,
                        )
                    if ok:
                        g_ns.append(_stamp_ns(msg, t))
                        lat.append(float(msg.latitude))
                        lon.append(float(msg.longitude))
                        alt.append(float(msg.altitude))
                elif c.topic == topics.get("attitude"):
                    msg = r.deserialize(raw, c.msgtype)
                    q = _orientation(msg)
                    if q is not None and (q.x or q.y or q.z or q.w):
                        a_ns.append(_stamp_ns(msg, t))
                        heading.append(heading_from_quaternion(q.x, q.y, q.z, q.w))
                elif c.topic == topics.get("info") and k is None:
                    msg = r.deserialize(raw, c.msgtype)
                    # ROS 2 names the camera matrix k, ROS 1 K.
                    kk = [float(v) for v in (msg.k if hasattr(msg, "k") else msg.K)]
                    if kk[0] > 0 and kk[4] > 0:
                        k = (kk[0], kk[4], kk[2], kk[5])
                        size = (int(msg.width), int(msg.height))
                if progress is not None and i % 64 == 0:
                    progress(i, total)
    except (DataError, ImageReadError):
        raise
    except Exception as exc:
        raise DataError(f"cannot read ROS bag {p}: {exc}", path=p) from exc
    assert first is not None  # choose_topics refused a camera topic without messages
    order = np.argsort(np.asarray(log_ns, dtype=np.int64), kind="stable")
    log = np.asarray(log_ns, dtype=np.int64)[order]
    if np.any(np.diff(log) <= 0):
        raise DataError(
            f"{p}: two frames of {topics['image']} share a log time; frames are addressed by it",
            path=p,
        )
    g_order = np.argsort(np.asarray(g_ns, dtype=np.int64), kind="stable")
    a_order = np.argsort(np.asarray(a_ns, dtype=np.int64), kind="stable")
    return BagSeries(
        frame_log_ns=log,
        frame_stamp_ns=np.asarray(stamp_ns, dtype=np.int64)[order],
        frame_size=(first.shape[1], first.shape[0]),
        gray=first.ndim == 2,
        gnss_ns=np.asarray(g_ns, dtype=np.int64)[g_order],
        lat=np.asarray(lat, float)[g_order],
        lon=np.asarray(lon, float)[g_order],
        alt=np.asarray(alt, float)[g_order],
        attitude_ns=np.asarray(a_ns, dtype=np.int64)[a_order],
        heading=np.asarray(heading, float)[a_order],
        camera_k=k,
        camera_size=size,
    )


class BagFrames:
    """The frames of one camera topic, decoded on demand: a :class:`Flight` image loader.

    Called with a :class:`FrameRecord` whose ``source`` is :func:`frame_source` text, it reads
    the message logged at that time. The bag stays open between calls (opening parses its
    index) and is closed when this object is collected.
    """

    def __init__(self, path: str | Path, topic: str, *, gray: bool = False):
        self.path = Path(path)
        self.topic = topic
        self.gray = gray
        self._reader: Any = None
        self._conns: list[Any] = []

    def _open(self) -> Any:
        if self._reader is None:
            r = open_reader(self.path)
            try:
                r.open()
            except Exception as exc:
                raise DataError(f"cannot read ROS bag {self.path}: {exc}", path=self.path) from exc
            self._conns = [c for c in r.connections if c.topic == self.topic]
            if not self._conns:
                r.close()
                raise DataError(f"{self.path}: no topic {self.topic!r}", path=self.path)
            self._reader = r
            weakref.finalize(self, r.close)
        return self._reader

    def __call__(self, rec: Any) -> np.ndarray:
        return self.read(log_ns_of(rec.source), where=f"frame {rec.index}")

    def read(self, t: int, *, where: str = "frame") -> np.ndarray:
        r = self._open()
        where = f"{self.path} {self.topic} {where} (log time {t} ns)"
        try:
            found = next(iter(r.messages(connections=self._conns, start=t, stop=t + 1)), None)
            if found is None:
                raise ImageReadError(f"{where}: no such message in the bag", path=self.path)
            c, _, raw = found
            img = decode_image(r.deserialize(raw, c.msgtype), c.msgtype, where=where)
        except (DataError, ImageReadError):
            raise
        except Exception as exc:
            raise ImageReadError(f"{where}: {exc}", path=self.path) from exc
        return _to_gray(img) if self.gray else img


def _to_gray(img: np.ndarray) -> np.ndarray:
    import cv2

    return img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)


def frame_source(path: Path, topic: str, log_ns: int) -> str:
    """The ``FrameRecord.source`` text of a bag frame: ``BAG#TOPIC@LOG_NS``."""
    return f"{path}#{topic}@{int(log_ns)}"


def log_ns_of(source: str) -> int:
    """The log time in a :func:`frame_source` text."""
    try:
        return int(str(source).rsplit("@", 1)[1])
    except (IndexError, ValueError):
        raise ImageReadError(f"{source!r} does not name a bag frame (BAG#TOPIC@LOG_NS)") from None


__all__ = [
    "ATTITUDE_TYPES",
    "GNSS_TYPES",
    "IMAGE_TYPES",
    "INFO_TYPES",
    "BagFrames",
    "BagSeries",
    "BagTopic",
    "bag_hint",
    "bag_kind",
    "bag_topics",
    "choose_topics",
    "decode_image",
    "frame_source",
    "heading_from_quaternion",
    "log_ns_of",
    "open_reader",
    "read_series",
]
