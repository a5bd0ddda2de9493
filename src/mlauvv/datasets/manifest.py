"""The ``flight.toml`` manifest of a flight folder: schema, parsing and validation.

Every key is known; an unknown key or section, a wrong type or an unsupported version is refused
with the manifest's path and the key in the message (a typo must not silently drop data).
The format is documented in README.md ("Flight folders") and in :mod:`mlauvv.datasets.folder`.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mlauvv.errors import DataError
from mlauvv.framework.core.validate import PLAUSIBLE, check_file_size, json_depth, limit

MANIFEST_NAME = "flight.toml"
FORMAT = "mlauvv-flight"
VERSION = 1

# section -> {key: accepted python types}; "metadata" is free-form.
_SCHEMA: dict[str, dict[str, tuple[type, ...]]] = {
    "": {
        "format": (str,),
        "version": (int,),
        "name": (str,),
        "crs": (str,),
        "frames": (dict,),
        "poses": (dict,),
        "reference": (dict,),
        "camera": (dict,),
        "metadata": (dict,),
    },
    "frames": {
        "glob": (str,),
        "files": (list,),
        "bag": (str,),
        "topic": (str,),
        "width": (int,),
        "height": (int,),
        "gray": (bool,),
    },
    "poses": {"csv": (str,), "heading_source": (str,), "altitude_source": (str,)},
    "reference": {"image": (str,), "crs": (str,), "valid": (str,), "gray": (bool,)},
    "camera": {
        "fx": (int, float),
        "fy": (int, float),
        "cx": (int, float),
        "cy": (int, float),
        "width": (int,),
        "height": (int,),
        "focal_mm": (int, float),
        "sensor_width_mm": (int, float),
        "sensor_height_mm": (int, float),
        "model": (str,),
    },
}
_PIXEL_KEYS = ("fx", "fy", "cx", "cy")
_MM_KEYS = ("focal_mm", "sensor_width_mm", "sensor_height_mm")


@dataclass(frozen=True)
class CameraSpec:
    """The manifest's camera: pixel intrinsics for a ``size``, or a focal length + sensor."""

    pixels: tuple[float, float, float, float] | None = None
    """``(fx, fy, cx, cy)`` in pixels of images of ``size``."""
    size: tuple[int, int] | None = None
    """``(width, height)`` the pixel intrinsics refer to (None: the frames' size)."""
    mm: tuple[float, float, float] | None = None
    """``(focal_mm, sensor_width_mm, sensor_height_mm)``."""
    model: str | None = None


@dataclass(frozen=True)
class Manifest:
    """A validated ``flight.toml``; paths are as written (relative to :attr:`folder` or absolute)."""

    path: Path
    name: str
    crs: str | None
    frames_glob: str | None
    frames_files: tuple[str, ...] | None
    frame_size: tuple[int, int] | None
    gray: bool
    poses_csv: str
    heading_source: str | None
    altitude_source: str | None
    camera: CameraSpec
    reference_image: str | None = None
    reference_crs: str | None = None
    reference_valid: str | None = None
    reference_gray: bool = False
    metadata: dict[str, Any] = field(default_factory=dict)
    frames_bag: str | None = None
    """A ROS bag (file or rosbag2 folder) holding the frames on topic :attr:`frames_topic`."""
    frames_topic: str | None = None

    @property
    def folder(self) -> Path:
        return self.path.parent

    def resolve(self, rel: str) -> Path:
        """A manifest path made absolute against the folder (absolute paths stay)."""
        p = Path(rel).expanduser()
        return p if p.is_absolute() else self.folder / p


def manifest_path(path: str | Path) -> Path:
    """``path`` itself if it is a manifest file, else ``path/flight.toml``; must exist."""
    p = Path(path)
    if p.is_dir():
        from mlauvv.datasets.rosbag import bag_hint

        hint = bag_hint(p) if not (p / MANIFEST_NAME).is_file() else None
        if hint is not None:
            raise DataError(hint, path=p)
        p = p / MANIFEST_NAME
    if not p.is_file():
        where = p.parent if p.name == MANIFEST_NAME else p
        if not where.exists():
            raise DataError(f"flight folder not found: {where}", path=where)
        raise DataError(
            f"no flight manifest: {p} does not exist (create one with `mlauvv flight import "
            f"{p.parent}`)",
            path=p,
        )
    return p


