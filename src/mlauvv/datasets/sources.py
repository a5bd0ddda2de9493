"""Per-frame pose hints of existing data: a GPS CSV with recognised columns, or EXIF.

:func:`read_gps_csv` recognises common column names (case-insensitive; see ``ALIASES``) so
that ``mlauvv flight import`` needs no options for the usual logs. Altitude columns: a column
named like ``altitude``/``gps_alt`` is taken as GPS altitude above sea level, one named like
``rel_alt``/``relative_altitude``/``agl`` as height above the take-off point or ground.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

from mlauvv.datasets.exif import parse_exif_time, read_exif_pose
from mlauvv.errors import DataError
from mlauvv.framework.core.geo import check_latlon
from mlauvv.framework.core.registry import registries

ALIASES: dict[str, tuple[str, ...]] = {
    "file": ("file", "filename", "file_name", "image", "image_name", "img", "photo", "name"),
    "time": ("time", "timestamp", "datetime", "date_time", "gps_time", "time_s", "t"),
    "easting": ("easting", "utm_e", "utm_easting", "east", "e", "x"),
    "northing": ("northing", "utm_n", "utm_northing", "north", "n", "y"),
    "lat": ("lat", "latitude", "gps_lat", "gps_latitude"),
    "lon": ("lon", "lng", "long", "longitude", "gps_lon", "gps_longitude"),
    "gps_alt": ("gps_alt_m", "gps_alt", "gps_altitude", "absolute_altitude", "altitude", "alt"),
    "rel_alt": ("rel_alt_m", "rel_alt", "relative_altitude", "relative_alt", "agl", "alt_agl"),
    "yaw": ("gimbal_yaw", "camera_yaw", "yaw", "heading", "flight_yaw"),
    "epsg": ("utm_epsg", "epsg", "crs"),
    "label": ("label", "class", "land_cover"),
    "focal_mm": ("focal_mm", "focal_length_mm", "focal_length", "focal"),
    "model": ("model", "camera_model", "camera"),
    "width": ("width", "image_width"),
    "height": ("height", "image_height"),
}


@dataclass(frozen=True)
class SourcePose:
    """What the data says about one frame; None = not given."""

    file: str
    where: str
    """Where it came from, for messages: ``frames_gps.csv line 5`` or an image path."""
    time: float | datetime | None = None
    easting: float | None = None
    northing: float | None = None
    epsg: str | None = None
    lat: float | None = None
    lon: float | None = None
    gps_alt: float | None = None
    rel_alt: float | None = None
    yaw: float | None = None
    yaw_column: str | None = None
    label: str | None = None
    focal_mm: float | None = None
    model: str | None = None
    size: tuple[int, int] | None = None
    """Size of the original image the row describes (may differ from the frame on disk)."""


def detect_columns(header: list[str]) -> dict[str, str]:
    """Our field name -> the CSV column holding it, for the recognised columns of ``header``."""
    norm = {h.strip().lower().replace(" ", "_").replace("-", "_"): h for h in header}
    found: dict[str, str] = {}
    for field, names in ALIASES.items():
        for name in names:
            if name in norm and norm[name] not in found.values():
                found[field] = norm[name]
                break
    return found


def _num(raw: str | None, where: str, path: Path) -> float | None:
    if raw is None or not raw.strip():
        return None
    try:
        v = float(raw)
    except ValueError:
        raise DataError(f"{where}: not a number: {raw!r}", path=path) from None
    if not math.isfinite(v):
        raise DataError(f"{where}: {raw!r} is not a finite number", path=path)
    return v


_SEPARATORS = ((";", "semicolons"), ("\t", "tabs"), ("|", "'|'"))


def text_problem(path: Path) -> str | None:
    """Why ``path`` is not a comma-separated text table (None: it may be one)."""
    try:
        with path.open("rb") as fh:
            head = fh.read(1 << 20)
    except OSError as exc:
        return f"cannot be read ({exc.strerror or exc})"
    if not head.strip():
        return "is empty"
    if b"\x00" in head:
        return "is binary, not text"
    try:
        first = head.decode("utf-8-sig").splitlines()[0]
    except UnicodeDecodeError:
        if len(head) < (1 << 20):  # a cut at the 1 MiB mark may split a character
            return "is not UTF-8 text"
        first = head.decode("utf-8-sig", errors="ignore").splitlines()[0]
    if "," not in first:
        for sep, name in _SEPARATORS:
            if sep in first and detect_columns(first.split(sep)):
                return (f"separates its columns with {name}; mlauvv reads comma-separated "
                        f"CSV (header: {first[:80]!r})")  # fmt: skip
    return None


def pose_log_problem(path: Path, names: set[str]) -> str | None:
    """Why the CSV ``path`` gives no poses of frames ``names``; None when it is no pose log at
    all (a CSV of something else) or when it does give poses."""
    why = text_problem(path)
    if why is not None:
        return why
    with path.open(newline="", encoding="utf-8-sig", errors="replace") as fh:
        header = next(csv.reader(fh), [])
    cols = detect_columns(header)
    has_pos = ("easting" in cols and "northing" in cols) or ("lat" in cols and "lon" in cols)
    shown = ", ".join(h for h in header[:8])
    if has_pos and "file" not in cols:
        return (f"has positions but no file-name column (one of {', '.join(ALIASES['file'])}; "
                f"header: {shown})")  # fmt: skip
    if "file" in cols and not has_pos:
        return f"names files but has no easting/northing or latitude/longitude (header: {shown})"
    if not has_pos:
        return None
    rows, _ = read_gps_csv(path)
    if _csv_score(rows, names):
        return None
    named = {Path(r.file.replace("\\", "/")).name for r in rows}
    if named & names:
        return "gives no position on the rows naming the frames (empty cells)"
    eg, frames = ", ".join(sorted(named)[:2]), ", ".join(sorted(names)[:2])
    return f"names no frame found (its rows name e.g. {eg}; the frames are e.g. {frames})"


def read_gps_csv(path: Path) -> tuple[list[SourcePose], dict[str, str]]:
    """Rows of a GPS/pose CSV and the column mapping used; errors name line and column."""
    why = text_problem(path)
    if why is not None:
        raise DataError(f"{path} {why}", path=path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(f"cannot read {path}: {exc}", path=path) from exc
    reader = csv.DictReader(text.splitlines())
    cols = detect_columns(list(reader.fieldnames or []))
    if "file" not in cols:
        shown = ", ".join((reader.fieldnames or [])[:8])
        raise DataError(
            f"{path}: no file-name column (one of {', '.join(ALIASES['file'])}; header: {shown})",
            path=path,
        )
    out = []
    for line, row in enumerate(reader, start=2):

        def get(field: str, row=row) -> str | None:
            c = cols.get(field)
            v = row.get(c) if c else None
            return v.strip() if isinstance(v, str) and v.strip() else None

        def num(field: str, line=line) -> float | None:
            return _num(get(field), f"{path.name} line {line}, column {cols.get(field)!r}", path)

        file = get("file")
        if file is None:
            continue
        t_raw = get("time")
        time: float | datetime | None = None
        if t_raw is not None:
            try:
                time = float(t_raw)
            except ValueError:
                time = parse_exif_time(t_raw)
                if time is None:
                    raise DataError(
                        f"{path.name} line {line}, column {cols['time']!r}: unreadable time "
                        f"{t_raw!r}",
                        path=path,
                    ) from None
        epsg = get("epsg")
        if epsg is not None and epsg.isdigit():
            epsg = f"EPSG:{epsg}"
        w, h = num("width"), num("height")
        lat, lon = num("lat"), num("lon")
        for field, v in (("lat", lat), ("lon", lon)):
            at = f"{path.name} line {line}, column {cols.get(field)!r}"
            check_latlon(v if field == "lat" else None, v if field == "lon" else None, where=at,
                         error=DataError)  # fmt: skip
        out.append(
            SourcePose(
                file=file,
                where=f"{path.name} line {line}",
                time=time,
                easting=num("easting"),
                northing=num("northing"),
                epsg=epsg,
                lat=lat,
                lon=lon,
                gps_alt=num("gps_alt"),
                rel_alt=num("rel_alt"),
                yaw=num("yaw"),
                yaw_column=cols.get("yaw"),
                label=get("label"),
                focal_mm=num("focal_mm"),
                model=get("model"),
                size=(int(w), int(h)) if w and h else None,
            )
        )
    if not out:
        raise DataError(f"{path}: no rows with a file name", path=path)
    return out, cols


def poses_from_exif(paths: list[Path]) -> list[SourcePose]:
    """One :class:`SourcePose` per image from its EXIF GPS/time and DJI XMP tags."""
    out = []
    for p in paths:
        ex = read_exif_pose(p)
        yaw, col = (
            (ex.gimbal_yaw, "xmp:GimbalYawDegree")
            if ex.gimbal_yaw is not None
            else (
                ex.flight_yaw,
                "xmp:FlightYawDegree" if ex.flight_yaw is not None else None,
            )
        )
        out.append(
            SourcePose(
                file=p.name,
                where=str(p),
                time=ex.time,
                lat=ex.lat,
                lon=ex.lon,
                gps_alt=ex.gps_alt,
                rel_alt=ex.relative_alt,
                yaw=yaw,
                yaw_column=col,
                focal_mm=ex.focal_mm,
                model=ex.model,
            )
        )
    return out


# Nominal sensor widths (mm) of cameras common in small-UAV data sets, by EXIF model. Heights
# follow from each frame's aspect ratio (square pixels; a 16:9 mode crops a 4:3 sensor).
SENSOR_WIDTH_MM: dict[str, float] = {
    "canon powershot elph 300 hs": 6.17,  # 1/2.3"
    "fc300s": 6.17,  # DJI Phantom 3 Standard, 1/2.3"
    "fc300x": 6.17,  # DJI Phantom 3 Professional/Advanced
    "fc330": 6.17,  # DJI Phantom 4
    "fc220": 6.17,  # DJI Mavic Pro
    "fc7203": 6.17,  # DJI Mavic Mini, 1/2.3"
    "fc6310": 13.2,  # DJI Phantom 4 Pro, 1"
    "fc6310s": 13.2,
    "l1d-20c": 13.2,  # DJI Mavic 2 Pro, 1"
    "fc6520": 17.3,  # DJI Zenmuse X5S, micro four thirds
}
DEFAULT_FOCAL_MM = 4.3
DEFAULT_SENSOR_WIDTH_MM = 6.17
"""Fallback camera: a 1/2.3-inch sensor behind a 4.3 mm lens (about 71 degrees horizontal field
of view), typical of small-UAV cameras. Import warns whenever it is used."""


def sensor_width_for(model: str | None) -> float | None:
    """Nominal sensor width (mm) of a known camera ``model`` (case-insensitive), else None."""
    if not model:
        return None
    return SENSOR_WIDTH_MM.get(model.strip().lower())


@dataclass(frozen=True)
class CameraGuess:
    """A camera in focal length + sensor size, and how each part was found."""

    focal_mm: float
    sensor_width_mm: float
    sensor_height_mm: float
    model: str | None
    source: str
    defaulted: tuple[str, ...]
    """What fell back to the default camera ("focal length", "sensor size"); empty = none."""

    def focal_px(self, width: int, height: int) -> float:
        """Mean focal length in pixels for frames of ``width`` x ``height``."""
        return 0.5 * (
            self.focal_mm / self.sensor_width_mm * width
            + self.focal_mm / self.sensor_height_mm * height
        )


def guess_camera(
    rows: list[SourcePose],
    size: tuple[int, int],
    *,
    focal_mm: float | None = None,
    sensor_mm: tuple[float, float | None] | None = None,
) -> CameraGuess:
    """The camera of frames of ``size`` from options, else the data, else the default.

    The focal length comes from ``focal_mm`` or the first row that has one; the sensor from
    ``sensor_mm`` (``(width, height)``, height None = from the frames' aspect with square
    pixels) or :data:`SENSOR_WIDTH_MM` by the rows' camera model. Missing parts take the
    default camera (:data:`DEFAULT_FOCAL_MM`, :data:`DEFAULT_SENSOR_WIDTH_MM`).
    """
    w, h = size
    model = next((r.model for r in rows if r.model), None)
    focal = focal_mm or next((r.focal_mm for r in rows if r.focal_mm), None)
    how, defaulted = [], []
    if focal is None:
        focal, _ = DEFAULT_FOCAL_MM, defaulted.append("focal length")
        how.append(f"default focal length {DEFAULT_FOCAL_MM:g} mm")
    else:
        how.append("focal length from --focal-mm" if focal_mm else "focal length from the data")
    sw, sh = sensor_mm if sensor_mm is not None else (sensor_width_for(model), None)
    if sensor_mm is not None:
        how.append("sensor from --sensor-mm")
    elif sw is not None:
        how.append(f"nominal sensor width of {model}")
    else:
        sw, _ = DEFAULT_SENSOR_WIDTH_MM, defaulted.append("sensor size")
        how.append(f"default sensor width {DEFAULT_SENSOR_WIDTH_MM:g} mm")
    return CameraGuess(
        focal_mm=float(focal),
        sensor_width_mm=float(sw),
        sensor_height_mm=float(sh or sw * h / w),
        model=model,
        source="; ".join(how),
        defaulted=tuple(defaulted),
    )


def user_path(root: Path, given: str | Path, what: str) -> Path:
    """An option's file: absolute, or relative to ``root``, or to the working directory."""
    p = Path(given).expanduser()
    for cand in [p] if p.is_absolute() else [root / p, p]:
        if cand.is_file():
            return cand
    raise DataError(
        f"{what} not found: {given} (looked in {root} and the working directory)", path=p
    )


