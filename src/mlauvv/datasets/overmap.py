"""Flights rendered over any georeferenced orthophoto, with another image as their reference.

``render_overmap(world, reference, seed=1, altitude=600)`` flies a seeded trajectory over
``world`` (a north-up GeoTIFF or world-filed image, e.g. NAIP 2010) and returns a lazy
:class:`~mlauvv.framework.core.types.Flight` whose reference is ``reference`` (the same place on
another date, e.g. NAIP 2020) cropped to the overlap of both, keeping its own pixel grid so its
georeference stays exact. Frames are rendered on access by the synthetic world's camera
(:class:`~mlauvv.datasets.synthetic.camera.FrameRenderer`): perspective roll and pitch, optical
and motion blur, vignetting, exposure wander, sensor noise.

Truth and priors follow the synthetic world (:mod:`mlauvv.datasets.synthetic.flight`):
``FrameRecord.position`` is the TRUE ground point below the camera; ``altitude`` and
``heading`` are PRIORS carrying the configured errors (see
:func:`~mlauvv.datasets.synthetic.flight.draw_priors`); the true heading, altitude, pitch and
roll are in :attr:`OvermapFlight.truth`. Every random quantity comes from
``SeedSequence(seed, spawn_key=(stream, ...))``, so frames do not depend on reading order.

The default camera (360x288 px, fx = 240 px) sees about 900 x 720 m from 600 m (2.5 m/px).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mlauvv.datasets.overmap_paths import TRAJECTORIES, plan_path
from mlauvv.datasets.synthetic.camera import CameraEffects, FrameRenderer
from mlauvv.datasets.synthetic.flight import FlightTruth, draw_priors, jittered_truth, max_tilt
from mlauvv.datasets.synthetic.projection import footprint_radius
from mlauvv.datasets.synthetic.world import (
    STREAM_FRAME,
    STREAM_TRAJECTORY,
    WorldRaster,
    stream_rng,
)
from mlauvv.errors import ConfigError, DataError, GeoreferenceError, InputError
from mlauvv.framework.core.types import CameraIntrinsics, Flight, FrameRecord, ReferenceMap

WANDER_PEAK = 3 / math.sqrt(4.5)
"""The wander of amplitude 1 never exceeds this (three unit sinusoids over sqrt(4.5))."""


@dataclass(frozen=True)
class OvermapConfig:
    """Everything that defines a flight over an orthophoto besides the images and the seed.

    Field names match :class:`~mlauvv.datasets.synthetic.presets.SyntheticConfig` where the
    meaning is the same, so one set of options drives both renderers.
    """

    altitude: float = 600.0
    """Nominal true height above ground, m."""
    n_frames: int = 150
    width: int = 360
    height: int = 288
    focal_px: float = 240.0
    """fx = fy in pixels; 240 px at 600 m gives 2.5 m/px, a 900 x 720 m footprint."""
    speed: float = 20.0
    """Ground speed, m/s (a small fixed-wing)."""
    frame_interval: float = 1.0
    """Seconds between frames."""
    trajectory: str = "lawnmower"
    """One of :data:`~mlauvv.datasets.overmap_paths.TRAJECTORIES`."""
    margin_m: float = 20.0
    """Every footprint stays this far inside the overlap of world and reference."""
    cross_track_m: float = 5.0
    yaw_jitter_deg: float = 2.0
    """Amplitude of the slow crab (true heading minus course)."""
    altitude_jitter_m: float = 5.0
    exposure_jitter: float = 0.08
    pitch_jitter_deg: float = 0.3
    """Amplitude of the slow true pitch wander (a stabilised camera); 0: level."""
    roll_jitter_deg: float = 0.3
    heading_prior_std_deg: float = 3.0
    """White error of the heading prior (a magnetometer)."""
    heading_prior: bool = True
    """False: no heading prior at all (no heading column in poses.csv)."""
    altitude_prior_bias_m: float = 5.0
    """Offset of the altitude prior (barometer offset, unknown ground height)."""
    altitude_prior_std_m: float = 2.0
    noise_std: float = 2.0
    blur_sigma: tuple[float, float] = (0.3, 0.8)
    vignetting: float = 0.25
    motion_blur_px: tuple[float, float] = (0.0, 1.5)
    color: bool = False
    """BGR frames when True (and the world has colour), gray otherwise."""

    def __post_init__(self) -> None:
        if self.n_frames < 1:
            raise ConfigError(f"overmap: n_frames must be >= 1, got {self.n_frames}")
        for k in ("altitude", "focal_px", "speed", "frame_interval"):
            v = getattr(self, k)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"overmap: {k} must be a positive number, got {v!r}")
        if self.width < 16 or self.height < 16:
            raise ConfigError(
                f"overmap: frame size must be >= 16x16, got {self.width}x{self.height}"
            )
        if self.trajectory not in TRAJECTORIES:
            raise ConfigError(
                f"overmap: unknown trajectory {self.trajectory!r}; valid: {', '.join(TRAJECTORIES)}"
            )
        for k in (
            "margin_m",
            "cross_track_m",
            "yaw_jitter_deg",
            "altitude_jitter_m",
            "exposure_jitter",
            "pitch_jitter_deg",
            "roll_jitter_deg",
            "heading_prior_std_deg",
            "altitude_prior_std_m",
        ):
            if not getattr(self, k) >= 0:
                raise ConfigError(f"overmap: {k} must be >= 0, got {getattr(self, k)!r}")
        if max(self.pitch_jitter_deg, self.roll_jitter_deg) > 20:
            raise ConfigError("overmap: pitch_jitter_deg and roll_jitter_deg must be <= 20 deg")
        if self.altitude_jitter_m * WANDER_PEAK >= self.altitude:
            raise ConfigError("overmap: altitude_jitter_m would take the camera to the ground")
        # The effects validate their own ranges.
        self.effects()

    @property
    def camera(self) -> CameraIntrinsics:
        f = self.focal_px
        return CameraIntrinsics(
            f, f, (self.width - 1) / 2, (self.height - 1) / 2, self.width, self.height
        )

    def effects(self) -> CameraEffects:
        return CameraEffects(
            self.noise_std,
            (float(self.blur_sigma[0]), float(self.blur_sigma[1])),
            self.vignetting,
            False,  # an orthophoto holds its own detail; no procedural texture is added
            self.color,
            (float(self.motion_blur_px[0]), float(self.motion_blur_px[1])),
        )

    @property
    def path_length(self) -> float:
        return self.speed * self.frame_interval * (self.n_frames - 1)


def make_overmap_config(**options: Any) -> OvermapConfig:
    """An :class:`OvermapConfig` from keyword options (None values are left at the default);
    ``gsd`` (m/px at the nominal altitude) sets ``focal_px = altitude / gsd``."""
    opts = {k: v for k, v in options.items() if v is not None}
    gsd = opts.pop("gsd", None)
    names = {f.name for f in dataclasses.fields(OvermapConfig)}
    unknown = sorted(set(opts) - names)
    if unknown:
        raise ConfigError(
            f"overmap: unknown option {unknown[0]!r}; valid: {', '.join(sorted(names | {'gsd'}))}"
        )
    if gsd is not None:
        if "focal_px" in opts:
            raise ConfigError("overmap: give gsd or focal_px, not both")
        if not (isinstance(gsd, int | float) and gsd > 0):
            raise ConfigError(f"overmap: gsd must be a positive number of m/px, got {gsd!r}")
        opts["focal_px"] = float(opts.get("altitude", OvermapConfig.altitude)) / float(gsd)
    for key in ("blur_sigma", "motion_blur_px"):
        if key in opts:
            opts[key] = tuple(float(v) for v in opts[key])
    return OvermapConfig(**opts)


def option_value(name: str, text: str) -> Any:
    """``text`` as the type of :class:`OvermapConfig` field ``name`` (or ``gsd``), for option
    strings such as ``altitude=600`` or ``motion_blur_px=0,2``."""
    defaults = {f.name: f.default for f in dataclasses.fields(OvermapConfig)} | {"gsd": 1.0}
    if name not in defaults:
        raise ConfigError(f"overmap: unknown option {name!r}; valid: {', '.join(sorted(defaults))}")
    kind = defaults[name]
    try:
        if isinstance(kind, bool):
            if text.lower() not in ("true", "false", "1", "0", "yes", "no"):
                raise ValueError(text)
            return text.lower() in ("true", "1", "yes")
        if isinstance(kind, tuple):
            return tuple(float(v) for v in text.split(","))
        if isinstance(kind, int):
            return int(text)
        if isinstance(kind, float):
            return float(text)
    except ValueError:
        raise ConfigError(
            f"overmap: option {name}={text!r} is not a {type(kind).__name__}"
        ) from None
    return text


class OvermapFlight(Flight):
    """A :class:`Flight` rendered over an orthophoto; adds ``truth``, ``config``, ``seed``."""

    def __init__(self, records, loader, reference=None, **kw: Any):
        self.truth: FlightTruth = kw.pop("truth")
        self.config: OvermapConfig = kw.pop("config")
        self.seed: int = kw.pop("seed")
        super().__init__(records, loader, reference, **kw)


def load_image(path: str | Path, role: str) -> ReferenceMap:
    """A georeferenced image for ``role`` ("world" or "reference"); errors name the role."""
    from mlauvv.framework.core.georef import read_reference

    p = Path(path)
    if not p.is_file():
        raise DataError(f"{role} image not found: {p}", path=p)
    try:
        img = read_reference(p)
    except GeoreferenceError as exc:
        raise GeoreferenceError(f"{role} image {p} is not georeferenced: {exc}", path=p) from None
    if not img.is_north_up:
        raise GeoreferenceError(
            f"{role} image {p} is rotated or flipped (transform {img.transform}); "
            "render needs a north-up image",
            path=p,
        )
    a, _, _, e, _, _ = img.transform
    if abs(abs(a) - abs(e)) > 1e-6 * abs(a):
        raise GeoreferenceError(
            f"{role} image {p} has non-square pixels ({a:g} x {-e:g} m); render needs square ones",
            path=p,
        )
    return img


def overlap(world: ReferenceMap, reference: ReferenceMap) -> tuple[float, float, float, float]:
    """``(min_e, min_n, max_e, max_n)`` covered by both images, or :class:`GeoreferenceError`."""
    if world.crs and reference.crs and world.crs != reference.crs:
        raise GeoreferenceError(
            f"world {world.source} is in {world.crs} but reference {reference.source} in "
            f"{reference.crs}; reproject one of them",
            path=reference.source,
        )
    a, b = world.extent(), reference.extent()
    box = (max(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), min(a[3], b[3]))
    if box[2] <= box[0] or box[3] <= box[1]:
        raise GeoreferenceError(
            f"world {world.source} (E {a[0]:.0f}..{a[2]:.0f}, N {a[1]:.0f}..{a[3]:.0f}) and "
            f"reference {reference.source} (E {b[0]:.0f}..{b[2]:.0f}, N {b[1]:.0f}..{b[3]:.0f}) "
            "do not overlap",
            path=reference.source,
        )
    return box


def crop_reference(ref: ReferenceMap, box: tuple[float, float, float, float]) -> ReferenceMap:
    """The pixels of north-up ``ref`` that meet ``box``, with the transform shifted to match."""
    c0, r1 = ref.map_to_pixel(box[0], box[1])
    c1, r0 = ref.map_to_pixel(box[2], box[3])
    h, w = ref.shape
    x0, y0 = max(0, math.floor(float(c0) + 0.5)), max(0, math.floor(float(r0) + 0.5))
    x1, y1 = min(w, math.ceil(float(c1) + 0.5)), min(h, math.ceil(float(r1) + 0.5))
    a, d, b, e, _, _ = ref.transform
    east, north = ref.pixel_to_map(x0, y0)
    valid = None if ref.valid is None else ref.valid[y0:y1, x0:x1].copy()
    return ReferenceMap(
        np.ascontiguousarray(ref.image[y0:y1, x0:x1]),
        (a, d, b, e, float(east), float(north)),
        ref.crs,
        valid,
        ref.source,
    )


def as_world_raster(world: ReferenceMap, color: bool) -> WorldRaster:
    """A north-up orthophoto as the raster the synthetic camera samples (no procedural detail)."""
    a, _, _, e, c, f = world.transform
    image = world.image
    if color and image.ndim == 2:
        image = np.repeat(image[:, :, None], 3, axis=2)
    amp = np.zeros(world.shape, np.uint8)  # no procedural detail over a real image
    return WorldRaster(image, amp, float(a), c - a / 2, f - e / 2)


def _truth(seed: int, cfg: OvermapConfig, box) -> FlightTruth:
    rng = stream_rng(seed, STREAM_TRAJECTORY)
    cam = cfg.camera
    tilt = WANDER_PEAK * max(cfg.pitch_jitter_deg, cfg.roll_jitter_deg)
    top = cfg.altitude + WANDER_PEAK * cfg.altitude_jitter_m
    reach = footprint_radius(top, cam, tilt) + WANDER_PEAK * cfg.cross_track_m + cfg.margin_m
    inner = (box[0] + reach, box[1] + reach, box[2] - reach, box[3] - reach)
    if inner[2] <= inner[0] or inner[3] <= inner[1]:
        w, h = box[2] - box[0], box[3] - box[1]
        raise ConfigError(
            f"at altitude {cfg.altitude:g} m the frame footprint (up to {reach:.0f} m from the "
            f"camera, margin included) does not fit in the {w:.0f} x {h:.0f} m overlap of world "
            "and reference; fly lower, or use a longer focal length (focal_px/--gsd)"
        )
    footprint = (cfg.width * top / cam.fx, cfg.height * top / cam.fy)
    path = plan_path(cfg.trajectory, inner, cfg.path_length, footprint, rng)
    t = np.arange(cfg.n_frames) * cfg.frame_interval
    xy, course = path.sample(cfg.speed * t)
    return jittered_truth(rng, t, xy, course, cfg)


def render_overmap(
    world: ReferenceMap | str | Path,
    reference: ReferenceMap | str | Path,
    *,
    seed: int = 0,
    config: OvermapConfig | None = None,
    **options: Any,
) -> OvermapFlight:
    """A lazy flight over ``world`` with ``reference`` as its map (see the module docstring).

    ``world``/``reference`` are images or paths to them; ``options`` are
    :func:`make_overmap_config` keywords (not with ``config``).
    """
    if not isinstance(seed, int | np.integer) or seed < 0:
        raise ConfigError(f"overmap: seed must be a non-negative integer, got {seed!r}")
    if config is not None and options:
        raise ConfigError("overmap: give config or options, not both")
    cfg = config or make_overmap_config(**options)
    w = world if isinstance(world, ReferenceMap) else load_image(world, "world")
    r = reference if isinstance(reference, ReferenceMap) else load_image(reference, "reference")
    box = overlap(w, r)
    ref = crop_reference(r, box)
    truth = _truth(int(seed), cfg, box)
    alt_prior, head_prior = draw_priors(int(seed), truth, cfg)
    cam = cfg.camera
    n = cfg.n_frames
    name = f"overmap-{Path(str(w.source)).stem}-on-{Path(str(r.source)).stem}-seed{seed}"
    records = [
        FrameRecord(
            index=i,
            timestamp=i * cfg.frame_interval,
            camera=cam,
            altitude=alt_prior[i],
            heading=head_prior[i],
            position=(float(truth.positions[i, 0]), float(truth.positions[i, 1])),
            name=f"frame_{i:05d}",
            source=f"{name}:frame={i}",
        )
        for i in range(n)
    ]
    renderer: list[FrameRenderer] = []

    def load(rec: FrameRecord) -> np.ndarray:
        i = rec.index
        if not 0 <= i < n:
            raise InputError(f"overmap flight: no frame {i} (flight has {n})")
        if not renderer:
            renderer.append(FrameRenderer(as_world_raster(w, cfg.color), cam, cfg.effects()))
        pitch, roll = truth.attitude(i)
        return renderer[0].render(
            (float(truth.positions[i, 0]), float(truth.positions[i, 1])),
            float(truth.heading[i]),
            float(truth.altitude[i]),
            exposure=float(truth.exposure[i]),
            pitch=pitch,
            roll=roll,
            motion_angle_deg=truth.motion_angle(i),
            rng=stream_rng(int(seed), STREAM_FRAME, i),
        )

    metadata = {
        "generator": "mlauvv.datasets.overmap",
        "seed": int(seed),
        "world_image": str(w.source),
        "reference_image": str(r.source),
        "trajectory": cfg.trajectory,
        "nominal_altitude_m": cfg.altitude,
        "frame_gsd_m": cam.gsd(cfg.altitude),
        "speed_m_s": cfg.speed,
        "frame_interval_s": cfg.frame_interval,
        "heading_prior_std_deg": cfg.heading_prior_std_deg if cfg.heading_prior else None,
        "altitude_prior_bias_m": cfg.altitude_prior_bias_m,
        "altitude_prior_std_m": cfg.altitude_prior_std_m,
        "max_tilt_deg": max_tilt(truth),
        "truth": "poses.csv easting/northing are the true ground point below the camera; "
        "altitude and heading are priors (see truth.csv)",
    }
    return OvermapFlight(
        records,
        load,
        ref,
        name=name,
        crs=ref.crs or w.crs,
        metadata={k: v for k, v in metadata.items() if v is not None},
        truth=truth,
        config=cfg,
        seed=int(seed),
    )
