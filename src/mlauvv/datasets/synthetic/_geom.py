"""Small planar-geometry helpers for the scene generator (local metres, x east, y north)."""

from __future__ import annotations

import math

import numpy as np


def rotated_rect(center: np.ndarray, length: float, width: float, angle_deg: float) -> np.ndarray:
    """Corners ``(4, 2)`` of a rectangle whose long side points ``angle_deg`` from east (CCW)."""
    a = math.radians(angle_deg)
    u = np.array([math.cos(a), math.sin(a)]) * (length / 2)
    v = np.array([-math.sin(a), math.cos(a)]) * (width / 2)
    c = np.asarray(center, dtype=float)
    return np.array([c - u - v, c + u - v, c + u + v, c - u + v])


def point_polyline_distance(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    """Distance of each of ``points (n, 2)`` to the polyline ``line (k, 2)``; returns ``(n,)``."""
    p = np.atleast_2d(np.asarray(points, dtype=float))[:, None, :]
    a, b = line[:-1][None], line[1:][None]
    ab = b - a
    t = np.clip(np.sum((p - a) * ab, axis=2) / np.maximum(np.sum(ab * ab, axis=2), 1e-12), 0, 1)
    closest = a + t[..., None] * ab
    return np.sqrt(np.min(np.sum((p - closest) ** 2, axis=2), axis=1))


def polyline_intersections(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """All crossing points ``(m, 2)`` of two polylines (segments of one against the other)."""
    a, b = p[:-1][:, None], p[1:][:, None]
    c, d = q[:-1][None], q[1:][None]
    r, s = b - a, d - c
    denom = r[..., 0] * s[..., 1] - r[..., 1] * s[..., 0]
    ca = c - a
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (ca[..., 0] * s[..., 1] - ca[..., 1] * s[..., 0]) / denom
        u = (ca[..., 0] * r[..., 1] - ca[..., 1] * r[..., 0]) / denom
    ok = (np.abs(denom) > 1e-12) & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)
    pts = (a + t[..., None] * r)[ok]
    return pts.reshape(-1, 2)


def split_convex(poly: np.ndarray, point: np.ndarray, normal: np.ndarray) -> list[np.ndarray]:
    """Split a convex polygon ``(k, 2)`` by the line through ``point`` with ``normal``.

    Returns the two pieces (each a convex polygon), or ``[poly]`` when the line misses it.
    """
    side = (poly - point) @ normal
    pos: list[np.ndarray] = []
    neg: list[np.ndarray] = []
    k = len(poly)
    for i in range(k):
        p0, p1 = poly[i], poly[(i + 1) % k]
        s0, s1 = side[i], side[(i + 1) % k]
        (pos if s0 >= 0 else neg).append(p0)
        if (s0 >= 0) != (s1 >= 0):
            t = s0 / (s0 - s1)
            x = p0 + t * (p1 - p0)
            pos.append(x)
            neg.append(x)
    if len(pos) < 3 or len(neg) < 3:
        return [poly]
    return [np.array(pos), np.array(neg)]


def polygon_area(poly: np.ndarray) -> float:
    """Unsigned area of a simple polygon ``(k, 2)``."""
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def principal_angle(poly: np.ndarray) -> float:
    """Direction (radians from east) of a polygon's longest extent, by PCA of its vertices."""
    d = poly - poly.mean(axis=0)
    w, v = np.linalg.eigh(d.T @ d)
    major = v[:, int(np.argmax(w))]
    return math.atan2(major[1], major[0])


def chaikin(points: np.ndarray, iterations: int = 3) -> np.ndarray:
    """Corner-cut an open polyline ``(k, 2)`` (ends kept) into a smooth curve."""
    pts = np.asarray(points, dtype=float)
    for _ in range(iterations):
        q = 0.75 * pts[:-1] + 0.25 * pts[1:]
        r = 0.25 * pts[:-1] + 0.75 * pts[1:]
        mid = np.empty((2 * len(q), 2))
        mid[0::2], mid[1::2] = q, r
        pts = np.vstack([pts[:1], mid, pts[-1:]])
    return pts


def arc_lengths(points: np.ndarray) -> np.ndarray:
    """Cumulative arc length ``(k,)`` along a polyline, starting at 0."""
    seg = np.sqrt(np.sum(np.diff(points, axis=0) ** 2, axis=1))
    return np.concatenate([[0.0], np.cumsum(seg)])


def points_in_convex(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Bool ``(n,)``: is each of ``points (n, 2)`` inside the convex polygon ``poly (k, 2)``?"""
    edges = np.roll(poly, -1, axis=0) - poly
    rel = points[:, None, :] - poly[None]
    cross = edges[None, :, 0] * rel[..., 1] - edges[None, :, 1] * rel[..., 0]
    return np.all(cross >= 0, axis=1) | np.all(cross <= 0, axis=1)
