"""Named configurations of synthetic flights, and keyword overrides of them.

``default`` follows the papers' RMAX flight: 1,443 frames over ~1 km at 3 m/s from 60 m,
288x360 frames at 0.12 m/px (fx = 500 px), a 1 km² world whose reference is 0.5 m/px; the
path's shape is fixed and :class:`Placed` moves it to where it sees every land-cover class. Its
frame interval is 1000 m / 3 m/s / 1442 ≈ 0.231 s (about 4.3 frames/s). ``small`` is a 48-frame
flight over a 300x240 m world for tests and demos; its path is planned on the scene (:func:`tour`)
to meet every land-cover class (seed 0 does; a few seeds miss one class, e.g. 5 and 13).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from mlauvv.datasets.synthetic.paint import LABEL_CODES, paint_labels
from mlauvv.datasets.synthetic.scene import Scene, WorldConfig
from mlauvv.datasets.synthetic.trajectory import Trajectory, lawnmower, straight
from mlauvv.errors import ConfigError


@dataclass(frozen=True)
class SyntheticConfig:
    """Everything that defines a synthetic flight besides its seed."""

    world: WorldConfig = field(default_factory=WorldConfig)
    trajectory: Trajectory | Callable[[Scene], Trajectory] = field(
        default_factory=lambda: Placed(
            Trajectory(
                ((325.0, 425.0), (675.0, 425.0), (675.0, 575.0), (325.0, 575.0), (325.0, 760.0))
            )
        )
    )
    """The path, or a planner ``scene -> Trajectory`` (see :func:`tour`)."""
    n_frames: int = 1443
    speed: float = 3.0
    """Ground speed, m/s."""
    frame_interval: float = 1000.0 / 3.0 / 1442
    """Seconds between frames."""
    altitude: float = 60.0
    """Nominal height above ground, m."""
    width: int = 360
    height: int = 288
    focal_px: float = 500.0
    altitude_jitter_m: float = 1.0
    """Amplitude of the slow true-altitude wander around ``altitude``."""
    yaw_jitter_deg: float = 2.0
    """Amplitude of the slow true-heading wander (crab) around the direction of travel."""
    cross_track_m: float = 1.5
    """Amplitude of the slow sideways wander off the planned path."""
    heading_prior_std_deg: float = 1.0
    """White noise of the heading prior (compass) around the true heading."""
    altitude_prior_std_m: float = 0.5
    """White noise of the altitude prior (barometer) around the true altitude."""
    altitude_prior_bias_m: float = 0.0
    """Constant offset of the altitude prior from the true altitude (a barometer's error, or
    ground higher than the take-off point); negative: the prior says lower than truth."""
    heading_prior: bool = True
    """Write heading priors; False: no heading at all (None on every frame, no CSV column)."""
    pitch_jitter_deg: float = 0.0
    """Amplitude of the slow true-pitch wander (deg, nose up positive); 0: a level camera."""
    roll_jitter_deg: float = 0.0
    """Amplitude of the slow true-roll wander (deg, right wing down positive)."""
    motion_blur_px: tuple[float, float] = (0.0, 0.0)
    """Per-frame motion-blur length range (px) along the direction of travel."""
    exposure_jitter: float = 0.08
    """Amplitude of the slow auto-exposure gain wander (relative)."""
    noise_std: float = 2.0
    blur_sigma: tuple[float, float] = (0.3, 0.8)
    vignetting: float = 0.25
    detail: bool = True
    color: bool = False
    """BGR frames and reference when True, gray otherwise."""
    reference_gsd: float = 0.5
    reference_blur_m: float = 0.35
    reference_noise_std: float = 3.0
    misregistration_m: float = 1.0
    label_min_fraction: float = 0.02
    """A frame is labelled with the highest-precedence class covering at least this share of its footprint."""

    def __post_init__(self) -> None:
        if self.n_frames < 1:
            raise ConfigError(f"synthetic: n_frames must be >= 1, got {self.n_frames}")
        if not (
            self.speed > 0 and self.frame_interval > 0 and self.altitude > 1 and self.focal_px > 0
        ):
            raise ConfigError(
                "synthetic: speed, frame_interval, focal_px must be > 0 and altitude > 1 m"
            )
        if self.width < 8 or self.height < 8:
            raise ConfigError(
                f"synthetic: frame size must be at least 8x8, got {self.width}x{self.height}"
            )
        if max(self.pitch_jitter_deg, self.roll_jitter_deg) > 20:
            raise ConfigError(
                "synthetic: pitch_jitter_deg and roll_jitter_deg must be <= 20 deg (the wander "
                "peaks at about 1.4x its amplitude)"
            )
        if not 0 < self.label_min_fraction <= 1:
            raise ConfigError(
                f"synthetic: label_min_fraction must be in (0, 1], got {self.label_min_fraction}"
            )
        for k in (
            "altitude_jitter_m",
            "yaw_jitter_deg",
            "cross_track_m",
            "heading_prior_std_deg",
            "altitude_prior_std_m",
            "exposure_jitter",
            "pitch_jitter_deg",
            "roll_jitter_deg",
        ):
            if getattr(self, k) < 0:
                raise ConfigError(f"synthetic: {k} must be >= 0, got {getattr(self, k)}")


def _footprint_labels(scene: Scene, box_m: float, min_fraction: float) -> np.ndarray:
    """Label code (see :data:`~.paint.LABEL_CODES`) of a ``box_m`` square footprint centred on
    each 1 m cell, by the papers' precedence."""
    labels = paint_labels(scene, 1.0)
    k = max(1, round(box_m))
    out = np.full(labels.shape, LABEL_CODES["smooth"], np.uint8)
    for name in ("road", "crossroad", "building"):  # lowest first: higher classes overwrite
        frac = cv2.blur((labels == LABEL_CODES[name]).astype(np.float32), (k, k))
        out[frac >= min_fraction] = LABEL_CODES[name]
    return out


