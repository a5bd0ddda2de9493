"""WGS84 latitude/longitude -> UTM, by Krüger's series for the transverse Mercator projection.

The 6th-order series in the third flattening ``n`` (Karney 2011, "Transverse Mercator with an
accuracy of a few nanometres", eqs. 7, 35 and 36 truncated at n^6) is accurate to well under a
millimetre within a UTM zone, which is what pyproj/PROJ compute too.
"""

from __future__ import annotations

import math

import numpy as np

from mlauvv.errors import InputError

_A = 6378137.0  # WGS84 semi-major axis (m)
_F = 1.0 / 298.257223563  # WGS84 flattening
_K0 = 0.9996  # UTM central scale factor
_E0 = 500000.0  # false easting (m)
_N0_SOUTH = 10000000.0  # false northing of southern zones (m)

_N = _F / (2.0 - _F)
_E = math.sqrt(_F * (2.0 - _F))  # first eccentricity
_RECT = (_A / (1.0 + _N)) * (1.0 + _N**2 / 4.0 + _N**4 / 64.0 + _N**6 / 256.0)
_ALPHA = (
    _N / 2 - 2 * _N**2 / 3 + 5 * _N**3 / 16 + 41 * _N**4 / 180 - 127 * _N**5 / 288
    + 7891 * _N**6 / 37800,
    13 * _N**2 / 48 - 3 * _N**3 / 5 + 557 * _N**4 / 1440 + 281 * _N**5 / 630
    - 1983433 * _N**6 / 1935360,
    61 * _N**3 / 240 - 103 * _N**4 / 140 + 15061 * _N**5 / 26880 + 167603 * _N**6 / 181440,
    49561 * _N**4 / 161280 - 179 * _N**5 / 168 + 6601661 * _N**6 / 7257600,
    34729 * _N**5 / 80640 - 3418889 * _N**6 / 1995840,
    212378941 * _N**6 / 319334400,
)  # fmt: skip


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


def latlon_to_utm(
    lat: np.ndarray | float, lon: np.ndarray | float, *, zone: int, north: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """``(easting, northing)`` in metres of WGS84 degrees ``lat``, ``lon`` in UTM ``zone``.

    Accepts scalars or arrays (float64 out, same shape). Points more than ~20 degrees of
    longitude from the zone's central meridian are refused (the series diverges).
    """
    phi = np.radians(np.asarray(lat, dtype=float))
    lam0 = math.radians((zone - 1) * 6 - 180 + 3)
    dlam = np.asarray(lon, dtype=float)
    dlam = np.radians(((dlam - math.degrees(lam0) + 180.0) % 360.0) - 180.0)
    if not (np.all(np.isfinite(phi)) and np.all(np.isfinite(dlam))):
        raise InputError("latitude/longitude must be finite")
    if np.any(np.abs(dlam) > math.radians(20.0)):
        raise InputError(f"longitude too far from the central meridian of UTM zone {zone}")
    if np.any(np.abs(phi) > math.radians(84.5)):
        raise InputError("latitude outside the UTM range")
    s = np.sin(phi)
    t = np.sinh(np.arctanh(s) - _E * np.arctanh(_E * s))  # tan of the conformal latitude
    xi_p = np.arctan2(t, np.cos(dlam))
    eta_p = np.arctanh(np.sin(dlam) / np.sqrt(1.0 + t * t))
    xi, eta = xi_p.copy(), eta_p.copy()
    for j, a in enumerate(_ALPHA, start=1):
        xi = xi + a * np.sin(2 * j * xi_p) * np.cosh(2 * j * eta_p)
        eta = eta + a * np.cos(2 * j * xi_p) * np.sinh(2 * j * eta_p)
    easting = _E0 + _K0 * _RECT * eta
    northing = _K0 * _RECT * xi + (0.0 if north else _N0_SOUTH)
    return easting, northing
