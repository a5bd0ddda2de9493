"""``render_flight``: a lazy, seeded synthetic :class:`~mlauvv.framework.core.types.Flight`.

Ground truth and priors. ``FrameRecord.position`` is the true ``(easting, northing)`` below
the camera. ``FrameRecord.heading`` and ``FrameRecord.altitude`` are PRIORS: the true value
plus white seeded noise (``heading_prior_std_deg``, ``altitude_prior_std_m``), like a compass
and a barometer; the true values are in :attr:`SyntheticFlight.truth`.

Labels. ``FrameRecord.label`` applies the papers' precedence to the frame's true ground
footprint: the first of building, crossroad, road covering at least ``label_min_fraction``
(default 2 %) of the footprint, else smooth (:func:`~.world.label_from_fractions`).

Determinism. Every random quantity comes from ``SeedSequence(seed, spawn_key=(stream, ...))``;
each frame's pixels from its own ``(seed, index)`` stream, so frames do not depend on the order
they are read in, and the first ``n`` frames of a flight equal those of a longer flight.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from mlauvv.datasets.synthetic.camera import CameraEffects, FrameRenderer
from mlauvv.datasets.synthetic.presets import SyntheticConfig, make_config
from mlauvv.datasets.synthetic.reference import (
    ReferenceStyle,
    draw_misregistration,
    render_reference,
)
from mlauvv.datasets.synthetic.trajectory import Trajectory
from mlauvv.datasets.synthetic.world import (
    STREAM_FRAME,
    STREAM_PRIOR,
    STREAM_REFERENCE,
    STREAM_TRAJECTORY,
    World,
    stream_rng,
)
from mlauvv.errors import ConfigError, InputError
from mlauvv.framework.core.types import CameraIntrinsics, Flight, FrameRecord, ReferenceMap


@dataclass(frozen=True, eq=False)
class FlightTruth:
    """True state per frame: ``positions (n, 2)`` map metres, ``heading (n,)`` deg,
    ``altitude (n,)`` m, ``exposure (n,)`` gain."""

    positions: np.ndarray
    heading: np.ndarray
    altitude: np.ndarray
    exposure: np.ndarray


def _wander(
    rng: np.random.Generator, t: np.ndarray, amplitude: float, periods: tuple[float, float]
) -> np.ndarray:
    """A slow, smooth seeded wiggle of about ``amplitude``: three sinusoids of random period."""
    p = rng.uniform(*periods, 3)
    phase = rng.uniform(0, 2 * math.pi, 3)
    w = np.sin(2 * math.pi * t[:, None] / p[None, :] + phase[None, :]).sum(axis=1)
    return amplitude * w / math.sqrt(1.5 * 3)


def _truth(seed: int, cfg: SyntheticConfig, world: World) -> FlightTruth:
    rng = stream_rng(seed, STREAM_TRAJECTORY)
    t = np.arange(cfg.n_frames) * cfg.frame_interval
    step = cfg.speed * cfg.frame_interval
    path = cfg.trajectory
    if not isinstance(path, Trajectory):
        path = path(world.scene)
    if step * (cfg.n_frames - 1) > path.length + 1e-6:
        most = int(path.length / step + 1e-9) + 1
        raise ConfigError(
            f"synthetic: {cfg.n_frames} frames at {cfg.speed:g} m/s every {cfg.frame_interval:g} s "
            f"need {step * (cfg.n_frames - 1):.0f} m of path, the preset's is {path.length:.0f} m "
            f"(at most {most} frames)"
        )
    xy, course = path.sample(cfg.speed * t)
    # Fixed draw order, independent of n_frames: a shorter flight is a prefix of a longer one.
    side = _wander(rng, t, cfg.cross_track_m, (30, 150))
    yaw = _wander(rng, t, cfg.yaw_jitter_deg, (15, 90))
    alt = cfg.altitude + _wander(rng, t, cfg.altitude_jitter_m, (20, 120))
    exposure = 1.0 + _wander(rng, t, cfg.exposure_jitter, (10, 60))
    c = np.radians(course)
    left = np.column_stack([-np.cos(c), np.sin(c)])
    e0, n0 = world.config.origin
    pos = xy + side[:, None] * left + np.array([e0, n0])
    return FlightTruth(pos, (course + yaw) % 360.0, alt, exposure)


def _check_inside(truth: FlightTruth, world: World, camera: CameraIntrinsics) -> None:
    e0, n0, e1, n1 = world.extent()
    half = 0.5 * math.hypot(camera.width, camera.height) * truth.altitude / camera.fx
    p = truth.positions
    bad = (
        (p[:, 0] - half < e0)
        | (p[:, 0] + half > e1)
        | (p[:, 1] - half < n0)
        | (p[:, 1] + half > n1)
    )
    if bad.any():
        i = int(np.argmax(bad))
        raise ConfigError(
            f"synthetic: frame {i} footprint leaves the {e1 - e0:.0f}x{n1 - n0:.0f} m world "
            f"({int(bad.sum())} frames do); enlarge the world or change the trajectory"
        )


class SyntheticFlight(Flight):
    """A :class:`Flight` over a synthetic world; adds the world, the truth and the config.

    The reference map and the frame renderer are built on first use.
    """

    def __init__(self, records, loader, reference=None, **kw: Any):
        self._reference_factory = kw.pop("reference_factory", None)
        self.world: World = kw.pop("world")
        self.truth: FlightTruth = kw.pop("truth")
        self.config: SyntheticConfig = kw.pop("config")
        self.seed: int = kw.pop("seed")
        super().__init__(records, loader, reference, **kw)

    @property
    def reference(self) -> ReferenceMap | None:  # type: ignore[override]
        if self._reference is None and self._reference_factory is not None:
            self._reference = self._reference_factory()
        return self._reference

    @reference.setter
    def reference(self, value: ReferenceMap | None) -> None:
        self._reference = value

    def true_label(self, index: int) -> str:
        """The land-cover label of frame ``index`` recomputed from the truth and the world."""
        if not 0 <= index < len(self.truth.heading):
            raise InputError(
                f"synthetic flight: no frame {index} (flight has {len(self.truth.heading)})"
            )
        rec = self.records[index]
        return self.world.frame_label(
            tuple(self.truth.positions[index]),
            float(self.truth.heading[index]),
            float(self.truth.altitude[index]),
            rec.camera,
            min_fraction=self.config.label_min_fraction,
        )


def render_flight(
    *, seed: int = 0, n_frames: int | None = None, preset: str = "default", **overrides: Any
) -> SyntheticFlight:
    """A synthetic flight, deterministic per ``seed``; frames are rendered when accessed.

    ``preset`` names a :data:`~.presets.PRESETS` entry; ``n_frames`` and ``overrides`` (any
    :class:`SyntheticConfig` or :class:`WorldConfig` field) change it. See the module docstring
    for what the records hold.
    """
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"synthetic: seed must be a non-negative integer, got {seed!r}")
    cfg = make_config(preset, n_frames=n_frames, **overrides)
    world = World.generate(int(seed), cfg.world)
    camera = CameraIntrinsics(
        cfg.focal_px, cfg.focal_px, (cfg.width - 1) / 2, (cfg.height - 1) / 2, cfg.width, cfg.height
    )
    truth = _truth(seed, cfg, world)
    _check_inside(truth, world, camera)
    n = cfg.n_frames
    records = []
    for i in range(n):
        prior = stream_rng(seed, STREAM_PRIOR, i)
        pos = (float(truth.positions[i, 0]), float(truth.positions[i, 1]))
        head, alt = float(truth.heading[i]), float(truth.altitude[i])
        label = world.frame_label(pos, head, alt, camera, min_fraction=cfg.label_min_fraction)
        records.append(
            FrameRecord(
                index=i,
                timestamp=i * cfg.frame_interval,
                camera=camera,
                altitude=alt + cfg.altitude_prior_std_m * prior.standard_normal(),
                heading=(head + cfg.heading_prior_std_deg * prior.standard_normal()) % 360.0,
                position=pos,
                label=label,
                name=f"frame_{i:05d}",
                source=f"synthetic:{preset}:seed={seed}:frame={i}",
            )
        )
    style = ReferenceStyle(
        cfg.reference_gsd,
        cfg.reference_blur_m,
        cfg.reference_noise_std,
        cfg.misregistration_m,
        cfg.color,
    )
    shift = draw_misregistration(style, stream_rng(seed, STREAM_REFERENCE, 0))
    effects = CameraEffects(cfg.noise_std, cfg.blur_sigma, cfg.vignetting, cfg.detail, cfg.color)
    renderer: list[FrameRenderer] = []

    def load(rec: FrameRecord) -> np.ndarray:
        i = rec.index
        if not 0 <= i < n:
            raise InputError(f"synthetic flight: no frame {i} (flight has {n})")
        if not renderer:
            renderer.append(
                FrameRenderer(
                    world.raster("flight"), camera, effects, detail_seed=world._noise_seed
                )
            )
        pos = (truth.positions[i, 0], truth.positions[i, 1])
        return renderer[0].render(
            pos,
            float(truth.heading[i]),
            float(truth.altitude[i]),
            exposure=float(truth.exposure[i]),
            rng=stream_rng(seed, STREAM_FRAME, i),
        )

    def make_reference() -> ReferenceMap:
        key = ("reference", style, shift)
        if key not in world.cache:
            world.cache[key] = render_reference(
                world.raster("reference", cache=False),
                (world.config.width_m, world.config.height_m),
                style,
                stream_rng(seed, STREAM_REFERENCE, 1),
                shift=shift,
                crs=world.crs,
                source=f"synthetic:{preset}:seed={seed}:reference",
            )
        return world.cache[key]

    metadata = {
        "generator": "mlauvv.datasets.synthetic",
        "seed": int(seed),
        "preset": preset,
        "frame_interval_s": cfg.frame_interval,
        "speed_m_s": cfg.speed,
        "nominal_altitude_m": cfg.altitude,
        "reference_misregistration_m": [float(shift[0]), float(shift[1])],
        "label_rule": f"first of building>crossroad>road covering >= {cfg.label_min_fraction:g} of the footprint, else smooth",
    }
    return SyntheticFlight(
        records,
        load,
        None,
        name=f"synthetic-{preset}-seed{seed}",
        crs=world.crs,
        metadata=metadata,
        reference_factory=make_reference,
        world=world,
        truth=truth,
        config=cfg,
        seed=int(seed),
    )
