"""The heading seen from the track: accepted fixes against VO integrated between them."""

from __future__ import annotations

import math
from dataclasses import dataclass

from mlauvv.framework.navigation.heading import wrap180

LENGTH_TOLERANCE = 0.1
"""Largest relative difference between the distance VO flew and the one the fixes show."""
TRACK_FLOOR_DEG = 2.0
"""A track heading is never taken as better than this (fix covariances are optimistic)."""


@dataclass
class TrackHeading:
    """The heading seen from the track: accepted fixes against VO integrated between them.

    VO's displacements are turned into map axes with the state's heading; if that heading is
    off by ``delta``, their sum between two accepted fixes points ``delta`` away from the line
    between the fixes. Over a baseline of ``min_baseline_m`` or more this measures the heading
    without any rotation search in the fix (a fix 1 m off over a 30 m baseline: 2 deg). A frame
    that VO could not measure breaks the chain; a relocalisation restarts it.
    """

    min_baseline_m: float
    anchor: tuple[float, float] | None = None
    anchor_var: float = 0.0
    moved: tuple[float, float] = (0.0, 0.0)
    moved_var: float = 0.0
    pending: float | None = None
    """A track heading the state refused as too far off, waiting for the next to agree."""

    def restart(self, position=None, var: float = 0.0) -> None:
        self.anchor = None if position is None else (float(position[0]), float(position[1]))
        self.anchor_var, self.moved, self.moved_var = float(var), (0.0, 0.0), 0.0

    def add_vo(self, displacement, var: float) -> None:
        """A valid VO displacement (map metres, turned with the state's heading)."""
        self.moved = (
            self.moved[0] + float(displacement[0]),
            self.moved[1] + float(displacement[1]),
        )
        self.moved_var += max(float(var), 0.0)

    def add_fix(self, position, var: float) -> tuple[float, float] | None:
        """An accepted fix: ``(delta_deg, sigma_deg)`` of the heading error when the baseline
        since the anchor is long enough (the fix then becomes the anchor), else None."""
        if self.anchor is None:
            self.restart(position, var)
            return None
        fe, fn = float(position[0]) - self.anchor[0], float(position[1]) - self.anchor[1]
        base = math.hypot(fe, fn)
        spread = math.sqrt(self.anchor_var + max(float(var), 0.0) + self.moved_var)
        vo_len = math.hypot(*self.moved)
        if base < max(self.min_baseline_m, 8.0 * spread):
            return None
        if abs(vo_len / base - 1.0) > LENGTH_TOLERANCE:
            # VO and the fixes disagree on the distance flown: one of the fixes is a false
            # match that passed the gate (seen on the synthetic world: 20-30 m off). Skip.
            self.restart(position, var)
            return None
        # Bearings clockwise from north: atan2(east, north).
        delta = wrap180(math.degrees(math.atan2(fe, fn) - math.atan2(*self.moved)))
        sigma = max(math.degrees(spread / base), TRACK_FLOOR_DEG)
        self.restart(position, var)
        return delta, sigma