def walk(root: Path, suffixes: tuple[str, ...], depth: int = 2) -> list[Path]:
    """Files under ``root`` (``depth`` folders deep) whose suffix is one of ``suffixes``."""
    out = []
    for level in range(depth + 1):
        pattern = "/".join(["*"] * (level + 1))
        out += [p for p in root.glob(pattern) if p.is_file() and p.suffix.lower() in suffixes]
    return sorted(out)


def _csv_score(rows: list[SourcePose], names: set[str]) -> int:
    return sum(
        1
        for r in rows
        if Path(r.file.replace("\\", "/")).name in names
        and ((r.easting is not None and r.northing is not None) or r.lat is not None)
    )


_FIELD_ATTR = {"width": "size", "height": "size"}


def used_columns(rows: list[SourcePose], cols: dict[str, str]) -> str:
    """The CSV columns that gave a value to at least one row."""
    used = {
        col
        for f, col in cols.items()
        if any(getattr(r, _FIELD_ATTR.get(f, f)) is not None for r in rows)
    }
    return ", ".join(sorted(used))


def looks_like_pose_log(path: Path) -> bool:
    try:
        with path.open(newline="", encoding="utf-8-sig") as fh:
            header = next(csv.reader(fh), [])
    except (OSError, UnicodeDecodeError):
        return False
    cols = detect_columns(header)
    has_utm = "easting" in cols and "northing" in cols
    return "file" in cols and (has_utm or ("lat" in cols and "lon" in cols))


