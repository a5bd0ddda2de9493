"""Coordinate systems: any EPSG CRS <-> WGS84 latitude/longitude, and UTM zones, via PROJ.

Transforms go through pyproj (PROJ), so a flight or reference in any CRS PROJ knows (WGS84 /
UTM ``EPSG:326zz``, NAD83 / UTM ``EPSG:269zz``, national grids...) gets WGS84 output, e.g. the
location topics of a run log. Axis order is always ``(easting, northing)`` / ``(lon, lat)``
internally (``always_xy``); the functions here take and return ``lat, lon`` explicitly.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from mlauvv.errors import GeoreferenceError, InputError

WGS84 = "EPSG:4326"


def utm_zone(lat: float, lon: float) -> int:
    """The UTM zone number (1..60) of a point, with the Norway and Svalbard exceptions."""
    if not (-80.0 <= lat <= 84.0):
        raise InputError(f"latitude {lat} is outside the UTM range (-80 .. 84)")
    lon = ((lon + 180.0) % 360.0) - 180.0
    zone = int((lon + 180.0) // 6.0) + 1
    if 56.0 <= lat < 64.0 and 3.0 <= lon < 12.0:
        return 32
    if lat >= 72.0:
        for lo, hi, z in ((0.0, 9.0, 31), (9.0, 21.0, 33), (21.0, 33.0, 35), (33.0, 42.0, 37)):
            if lo <= lon < hi:
                return z
    return min(zone, 60)


def utm_epsg(zone: int, north: bool) -> str:
    """``EPSG:326zz`` (north) or ``EPSG:327zz`` (south) of WGS84 / UTM zone ``zone``."""
    if not 1 <= zone <= 60:
        raise InputError(f"UTM zone must be 1..60, got {zone}")
    return f"EPSG:{(32600 if north else 32700) + zone}"


def parse_utm_epsg(crs: str | None) -> tuple[int, bool] | None:
    """``(zone, north)`` of a WGS84/UTM ``EPSG:326zz``/``EPSG:327zz`` string, else None."""
    if not crs or not crs.upper().startswith("EPSG:"):
        return None
    try:
        code = int(crs.split(":", 1)[1])
    except ValueError:
        return None
    if 32601 <= code <= 32660:
        return code - 32600, True
    if 32701 <= code <= 32760:
        return code - 32700, False
    return None


@functools.lru_cache(maxsize=64)
def _crs(crs: str) -> Any:
    import pyproj  # imported on first use: ~0.1 s, needed only by imports and run logs

    try:
        out = pyproj.CRS.from_user_input(crs)
    except pyproj.exceptions.CRSError as exc:
        raise GeoreferenceError(f"unknown coordinate system {crs!r}: {exc}") from None
    if out.is_geographic and crs.strip().upper() != WGS84:
        # Map positions are metres; a geographic CRS would silently take degrees as metres.
        raise GeoreferenceError(f"coordinate system {crs!r} is geographic, not a map projection")
    return out


def check_crs(crs: str, *, where: str) -> str:
    """``crs`` when PROJ knows it as a map projection; else :class:`GeoreferenceError` in one
    line beginning with ``where`` (the file and key that gave it)."""
    if not isinstance(crs, str) or not crs.strip():
        raise GeoreferenceError(f"{where}: an empty coordinate system; give one such as EPSG:32617")
    try:
        _crs(crs)
    except GeoreferenceError as exc:
        why = " ".join(str(exc).split())
        why = why if len(why) <= 200 else why[:197] + "..."
        raise GeoreferenceError(f"{where}: {why} (give one such as EPSG:32617)") from None
    return crs


def check_latlon(
    lat: float | None, lon: float | None, *, where: str, error: type = InputError
) -> None:
    """Refuse a latitude outside [-90, 90] or a longitude outside [-180, 180] degrees.

    Such a value is a typing or unit mistake (or a swapped pair), never a place: wrapping it
    into range would silently put the flight somewhere else. ``where`` names file and row.
    """
    for name, v, top in (("latitude", lat, 90.0), ("longitude", lon, 180.0)):
        if v is None:
            continue
        if not (math.isfinite(v) and -top <= v <= top):
            raise error(f"{where}: {name} {v:g} is outside [-{top:g}, {top:g}] degrees")


def known_crs(crs: str | None) -> bool:
    """Whether ``crs`` names a projected coordinate system PROJ can transform."""
    if not crs:
        return False
    try:
        _crs(crs)
    except GeoreferenceError:
        return False
    return True


@functools.lru_cache(maxsize=64)
def _transformer(src: str, dst: str) -> Any:
    import pyproj

    return pyproj.Transformer.from_crs(_crs(src), _crs(dst), always_xy=True)


@functools.lru_cache(maxsize=16)  # a pyproj Transformer takes milliseconds to build
def wgs84_transform(crs: str | None) -> Callable[[Any, Any], tuple[np.ndarray, np.ndarray]] | None:
    """``(easting, northing) -> (lon, lat)`` degrees for ``crs`` (None when ``crs`` is None).

    Any CRS pyproj knows is accepted; one it does not know raises :class:`GeoreferenceError`.
    """
    if not crs:
        return None
    from pyproj import CRS, Transformer
    from pyproj.exceptions import CRSError

    try:
        src = CRS.from_user_input(crs)
    except CRSError as exc:
        raise GeoreferenceError(f"CRS {crs!r} is not one pyproj knows: {exc}") from exc
    tr = Transformer.from_crs(src, WGS84, always_xy=True)

    def to_lonlat(e: Any, n: Any) -> tuple[np.ndarray, np.ndarray]:
        lon, lat = tr.transform(np.asarray(e, float), np.asarray(n, float))
        return np.asarray(lon, float), np.asarray(lat, float)

    return to_lonlat


def _transform(src: str, dst: str, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    import pyproj

    x, y = np.broadcast_arrays(x, y)
    shape = x.shape
    try:  # PROJ wants 1-D arrays of one length (0-d arrays are refused)
        u, v = _transformer(src, dst).transform(x.ravel(), y.ravel(), errcheck=True)
    except pyproj.exceptions.ProjError as exc:  # a point outside the projection's domain
        raise InputError(f"cannot transform coordinates from {src} to {dst}: {exc}") from None
    return np.asarray(u, dtype=float).reshape(shape), np.asarray(v, dtype=float).reshape(shape)


def _finite(a: Any, b: Any, what: str) -> tuple[np.ndarray, np.ndarray]:
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise InputError(f"{what} must be finite")
    return x, y


def to_wgs84(crs: str, easting: Any, northing: Any) -> tuple[np.ndarray, np.ndarray]:
    """WGS84 ``(lat, lon)`` degrees of map ``(easting, northing)`` in ``crs`` (arrays or
    scalars; float64 out, same shape). Raises :class:`GeoreferenceError` for an unknown CRS."""
    e, n = _finite(easting, northing, "map coordinates")
    lon, lat = _transform(crs, WGS84, e, n)
    return lat, lon


def from_wgs84(crs: str, lat: Any, lon: Any) -> tuple[np.ndarray, np.ndarray]:
    """Map ``(easting, northing)`` in ``crs`` of WGS84 ``lat``, ``lon`` degrees."""
    la, lo = _finite(lat, lon, "latitude/longitude")
    return _transform(WGS84, crs, lo, la)


def latlon_to_utm(
    lat: np.ndarray | float, lon: np.ndarray | float, *, zone: int, north: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """``(easting, northing)`` in metres of WGS84 degrees ``lat``, ``lon`` in UTM ``zone``.

    Points more than 20 degrees of longitude from the zone's central meridian, or beyond the
    UTM latitudes, are refused: such a zone is the wrong one for them.
    """
    la, lo = _finite(lat, lon, "latitude/longitude")
    lon0 = (zone - 1) * 6 - 180 + 3
    if np.any(np.abs(((lo - lon0 + 180.0) % 360.0) - 180.0) > 20.0):
        raise InputError(f"longitude too far from the central meridian of UTM zone {zone}")
    if np.any(np.abs(la) > 84.5):
        raise InputError("latitude outside the UTM range")
    return from_wgs84(utm_epsg(zone, north), la, lo)


def utm_to_latlon(
    easting: np.ndarray | float, northing: np.ndarray | float, *, zone: int, north: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """WGS84 ``(lat, lon)`` degrees of UTM ``(easting, northing)`` metres in ``zone``."""
    if not 1 <= int(zone) <= 60:
        raise InputError(f"UTM zone must be 1..60, got {zone}")
    return to_wgs84(utm_epsg(int(zone), north), easting, northing)