@dataclass(frozen=True)
class Placed:
    """A planner that keeps a path's shape and moves it (by whole ``step_m`` up to ``search_m``
    metres east and north) to where its frames see every land-cover class best.

    Fixed waypoints fall on a random world; without this, a seed's roads may miss the path's
    crossroads altogether. The score is the sum over classes of ``min(share / target, 1)``,
    with shares from a footprint label map sampled along the path; ties go to the smallest
    move. Waypoints stay ``margin`` metres inside the world.
    """

    path: Trajectory
    search_m: float = 160.0
    step_m: float = 10.0
    margin: float = 32.0
    targets: tuple[float, float, float, float] = (0.12, 0.06, 0.15, 0.35)
    """Wanted share of building, crossroad, road, smooth frames."""

    def __call__(self, scene: Scene) -> Trajectory:
        cfg = scene.config
        codes = _footprint_labels(scene, 30.0, 0.03)
        pts = np.asarray(self.path.waypoints, float)
        line, _ = self.path.sample(np.linspace(0, self.path.length, 400))
        k = int(self.search_m // self.step_m)
        moves = np.arange(-k, k + 1) * self.step_m
        dx, dy = (m.ravel() for m in np.meshgrid(moves, moves))
        ok = (
            (pts[:, 0].min() + dx >= self.margin)
            & (pts[:, 0].max() + dx <= cfg.width_m - self.margin)
            & (pts[:, 1].min() + dy >= self.margin)
            & (pts[:, 1].max() + dy <= cfg.height_m - self.margin)
        )
        if not ok.any():
            return self.path
        dx, dy = dx[ok], dy[ok]
        h, w = codes.shape
        col = np.clip((line[None, :, 0] + dx[:, None]).astype(int), 0, w - 1)
        row = np.clip((cfg.height_m - line[None, :, 1] - dy[:, None]).astype(int), 0, h - 1)
        seen = codes[row, col]
        score = np.zeros(len(dx))
        for name, target in zip(
            ("building", "crossroad", "road", "smooth"), self.targets, strict=True
        ):
            share = np.mean(seen == LABEL_CODES[name], axis=1)
            score += np.minimum(share / target, 1.0)
        score -= 1e-6 * np.hypot(dx, dy)  # ties: the smallest move
        best = int(np.argmax(score))
        return Trajectory(
            tuple((float(x + dx[best]), float(y + dy[best])) for x, y in pts),
            self.path.turn_radius,
        )


def tour(scene: Scene, *, margin: float = 32.0, leg: float = 35.0) -> Trajectory:
    """A path through every land-cover class, in the order smooth, building, crossroad, road,
    about ``leg`` metres apart, found on the footprint label map around the crossing nearest
    the world centre; then on to the world's edge and its farthest corner so that longer
    flights fit. Waypoints stay ``margin`` metres inside the world so that the frame footprints
    do too."""
    cfg = scene.config
    lo, hi = np.array([margin, margin]), np.array([cfg.width_m - margin, cfg.height_m - margin])
    # Inner square for the classes a frame must contain, outer one for smooth (which must not).
    inner = _footprint_labels(scene, 30.0, 0.03)
    outer = _footprint_labels(scene, 46.0, 0.01)
    rows, cols = np.mgrid[0 : inner.shape[0], 0 : inner.shape[1]]
    xy = np.column_stack([(cols.ravel() + 0.5), cfg.height_m - (rows.ravel() + 0.5)])
    inside = np.all((xy >= lo) & (xy <= hi), axis=1)

    def cells(code_map: np.ndarray, name: str) -> np.ndarray:
        return xy[inside & (code_map.ravel() == LABEL_CODES[name])]

    def nearest(cands: np.ndarray, to: np.ndarray, at_least: float) -> np.ndarray | None:
        d = np.hypot(*(cands - to).T)
        d[d < at_least] = np.inf
        return cands[int(np.argmin(d))] if len(d) and np.isfinite(d).any() else None

    centre = np.array([cfg.width_m, cfg.height_m]) / 2
    way: list[np.ndarray] = []
    cross = nearest(cells(inner, "crossroad"), centre, 0.0)
    if cross is not None:
        centres = np.array([b.polygon.mean(0) for b in scene.buildings]).reshape(-1, 2)
        house = nearest(centres[np.all((centres >= lo) & (centres <= hi), axis=1)], cross, leg)
        field = None if house is None else nearest(cells(outer, "smooth"), house, 1.6 * leg)
        way = [p for p in (field, house, cross) if p is not None]
        roads = cells(inner, "road")
        ring = roads[np.abs(np.hypot(*(roads - cross).T) - leg) < 5.0]
        if len(ring):  # the road cell on the ring farthest from where we came from
            way.append(ring[np.argmax(np.hypot(*(ring - way[0]).T))])
    if len(way) < 2:  # no crossing or nothing around it: cross the world
        way = [np.array([lo[0], centre[1]]), np.array([hi[0], centre[1]])]
    # Then on to the world's edge and to the farthest corner, so that longer flights fit; the
    # path does not depend on the flight's length, so a shorter flight is a prefix of a longer.
    d = way[-1] - way[-2]
    step = d / max(math.hypot(*d), 1e-9)
    with np.errstate(divide="ignore"):
        room = np.where(step > 0, (hi - way[-1]) / step, (lo - way[-1]) / step)
    ahead = way[-1] + step * float(np.min(room[np.abs(step) > 1e-9]))
    if math.hypot(*(ahead - way[-1])) > 1.0:
        way.append(ahead)
    corners = [np.array([x, y]) for x in (lo[0], hi[0]) for y in (lo[1], hi[1])]
    way.append(max(corners, key=lambda c: float(np.hypot(*(c - way[-1])))))
    return Trajectory(tuple((float(x), float(y)) for x, y in way))


def _small() -> SyntheticConfig:
    world = WorldConfig(
        width_m=300.0,
        height_m=240.0,
        road_spacing_m=150.0,
        farmsteads_per_km2=40.0,
        village=False,
        ponds_per_km2=0.0,
    )
    return SyntheticConfig(world=world, trajectory=tour, n_frames=48, frame_interval=1.0)


PRESETS: dict[str, Any] = {
    "default": SyntheticConfig,
    "small": _small,
    "straight": lambda: SyntheticConfig(
        trajectory=Placed(straight((100.0, 500.0), 90.0, 800.0)), n_frames=267, frame_interval=1.0
    ),
    "lawnmower": lambda: SyntheticConfig(
        trajectory=lawnmower((150.0, 150.0), 700.0, 30.0, 8), n_frames=1900, frame_interval=1.0
    ),
}
"""Preset name -> factory of its :class:`SyntheticConfig`."""


def make_config(preset: str = "default", **overrides: Any) -> SyntheticConfig:
    """The config of ``preset`` with ``overrides`` applied.

    Override keys are :class:`SyntheticConfig` fields or :class:`WorldConfig` fields (e.g.
    ``width_m``, ``gsd``, ``road_spacing_m``); ``waypoints=[(x, y), ...]`` replaces the path.
    """
    if preset not in PRESETS:
        raise ConfigError(
            f"synthetic: unknown preset {preset!r}; valid: {', '.join(sorted(PRESETS))}"
        )
    cfg = PRESETS[preset]()
    top = {f.name for f in dataclasses.fields(SyntheticConfig)} - {"world", "trajectory"}
    world_keys = {f.name for f in dataclasses.fields(WorldConfig)}
    flight_kw, world_kw = {}, {}
    for key, value in overrides.items():
        if value is None:
            continue
        if key in top:
            flight_kw[key] = value
        elif key in world_keys:
            world_kw[key] = value
        elif key == "waypoints":
            flight_kw["trajectory"] = Trajectory(tuple((float(x), float(y)) for x, y in value))
        elif key in ("world", "trajectory"):
            flight_kw[key] = value
        else:
            valid = ", ".join(sorted(top | world_keys | {"waypoints", "world", "trajectory"}))
            raise ConfigError(f"synthetic: unknown option {key!r}; valid: {valid}")
    for key in ("blur_sigma", "motion_blur_px"):
        if key in flight_kw:
            flight_kw[key] = tuple(float(v) for v in flight_kw[key])
    if world_kw:
        flight_kw["world"] = dataclasses.replace(flight_kw.get("world", cfg.world), **world_kw)
    return dataclasses.replace(cfg, **flight_kw)
