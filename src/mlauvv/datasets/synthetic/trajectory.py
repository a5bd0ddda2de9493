"""Flight paths over a world: straight legs through waypoints with rounded turns.

Positions are local metres (x east, y north, origin at the world's south-west corner). The
heading of a path point is the direction of travel, degrees clockwise from north.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mlauvv.datasets.synthetic import _geom as g
from mlauvv.errors import ConfigError


@dataclass(frozen=True)
class Trajectory:
    """A path through ``waypoints`` (local metres); turns are rounded with ``turn_radius``."""

    waypoints: tuple[tuple[float, float], ...]
    turn_radius: float = 8.0

    def __post_init__(self) -> None:
        pts = np.asarray(self.waypoints, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
            raise ConfigError(
                f"trajectory: need at least two (x, y) waypoints, got {self.waypoints!r}"
            )
        if not np.all(np.isfinite(pts)):
            raise ConfigError("trajectory: waypoints must be finite")
        if np.any(np.hypot(*np.diff(pts, axis=0).T) < 1e-6):
            raise ConfigError("trajectory: consecutive waypoints must differ")

    def polyline(self) -> np.ndarray:
        """Dense ``(k, 2)`` path: each inner corner cut at ``turn_radius`` then smoothed."""
        pts = np.asarray(self.waypoints, dtype=float)
        out = [pts[0]]
        for i in range(1, len(pts) - 1):
            a, b = pts[i] - pts[i - 1], pts[i + 1] - pts[i]
            r = min(self.turn_radius, 0.45 * np.hypot(*a), 0.45 * np.hypot(*b))
            out += [pts[i] - a / np.hypot(*a) * r, pts[i] + b / np.hypot(*b) * r]
        out.append(pts[-1])
        return g.chaikin(np.array(out), 4)

    @property
    def length(self) -> float:
        return float(g.arc_lengths(self.polyline())[-1])

    def sample(self, distance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions ``(n, 2)`` and headings ``(n,)`` (deg) at arc lengths ``distance (n,)``."""
        line = self.polyline()
        s = g.arc_lengths(line)
        d = np.asarray(distance, dtype=float)
        if np.any(d < -1e-9) or np.any(d > s[-1] + 1e-6):
            raise ConfigError(
                f"trajectory: {d.max():.1f} m asked of a {s[-1]:.1f} m path; shorten the flight or lengthen the path"
            )
        xy = np.column_stack([np.interp(d, s, line[:, 0]), np.interp(d, s, line[:, 1])])
        # Heading from the local tangent (central difference over +-0.5 m).
        a = np.column_stack([np.interp(d - 0.5, s, line[:, 0]), np.interp(d - 0.5, s, line[:, 1])])
        b = np.column_stack([np.interp(d + 0.5, s, line[:, 0]), np.interp(d + 0.5, s, line[:, 1])])
        t = b - a
        return xy, np.degrees(np.arctan2(t[:, 0], t[:, 1])) % 360.0


def straight(start: tuple[float, float], heading_deg: float, length: float) -> Trajectory:
    """One straight leg of ``length`` metres from ``start`` towards ``heading_deg``."""
    h = math.radians(heading_deg)
    end = (start[0] + length * math.sin(h), start[1] + length * math.cos(h))
    return Trajectory(((float(start[0]), float(start[1])), end))


def lawnmower(
    start: tuple[float, float],
    leg_length: float,
    spacing: float,
    n_legs: int,
    *,
    heading_deg: float = 90.0,
) -> Trajectory:
    """A survey pattern: ``n_legs`` parallel legs ``spacing`` apart, alternating direction.

    The first leg flies towards ``heading_deg``; successive legs step to its left.
    """
    if n_legs < 1 or leg_length <= 0 or spacing <= 0:
        raise ConfigError("lawnmower: need n_legs >= 1, leg_length > 0, spacing > 0")
    h = math.radians(heading_deg)
    fwd = np.array([math.sin(h), math.cos(h)])
    left = np.array([-fwd[1], fwd[0]])
    pts = []
    p = np.asarray(start, dtype=float)
    for i in range(n_legs):
        d = fwd if i % 2 == 0 else -fwd
        pts += [p, p + d * leg_length]
        p = p + d * leg_length + left * spacing
    return Trajectory(
        tuple((float(x), float(y)) for x, y in pts), turn_radius=min(8.0, spacing / 2.5)
    )


def wander(
    rng: np.random.Generator, t: np.ndarray, amplitude: float, periods: tuple[float, float]
) -> np.ndarray:
    """A slow, smooth seeded wiggle of about ``amplitude``: three sinusoids of random period
    (seconds, drawn in ``periods``) over the times ``t``. Always draws the same numbers, so that
    an amplitude of 0 does not shift what ``rng`` draws next."""
    p = rng.uniform(*periods, 3)
    phase = rng.uniform(0, 2 * math.pi, 3)
    w = np.sin(2 * math.pi * t[:, None] / p[None, :] + phase[None, :]).sum(axis=1)
    return amplitude * w / math.sqrt(1.5 * 3)
