"""Per-frame pose hints of existing data: a GPS CSV with recognised columns, or EXIF.

:func:`read_gps_csv` recognises common column names (case-insensitive; see ``ALIASES``) so
that ``mlauvv flight import`` needs no options for the usual logs. Altitude columns: a column
named like ``altitude``/``gps_alt`` is taken as GPS altitude above sea level, one named like
``rel_alt``/``relative_altitude``/``agl`` as height above the take-off point or ground.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

from mlauvv.datasets.exif import parse_exif_time, read_exif_pose
from mlauvv.errors import DataError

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


def read_gps_csv(path: Path) -> tuple[list[SourcePose], dict[str, str]]:
    """Rows of a GPS/pose CSV and the column mapping used; errors name line and column."""
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(f"cannot read {path}: {exc}", path=path) from exc
    reader = csv.DictReader(text.splitlines())
    cols = detect_columns(list(reader.fieldnames or []))
    if "file" not in cols:
        raise DataError(
            f"{path}: no file-name column (one of {', '.join(ALIASES['file'])})", path=path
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
        out.append(
            SourcePose(
                file=file,
                where=f"{path.name} line {line}",
                time=time,
                easting=num("easting"),
                northing=num("northing"),
                epsg=epsg,
                lat=num("lat"),
                lon=num("lon"),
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
        yaw, col = (ex.gimbal_yaw, "xmp:GimbalYawDegree") if ex.gimbal_yaw is not None else (
            ex.flight_yaw,
            "xmp:FlightYawDegree" if ex.flight_yaw is not None else None,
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
