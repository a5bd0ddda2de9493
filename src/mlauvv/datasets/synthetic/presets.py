"""Named configurations of synthetic flights, and keyword overrides of them.

``default`` follows the papers' RMAX flight: 1,443 frames over ~1 km at 3 m/s from 60 m,
288x360 frames at 0.12 m/px (fx = 500 px), a 1 km² world whose reference is 0.5 m/px. Its
frame interval is 1000 m / 3 m/s / 1442 ≈ 0.231 s (about 4.3 frames/s). ``small`` is a 40-frame
flight over a 300x240 m world for tests.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from mlauvv.datasets.synthetic.scene import WorldConfig
from mlauvv.datasets.synthetic.trajectory import Trajectory, lawnmower, straight
from mlauvv.errors import ConfigError


@dataclass(frozen=True)
class SyntheticConfig:
    """Everything that defines a synthetic flight besides its seed."""

    world: WorldConfig = field(default_factory=WorldConfig)
    trajectory: Trajectory = field(
        default_factory=lambda: Trajectory(
            ((325.0, 425.0), (675.0, 425.0), (675.0, 575.0), (325.0, 575.0), (325.0, 760.0))
        )
    )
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
        ):
            if getattr(self, k) < 0:
                raise ConfigError(f"synthetic: {k} must be >= 0, got {getattr(self, k)}")


def _small() -> SyntheticConfig:
    world = WorldConfig(
        width_m=300.0,
        height_m=240.0,
        road_spacing_m=150.0,
        farmsteads_per_km2=40.0,
        village=False,
        ponds_per_km2=0.0,
    )
    path = Trajectory(((80.0, 105.0), (190.0, 105.0), (190.0, 160.0)))
    return SyntheticConfig(world=world, trajectory=path, n_frames=40, frame_interval=1.0)


PRESETS: dict[str, Any] = {
    "default": SyntheticConfig,
    "small": _small,
    "straight": lambda: SyntheticConfig(
        trajectory=straight((100.0, 500.0), 90.0, 800.0), n_frames=267, frame_interval=1.0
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
    if "blur_sigma" in flight_kw:
        flight_kw["blur_sigma"] = tuple(float(v) for v in flight_kw["blur_sigma"])
    if world_kw:
        flight_kw["world"] = dataclasses.replace(flight_kw.get("world", cfg.world), **world_kw)
    return dataclasses.replace(cfg, **flight_kw)
