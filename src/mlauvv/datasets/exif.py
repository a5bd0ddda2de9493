"""Pose hints from a photo's EXIF (GPS, time, focal length, camera model) and DJI XMP tags."""

from __future__ import annotations

import math
import re
import warnings
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

from mlauvv.errors import ImageReadError

_GPS_IFD = 0x8825
_EXIF_IFD = 0x8769
_TAG_MAKE, _TAG_MODEL, _TAG_DATETIME = 0x010F, 0x0110, 0x0132
_TAG_ORIGINAL, _TAG_SUBSEC, _TAG_FOCAL = 36867, 37521, 37386
_XMP_NUM = r'drone-dji:{}\s*=\s*"([+-]?[0-9.]+)"'


@dataclass(frozen=True)
class ExifPose:
    """What a photo's metadata says about where and when it was taken (None = absent)."""

    lat: float | None = None
    lon: float | None = None
    gps_alt: float | None = None
    """Metres above sea level (negative below)."""
    time: datetime | None = None
    focal_mm: float | None = None
    make: str | None = None
    model: str | None = None
    relative_alt: float | None = None
    """DJI XMP RelativeAltitude: metres above the take-off point."""
    gimbal_yaw: float | None = None
    flight_yaw: float | None = None


def _clean(v) -> str | None:
    if v is None:
        return None
    s = v.decode(errors="replace") if isinstance(v, bytes) else str(v)
    s = s.replace("\x00", "").strip()
    return s or None


def _dms(value, ref) -> float | None:
    try:
        d, m, s = (float(x) for x in value)
    except (TypeError, ValueError):
        return None
    deg = d + m / 60.0 + s / 3600.0
    if not math.isfinite(deg):  # a rational with a zero denominator: the tag says nothing
        return None
    return -deg if _clean(ref) in ("S", "W") else deg


def parse_exif_time(text: str | None, subsec: str | None = None) -> datetime | None:
    """``YYYY:MM:DD HH:MM:SS`` (EXIF) or ISO 8601, plus optional sub-second digits."""
    text = _clean(text)
    if not text:
        return None
    t = None
    for fmt in ("%Y:%m:%d %H:%M:%S", "%Y-%m-%d %H:%M:%S", "%Y-%m-%dT%H:%M:%S"):
        try:
            t = datetime.strptime(text[:19], fmt)
            break
        except ValueError:
            continue
    if t is None:
        try:
            t = datetime.fromisoformat(text)
        except ValueError:
            return None
    sub = _clean(subsec)
    if sub and sub.isdigit():
        t = t.replace(microsecond=int(float("0." + sub) * 1e6))
    return t


def read_exif_pose(path: str | Path) -> ExifPose:
    """Read GPS position/altitude, time, focal length and model from ``path``'s metadata.

    Raises :class:`ImageReadError` naming the file if it cannot be opened as an image.
    """
    from PIL import Image, UnidentifiedImageError

    p = Path(path)
    try:
        with Image.open(p) as im:
            exif = im.getexif()
    except (OSError, UnidentifiedImageError) as exc:
        raise ImageReadError(f"cannot read EXIF of {p}: {exc}", path=p) from exc
    gps = exif.get_ifd(_GPS_IFD)
    sub = exif.get_ifd(_EXIF_IFD)
    lat = _dms(gps.get(2), gps.get(1)) if 2 in gps else None
    lon = _dms(gps.get(4), gps.get(3)) if 4 in gps else None
    from mlauvv.framework.core.geo import check_latlon

    check_latlon(lat, lon, where=f"{p}: EXIF GPS", error=ImageReadError)
    alt = None
    if 6 in gps:
        try:
            alt = float(gps[6])
            ref = gps.get(5)
            if ref in (1, b"\x01"):  # below sea level
                alt = -alt
        except (TypeError, ValueError):
            alt = None
    focal = sub.get(_TAG_FOCAL)
    try:
        focal = float(focal) if focal is not None else None
    except (TypeError, ValueError):
        focal = None
    time = parse_exif_time(sub.get(_TAG_ORIGINAL) or exif.get(_TAG_DATETIME), sub.get(_TAG_SUBSEC))
    xmp = _xmp_numbers(p)
    return ExifPose(
        lat=lat,
        lon=lon,
        gps_alt=alt,
        time=time,
        focal_mm=focal if focal and focal > 0 else None,
        make=_clean(exif.get(_TAG_MAKE)),
        model=_clean(exif.get(_TAG_MODEL)),
        relative_alt=xmp.get("RelativeAltitude"),
        gimbal_yaw=xmp.get("GimbalYawDegree"),
        flight_yaw=xmp.get("FlightYawDegree"),
    )


def _xmp_numbers(p: Path) -> dict[str, float]:
    # DJI writes its flight data in an XMP packet near the start of the file; no XML parser is
    # needed for these few attributes.
    with p.open("rb") as fh:
        head = fh.read(256 * 1024).decode("latin-1")
    if "drone-dji" not in head:
        return {}
    out = {}
    for key in ("RelativeAltitude", "GimbalYawDegree", "FlightYawDegree"):
        m = re.search(_XMP_NUM.format(key), head)
        if m:
            try:
                out[key] = float(m.group(1))
            except ValueError:  # "." or "1.2.3": the tag is there but says nothing usable
                warnings.warn(
                    f"{p}: XMP drone-dji:{key}={m.group(1)!r} is not a number; ignored",
                    ExifWarning,
                    stacklevel=2,
                )
    return out


class ExifWarning(UserWarning):
    """A metadata tag of an image is present but unreadable (it is ignored)."""