def read_manifest(path: str | Path) -> Manifest:
    """Parse and validate the manifest of the flight folder (or manifest file) ``path``."""
    p = manifest_path(path)
    from mlauvv.datasets.rosbag import bag_hint

    hint = bag_hint(p)
    if hint is not None:
        raise DataError(hint, path=p)
    doc = _load_toml(p)

    def fail(msg: str) -> DataError:
        return DataError(f"manifest {p}: {msg}", path=p)

    if doc.get("format") != FORMAT:
        raise fail(f"format must be {FORMAT!r}, got {doc.get('format')!r}")
    version = doc.get("version")
    if version != VERSION or isinstance(version, bool):
        raise fail(f"unsupported version {version!r} (this mlauvv reads version {VERSION})")
    for section, keys in _SCHEMA.items():
        table = doc if section == "" else doc.get(section, {})
        prefix = f"[{section}] " if section else ""
        for key, value in table.items():
            if key not in keys:
                valid = ", ".join(keys)
                raise fail(f"unknown key {prefix}{key!r} (valid: {valid})")
            if not isinstance(value, keys[key]) or (
                isinstance(value, bool) and bool not in keys[key]
            ):
                wanted = " or ".join(t.__name__ for t in keys[key])
                raise fail(f"{prefix}{key} must be {wanted}, got {type(value).__name__}")
    for section in ("frames", "poses", "camera"):
        if section not in doc:
            raise fail(f"missing section [{section}]")
    frames, poses, camera = doc["frames"], doc["poses"], doc["camera"]
    if sum(k in frames for k in ("glob", "files", "bag")) != 1:
        raise fail("[frames] needs exactly one of glob, files or bag")
    if ("bag" in frames) != ("topic" in frames):
        raise fail("[frames] bag and topic go together (the bag and its camera topic)")
    if "bag" in frames and "width" not in frames:
        raise fail("[frames] bag needs width and height (a bag's frame size is not in its index)")
    files = frames.get("files")
    if files is not None:
        if not files or not all(isinstance(f, str) and f for f in files):
            raise fail("[frames] files must be a non-empty list of file names")
        if len(set(files)) != len(files):
            raise fail("[frames] files lists a file twice")
    size = _pair(frames, "width", "height", "[frames]", fail)
    if "csv" not in poses:
        raise fail("[poses] csv is required")
    ref = doc.get("reference")
    if ref is not None and "image" not in ref:
        raise fail("[reference] image is required when the section is present")
    for key, value in (("crs", doc.get("crs")), ("[reference] crs", (ref or {}).get("crs"))):
        if value is not None:  # checked here, not when a run log is written half an hour later
            from mlauvv.framework.core.geo import check_crs

            check_crs(value, where=f"manifest {p}: {key} {value!r}")
    return Manifest(
        path=p,
        name=doc.get("name") or p.parent.name,
        crs=doc.get("crs"),
        frames_glob=frames.get("glob"),
        frames_files=tuple(files) if files is not None else None,
        frame_size=size,
        gray=bool(frames.get("gray", False)),
        poses_csv=poses["csv"],
        heading_source=poses.get("heading_source"),
        altitude_source=poses.get("altitude_source"),
        camera=_camera(camera, fail),
        reference_image=ref.get("image") if ref else None,
        reference_crs=ref.get("crs") if ref else None,
        reference_valid=ref.get("valid") if ref else None,
        reference_gray=bool(ref.get("gray", False)) if ref else False,
        metadata=dict(doc.get("metadata", {})),
        frames_bag=frames.get("bag"),
        frames_topic=frames.get("topic"),
    )


MAX_MANIFEST_BYTES = 16 * 2**20  # a manifest lists at most a few hundred thousand frames


def _load_toml(p: Path) -> dict:
    """The TOML document ``p``, with size and nesting limits checked before parsing."""
    check_file_size(p, f"manifest {p}", max_bytes=MAX_MANIFEST_BYTES, error=DataError)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(f"manifest {p} is not readable UTF-8 text: {exc}", path=p) from exc
    depth, cap = json_depth(_TOML_LITERAL.sub("''", text)), limit("MLAUVV_MAX_DEPTH")
    if depth > cap:
        raise DataError(f"manifest {p}: nested {depth} deep, more than the limit of {cap}", path=p)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise DataError(f"manifest {p} is not valid TOML: {exc}", path=p) from exc
    except RecursionError:
        raise DataError(f"manifest {p}: nested too deep to read", path=p) from None


_TOML_LITERAL = re.compile(r"'[^'\n]*'")


def _pair(table: dict, a: str, b: str, where: str, fail) -> tuple[int, int] | None:
    if (a in table) != (b in table):
        raise fail(f"{where} needs both {a} and {b}, or neither")
    if a not in table:
        return None
    if table[a] < 1 or table[b] < 1:
        raise fail(f"{where} {a} and {b} must be positive")
    top = PLAUSIBLE["image_side_px"][1]
    if table[a] > top or table[b] > top:
        raise fail(f"{where} {a} x {b} = {table[a]} x {table[b]}: more than {top:g} pixels a side")
    return int(table[a]), int(table[b])


def _camera(cam: dict, fail) -> CameraSpec:
    has_px = [k for k in _PIXEL_KEYS if k in cam]
    has_mm = [k for k in _MM_KEYS if k in cam]
    if has_px and has_mm:
        raise fail("[camera] gives both pixel intrinsics and focal_mm/sensor size; keep one")
    for k in (*has_px, *has_mm):
        if not math.isfinite(cam[k]) or (k not in ("cx", "cy") and cam[k] <= 0):
            raise fail(f"[camera] {k} must be a positive finite number, got {cam[k]!r}")
        kind = {"fx": "focal_px", "fy": "focal_px", "focal_mm": "focal_mm"}.get(k, "sensor_mm")
        lo, hi = PLAUSIBLE["image_side_px"] if k in ("cx", "cy") else PLAUSIBLE[kind]
        if k in ("cx", "cy"):
            lo, hi = -hi, hi
        if not lo <= cam[k] <= hi:
            raise fail(f"[camera] {k} = {cam[k]!r} is not plausible (expected {lo:g} to {hi:g})")
    model = cam.get("model")
    if has_px:
        missing = [k for k in _PIXEL_KEYS if k not in cam]
        if missing:
            raise fail(f"[camera] missing {', '.join(missing)}")
        size = _pair(cam, "width", "height", "[camera]", fail)
        return CameraSpec(pixels=tuple(float(cam[k]) for k in _PIXEL_KEYS), size=size, model=model)
    if has_mm:
        missing = [k for k in _MM_KEYS if k not in cam]
        if missing:
            raise fail(f"[camera] missing {', '.join(missing)}")
        if "width" in cam or "height" in cam:
            raise fail("[camera] width/height go with pixel intrinsics, not with focal_mm")
        return CameraSpec(mm=tuple(float(cam[k]) for k in _MM_KEYS), model=model)
    raise fail("[camera] needs fx, fy, cx, cy or focal_mm, sensor_width_mm, sensor_height_mm")
