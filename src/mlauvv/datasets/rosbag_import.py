"""A ROS bag as a flight folder: ``mlauvv flight import BAG`` (:func:`import_bag`) and loading.

Import writes a ``flight.toml`` whose ``[frames]`` table names the bag and its camera topic
(``bag = "..."``, ``topic = "..."``, with ``width``/``height``) and a poses CSV with one row
per camera message: ``index``, ``time`` (seconds since the first frame), the GNSS fix
interpolated to the frame's header stamp and projected to the flight's CRS with pyproj,
altitude above ground, the attitude topic's heading and ``name`` = the message's log time in
nanoseconds, which is how a frame is found in the bag again (:class:`.rosbag.BagFrames`).
``[metadata] time_origin_ns`` (and ``time_origin``, ISO 8601 UTC) is the first frame's log
time, so run logs carry the flight's real time.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from mlauvv.datasets import rosbag as rb
from mlauvv.datasets.manifest import FORMAT, MANIFEST_NAME, VERSION
from mlauvv.errors import DataError, InputError
from mlauvv.framework.core.types import CameraIntrinsics, ReferenceMap

MAX_GAP_S = 1.0
"""A frame further than this from every GNSS fix (or attitude sample) gets none."""


def import_bag(
    bag: str | Path,
    *,
    out: str | Path | None = None,
    topics: dict[str, str | None] | None = None,
    reference: str | Path | None = None,
    crs: str | None = None,
    altitude: float | None = None,
    ground_elevation: float | None = None,
    focal_mm: float | None = None,
    sensor_mm: tuple[float, float | None] | None = None,
    force: bool = False,
    progress: Callable[[int, int], None] | None = None,
):
    """Write a manifest and poses CSV for the ROS bag ``bag`` (see the module docstring).

    ``topics``: ``{"image", "gnss", "info", "attitude"}`` chosen by the user (others are
    picked by type). Altitude above ground: ``altitude`` (constant), else the GNSS altitude
    minus ``ground_elevation`` (same datum as the fixes); one of them is required, as NavSatFix
    altitude is above the ellipsoid, not the ground. The camera comes from the CameraInfo topic,
    else ``focal_mm`` + ``sensor_mm``. Returns an :class:`~.importer.ImportResult`.
    """
    from mlauvv.datasets.importer import (
        FlightImportWarning,
        ImportResult,
        write_checked_manifest,
    )

    src = Path(bag).expanduser()
    if not src.exists():
        raise DataError(f"flight import: {src} does not exist", path=src)
    if rb.bag_kind(src) is None:
        raise DataError(f"flight import: {src} is not a ROS bag", path=src)
    manifest = _manifest_path(src, out)
    poses_out = manifest.with_name(manifest.stem + "_poses.csv")
    for p in (manifest, poses_out):
        if p.exists() and not force:
            raise DataError(f"{p} already exists; pass --force to overwrite it", path=p)
    if altitude is None and ground_elevation is None:
        raise InputError(
            f"flight import {src}: NavSatFix altitude is above the ellipsoid, not the ground; "
            "pass --altitude M (height above ground) or --ground-elevation M"
        )
    if altitude is not None and not (math.isfinite(altitude) and altitude > 0):
        raise InputError(f"--altitude must be a positive number of metres, got {altitude}")
    said: list[str] = []

    def warn(msg: str) -> None:
        said.append(msg)
        warnings.warn(msg, FlightImportWarning, stacklevel=3)

    found = rb.bag_topics(src)
    chosen = rb.choose_topics(found, topics or {}, path=src)
    s = rb.read_series(src, chosen, progress=progress)
    ref = ReferenceMap.from_file(Path(reference).expanduser()) if reference is not None else None
    crs = crs or (ref.crs if ref is not None else None) or _utm_of(s.lat, s.lon)
    if not s.gnss_ns.size:
        raise DataError(f"{src}: GNSS topic {chosen['gnss']} has no valid fix", path=src)
    east, north = _project(s.lat, s.lon, crs)
    t_frames = s.frame_stamp_ns
    pos = np.column_stack([_interp(t_frames, s.gnss_ns, east), _interp(t_frames, s.gnss_ns, north)])
    if altitude is not None:
        alt = np.full(len(t_frames), float(altitude))
        alt_source = "--altitude option (constant)"
    else:
        assert ground_elevation is not None  # one of the two was required above
        alt = _interp(t_frames, s.gnss_ns, s.alt) - float(ground_elevation)
        alt_source = (
            f"GNSS altitude of {chosen['gnss']} minus --ground-elevation {ground_elevation:g} m"
        )
    bad = np.flatnonzero(~(alt > 0))
    if bad.size:
        raise DataError(
            f"{src}: frame {int(bad[0])} has altitude above ground {alt[bad[0]]:.2f} m (<= 0 or no "
            f"fix within {MAX_GAP_S:g} s); pass --altitude or a lower --ground-elevation",
            path=src,
        )
    if s.heading.size:
        unwrapped = np.degrees(np.unwrap(np.radians(s.heading)))
        heading = _interp(t_frames, s.attitude_ns, unwrapped) % 360.0
        heading_source = f"orientation of {chosen['attitude']} (ENU yaw, camera along the body)"
    else:
        heading = np.full(len(t_frames), np.nan)
        heading_source = None
        warn(f"{src}: no attitude topic: frames have no heading prior (it will be searched)")
    cam = _camera(s, focal_mm, sensor_mm, src)
    n_none = int((~np.isfinite(pos).all(axis=1)).sum())
    if n_none:
        warn(f"{n_none} frame(s) are more than {MAX_GAP_S:g} s from a GNSS fix: no position")
    start_ns = int(s.frame_log_ns[0])
    origin = datetime.fromtimestamp(start_ns // 1_000_000_000, UTC).replace(
        microsecond=(start_ns % 1_000_000_000) // 1000
    )
    notes: dict[str, str] = {
        "imported_from": str(src.resolve()),
        "bag_storage": rb.bag_kind(src) or "",
        "image_topic": str(chosen["image"]),
        "gnss_topic": str(chosen["gnss"]),
        "camera_info_topic": chosen["info"] or "none",
        "attitude_topic": chosen["attitude"] or "none",
        "pose_source": f"{chosen['gnss']} projected to {crs} with pyproj",
        "camera_source": cam[1],
        "time_source": "log times of the camera topic, seconds since the first frame",
        "time_origin": origin.isoformat().replace("+00:00", "Z"),
    }
    w, h = s.frame_size
    doc: dict = {
        "format": FORMAT,
        "version": VERSION,
        "name": src.resolve().name.removesuffix(src.suffix) or src.resolve().name,
        "crs": crs,
        "frames": {
            "bag": _path_text(src, manifest.parent),
            "topic": chosen["image"],
            "width": w,
            "height": h,
        },
        "poses": {"csv": poses_out.name, "altitude_source": alt_source},
        "camera": cam[0],
        "metadata": {
            "importer": "mlauvv flight import (ROS bag)",
            **notes,
            "time_origin_ns": start_ns,
        },
    }
    if s.gray:
        doc["frames"]["gray"] = True
    if heading_source:
        doc["poses"]["heading_source"] = heading_source
    if reference is not None:
        doc["reference"] = {
            "image": _path_text(Path(reference).expanduser(), manifest.parent),
            "crs": crs,
        }
    rows = [
        {
            "index": i,
            "time": (int(t) - start_ns) / 1e9,
            "easting": float(e) if np.isfinite(e) else None,
            "northing": float(nn) if np.isfinite(nn) else None,
            "altitude": round(float(a), 3),
            "heading": round(float(hd), 3) if np.isfinite(hd) else None,
            "name": str(int(t)),
        }
        for i, (t, (e, nn), a, hd) in enumerate(zip(s.frame_log_ns, pos, alt, heading, strict=True))
    ]
    flight = write_checked_manifest(manifest, doc, poses_out, rows, warn)
    notes["heading_source"] = heading_source or "none"
    notes["altitude_source"] = alt_source
    return ImportResult(manifest, poses_out, flight, notes, said), found, chosen


def _manifest_path(src: Path, out: str | Path | None) -> Path:
    if out is None:
        # Beside the bag: a rosbag2 folder holds its manifest; a bag file gets BAG.toml.
        return src / MANIFEST_NAME if src.is_dir() else src.with_suffix(".toml")
    p = Path(out).expanduser()
    return p if p.suffix.lower() == ".toml" else p / MANIFEST_NAME


def _path_text(p: Path, base: Path) -> str:
    import os

    p, base = Path(os.path.abspath(p)), Path(os.path.abspath(base))
    try:
        return p.relative_to(base).as_posix()
    except ValueError:
        return p.as_posix()


def _utm_of(lat: np.ndarray, lon: np.ndarray) -> str:
    from mlauvv.framework.core.geo import utm_epsg, utm_zone

    if not lat.size:
        raise DataError("the GNSS topic has no valid fix")
    la, lo = float(np.median(lat)), float(np.median(lon))
    return utm_epsg(utm_zone(la, lo), la >= 0)


def _project(lat: np.ndarray, lon: np.ndarray, crs: str) -> tuple[np.ndarray, np.ndarray]:
    from pyproj import CRS, Transformer
    from pyproj.exceptions import CRSError

    try:
        target = CRS.from_user_input(crs)
    except CRSError as exc:
        raise InputError(f"--crs {crs!r}: not a coordinate system pyproj knows: {exc}") from exc
    if not target.is_projected:
        raise InputError(f"--crs {crs}: not a projected CRS (map metres are needed)")
    tr = Transformer.from_crs("EPSG:4326", target, always_xy=True)
    e, n = tr.transform(lon, lat)
    return np.asarray(e, float), np.asarray(n, float)


def _interp(t: np.ndarray, ts: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``v(ts)`` linearly at ``t`` (ns); NaN further than :data:`MAX_GAP_S` from every sample."""
    if not ts.size:
        return np.full(len(t), np.nan)
    tf, tsf = t.astype(np.float64), ts.astype(np.float64)
    out = np.interp(tf, tsf, v) if ts.size > 1 else np.full(len(t), float(v[0]))
    k = np.clip(np.searchsorted(tsf, tf), 1, max(ts.size - 1, 1))
    gap = np.minimum(np.abs(tf - tsf[k - 1]), np.abs(tf - tsf[np.minimum(k, ts.size - 1)]))
    out[gap > MAX_GAP_S * 1e9] = np.nan
    return out


def _camera(s: rb.BagSeries, focal_mm, sensor_mm, src: Path) -> tuple[dict, str]:
    w, h = s.frame_size
    if focal_mm is not None and sensor_mm is not None:
        sw, sh = sensor_mm
        sh = sh if sh is not None else sw * h / w
        CameraIntrinsics.from_focal_mm(focal_mm, sw, sh, w, h)  # validates
        cam = {
            "focal_mm": float(focal_mm),
            "sensor_width_mm": float(sw),
            "sensor_height_mm": float(sh),
        }
        return cam, "--focal-mm and --sensor-mm"
    if s.camera_k is None:
        raise InputError(
            f"flight import {src}: no CameraInfo topic with a camera matrix; pass --focal-mm and "
            "--sensor-mm"
        )
    fx, fy, cx, cy = s.camera_k
    cw, ch = s.camera_size if s.camera_size and all(s.camera_size) else (w, h)
    cam = {"fx": fx, "fy": fy, "cx": cx, "cy": cy, "width": cw, "height": ch}
    return cam, "CameraInfo K matrix"