def find_pose_source(
    root: Path,
    given: Path | str | None,
    frame_paths: list[Path],
    *,
    skip: set[Path],
    warn: Callable[[str], None],
) -> tuple[list[SourcePose], str]:
    """The pose rows of the frames and a sentence naming their source.

    ``given`` (relative to ``root`` or the working directory) is read as it is. Otherwise the
    CSV under ``root`` (two levels deep, except ``skip``) whose rows name the most frames with
    a position wins; without one, the frames' EXIF GPS.
    """
    names = {p.name for p in frame_paths}
    # Pose readers of the ``flights`` space (plugins first, the GPS CSV reader last).
    readers = registries().flights.providers("read_poses")
    if given is not None:
        p = user_path(root, given, "poses CSV")
        # A file given by name is read by the first reader that accepts it, else as a CSV
        # (whose reader then names what is wrong with it).
        reader = next((r for r in readers if r.accepts(p)), None)
        rows, desc = (reader or registries().flights.create("gps-csv")).read_poses(p)
        return rows, f"{p.name} ({desc})"
    best = None
    skip = {s.resolve() for s in skip}
    for reader in readers:
        for p in walk(root, tuple(reader.suffixes)):
            # A file that looks like a pose log is one: its bad cells are errors, not a
            # reason to look elsewhere.
            if p.resolve() in skip or not reader.accepts(p):
                continue
            rows, desc = reader.read_poses(p)
            score = _csv_score(rows, names)
            if score and (best is None or score > best[0]):
                best = (score, p, rows, desc)
    if best is not None:
        _, p, rows, desc = best
        return rows, f"{p.relative_to(root).as_posix()} ({desc})"
    rows = poses_from_exif(frame_paths)
    # CSVs that look meant as the pose log but give nothing: their fault is the true cause of
    # a flight without positions (and of the altitude it then cannot calibrate).
    tried = [
        (q, why)
        for q in walk(root, (".csv",))
        if q.resolve() not in skip and (why := pose_log_problem(q, names)) is not None
    ]
    if tried and not any(r.lat is not None for r in rows):
        q, why = tried[0]
        more = f" ({len(tried) - 1} other CSV(s) neither)" if len(tried) > 1 else ""
        raise DataError(
            f"no poses for the frames: {q.relative_to(root).as_posix()} {why}{more}, and the "
            "frames have no EXIF GPS; fix the CSV or name one with --poses",
            path=q,
        )
    for q, why in tried:
        warn(f"{q.relative_to(root).as_posix()} {why}; not used")
    if not any(r.lat is not None for r in rows):
        warn(f"no GPS CSV and no EXIF GPS in {root}: the flight has no positions")
        return rows, "none (no GPS CSV, no EXIF GPS; EXIF times and camera where present)"
    return rows, "EXIF GPS of the frames"
