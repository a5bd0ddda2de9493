"""Map metres of a run to WGS84 (pyproj) and the run's real time, for Foxglove and GIS exports.

A run's metadata names its flight's CRS (``flight.crs``) and, when the flight knows when it
flew, ``flight.time_origin_ns`` (Unix ns of its time 0; see :func:`time_origin_ns`).
"""

from __future__ import annotations

import math
from datetime import UTC, datetime
from typing import Any

import numpy as np

from mlauvv.framework.core.geo import wgs84_transform as wgs84_transform  # re-exported

CHI2_2DOF_95 = 5.991464547107979
"""95 % quantile of the chi-square distribution with 2 degrees of freedom."""


def time_origin_ns(meta: dict[str, Any] | None) -> int | None:
    """Unix time (ns) of a flight's time 0 from its metadata, or None when it is not known.

    ``time_origin_ns`` (an integer) wins; else ``time_origin`` as ISO 8601 (``flight import``
    writes the first frame's date there; a time without a zone is taken as UTC).
    """
    meta = meta or {}
    v = meta.get("time_origin_ns")
    if isinstance(v, int) and not isinstance(v, bool) and v >= 0:
        return v
    text = meta.get("time_origin")
    if not isinstance(text, str) or not text:
        return None
    try:
        t = datetime.fromisoformat(text.replace("Z", "+00:00"))
    except ValueError:
        return None
    if t.tzinfo is None:
        t = t.replace(tzinfo=UTC)
    delta = t - datetime(1970, 1, 1, tzinfo=UTC)
    ns = (delta.days * 86400 + delta.seconds) * 1_000_000_000 + delta.microseconds * 1000
    return ns if ns >= 0 else None


def ellipse95(cov: Any) -> tuple[float, float, float]:
    """``(semi_major_m, semi_minor_m, azimuth_deg)`` of the 95 % ellipse of a 2x2 covariance.

    The azimuth is the major axis's direction, degrees clockwise from north (grid north) in
    [0, 180). NaN when the covariance is missing or not finite.
    """
    c = np.asarray(cov, float) if cov is not None else np.full((2, 2), np.nan)
    if c.shape != (2, 2) or not np.isfinite(c).all():
        return math.nan, math.nan, math.nan
    vals, vecs = np.linalg.eigh((c + c.T) / 2)
    vals = np.clip(vals, 0.0, None)
    major = vecs[:, 1]
    az = math.degrees(math.atan2(major[0], major[1])) % 180.0
    return (math.sqrt(CHI2_2DOF_95 * vals[1]), math.sqrt(CHI2_2DOF_95 * vals[0]), az)


def ellipse_ring(centre: Any, cov: Any, n: int = 32) -> np.ndarray | None:
    """``(n + 1, 2)`` closed ring (map metres) of the 95 % ellipse, counter-clockwise."""
    a, b, az = ellipse95(cov)
    if not math.isfinite(a):
        return None
    t = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    th = math.radians(az)
    major, minor = np.array([math.sin(th), math.cos(th)]), np.array([math.cos(th), -math.sin(th)])
    # Counter-clockwise in east/north: minor is major turned clockwise, so walk the angle back.
    pts = (
        np.asarray(centre, float) + np.outer(a * np.cos(t), major) - np.outer(b * np.sin(t), minor)
    )
    return np.vstack([pts, pts[:1]])


def signed_area(ring: np.ndarray) -> float:
    """Shoelace area of a closed ring: positive when counter-clockwise (x east, y north)."""
    x, y = ring[:, 0], ring[:, 1]
    return 0.5 * float(np.sum(x[:-1] * y[1:] - x[1:] * y[:-1]))
