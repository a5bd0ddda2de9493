"""Seeded flight paths that stay inside a box: the trajectories of :mod:`.overmap`.

Every planner gets the box the camera position may take (map metres, already shrunk by the
footprint), the path length the flight needs, the footprint ``(across, along)`` in metres and a
generator; it returns a :class:`~mlauvv.datasets.synthetic.trajectory.Trajectory` at least that
long whose points all lie inside the box (rounded turns cut corners inwards), or raises a
:class:`ConfigError` that says what to change.
"""

from __future__ import annotations

import math

import numpy as np

from mlauvv.datasets.synthetic.trajectory import Trajectory
from mlauvv.errors import ConfigError

TURN_RADIUS_M = 80.0
"""Turn radius of the paths (a small fixed-wing at ~20 m/s banks about 27 deg for it)."""

Box = tuple[float, float, float, float]


def _too_long(name: str, length: float, box: Box, most: float) -> ConfigError:
    w, h = box[2] - box[0], box[3] - box[1]
    return ConfigError(
        f"trajectory {name}: the flight needs {length:.0f} m of path but at most {most:.0f} m "
        f"fit in the {w:.0f} x {h:.0f} m area the camera may fly over; use fewer frames, a "
        "lower speed or altitude, or another trajectory"
    )


def straight(box: Box, length: float, footprint, rng: np.random.Generator) -> Trajectory:
    """One straight leg of ``length`` in a seeded direction, placed at random where it fits."""
    w, h = box[2] - box[0], box[3] - box[1]
    diag = math.hypot(w, h)
    if length > diag:
        raise _too_long("straight", length, box, diag)
    for _ in range(400):
        a = rng.uniform(0, 2 * math.pi)
        d = np.array([math.sin(a), math.cos(a)]) * max(length, 1.0)
        span = np.abs(d)
        if span[0] > w or span[1] > h:
            continue
        x0 = box[0] + rng.uniform(0, w - span[0]) + max(-d[0], 0)
        y0 = box[1] + rng.uniform(0, h - span[1]) + max(-d[1], 0)
        return Trajectory(((x0, y0), (x0 + d[0], y0 + d[1])))
    # Long legs fit only near the diagonal: fly it.
    s = (box[2] - box[0], box[3] - box[1])
    u = np.array(s) / diag * length
    x0, y0 = box[0] + (w - u[0]) / 2, box[1] + (h - u[1]) / 2
    return Trajectory(((x0, y0), (x0 + u[0], y0 + u[1])))


def lawnmower(box: Box, length: float, footprint, rng: np.random.Generator) -> Trajectory:
    """Parallel legs along the box's longer side, about 60 % of the footprint width apart
    (closer when that many legs do not fit), from a seeded corner; one leg at a seeded place
    when the flight is shorter than the box."""
    w, h = box[2] - box[0], box[3] - box[1]
    along_x = w >= h
    leg, room = (w, h) if along_x else (h, w)
    if length + 1.0 <= leg:
        legs, spacing, span = 1, 0.0, length + 1.0
    else:
        spacing = max(0.6 * footprint[0], 2.5 * TURN_RADIUS_M)
        # Each turn's rounding shortens the path by about the turn radius.
        legs = math.ceil((length + spacing) / (leg + spacing - TURN_RADIUS_M))
        smallest = TURN_RADIUS_M
        if (legs - 1) * spacing > room:
            spacing = room / (legs - 1)
        if spacing < smallest:
            most = leg + math.floor(room / smallest) * (leg + smallest - TURN_RADIUS_M)
            raise _too_long("lawnmower", length, box, most)
        span = leg
    flip_a, flip_b = bool(rng.integers(2)), bool(rng.integers(2))
    # Seeded placement of what the box leaves free: seeds fly over different ground.
    start = rng.uniform(0, leg - span)
    cross = rng.uniform(0, room) if legs == 1 else 0.0
    pts = []
    for i in range(legs):
        ends = (start, start + span)
        for a in ends[:: 1 if i % 2 == 0 else -1]:
            aa = leg - a if flip_a else a
            cc = room - i * spacing if flip_b else i * spacing
            if legs == 1:
                cc = cross
            pts.append((box[0] + aa, box[1] + cc) if along_x else (box[0] + cc, box[1] + aa))
    return Trajectory(tuple(pts), turn_radius=min(TURN_RADIUS_M, max(spacing, 1.0) / 2.2))


def loop(box: Box, length: float, footprint, rng: np.random.Generator) -> Trajectory:
    """Laps of the box's rim (a racetrack), from a seeded corner in a seeded direction."""
    corners = [(box[0], box[1]), (box[2], box[1]), (box[2], box[3]), (box[0], box[3])]
    w, h = box[2] - box[0], box[3] - box[1]
    if min(w, h) < 2 * TURN_RADIUS_M:
        raise _too_long("loop", length, box, 0.0)
    start = int(rng.integers(4))
    order = corners[start:] + corners[:start]
    if rng.integers(2):
        order = [order[0], *order[:0:-1]]
    lap = 2 * (w + h)
    laps = math.ceil(length / lap) + 1
    pts = tuple(order * laps + [order[0]])
    return Trajectory(pts, turn_radius=TURN_RADIUS_M)


def wander(box: Box, length: float, footprint, rng: np.random.Generator) -> Trajectory:
    """Random waypoints in the box, each at least a third of its smaller side from the last:
    turns of every angle, so headings of every direction."""
    w, h = box[2] - box[0], box[3] - box[1]
    gap = max(min(w, h) / 3, 1.0)
    pts = [(box[0] + rng.uniform(0, w), box[1] + rng.uniform(0, h))]
    total = 0.0
    while total < length + 4 * TURN_RADIUS_M:
        for _ in range(100):
            p = (box[0] + rng.uniform(0, w), box[1] + rng.uniform(0, h))
            if math.hypot(p[0] - pts[-1][0], p[1] - pts[-1][1]) >= gap:
                break
        total += math.hypot(p[0] - pts[-1][0], p[1] - pts[-1][1])
        pts.append(p)
    return Trajectory(tuple(pts), turn_radius=TURN_RADIUS_M)


TRAJECTORIES = {"lawnmower": lawnmower, "straight": straight, "loop": loop, "wander": wander}
"""Trajectory name -> planner."""


def plan_path(
    name: str, box: Box, length: float, footprint: tuple[float, float], rng: np.random.Generator
) -> Trajectory:
    """The path of planner ``name`` (see :data:`TRAJECTORIES`), checked to be long enough."""
    if name not in TRAJECTORIES:
        raise ConfigError(f"unknown trajectory {name!r}; valid: {', '.join(TRAJECTORIES)}")
    path = TRAJECTORIES[name](box, length, footprint, rng)
    if path.length + 1e-6 < length:
        raise _too_long(name, length, box, path.length)
    return path
