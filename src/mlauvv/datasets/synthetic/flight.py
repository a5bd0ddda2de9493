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
from pathlib import Path
from typing import Any

import numpy as np

from mlauvv.datasets.synthetic.camera import CameraEffects, FrameRenderer
from mlauvv.datasets.synthetic.presets import SyntheticConfig, make_config
from mlauvv.datasets.synthetic.projection import footprint_radius
from mlauvv.datasets.synthetic.reference import (
    ReferenceStyle,
    draw_misregistration,
    render_reference,
)
from mlauvv.datasets.synthetic.trajectory import Trajectory, wander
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
    """True state per frame: ``positions (n, 2)`` map metres (the ground point below the
    camera), ``heading (n,)`` deg, ``altitude (n,)`` m, ``exposure (n,)`` gain; ``pitch``,
    ``roll`` ``(n,)`` deg (see :mod:`.projection`; None: level) and ``course (n,)`` deg, the
    direction of travel (None: the heading)."""

    positions: np.ndarray
    heading: np.ndarray
    altitude: np.ndarray
    exposure: np.ndarray
    pitch: np.ndarray | None = None
    roll: np.ndarray | None = None
    course: np.ndarray | None = None

    def attitude(self, i: int) -> tuple[float, float]:
        """``(pitch, roll)`` of frame ``i`` in degrees."""
        p = 0.0 if self.pitch is None else float(self.pitch[i])
        r = 0.0 if self.roll is None else float(self.roll[i])
        return p, r

    def motion_angle(self, i: int) -> float:
        """Direction of travel in the image of frame ``i``: degrees clockwise from image up."""
        c = self.heading[i] if self.course is None else self.course[i]
        return float(c - self.heading[i])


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
    return jittered_truth(rng, t, xy, course, cfg, origin=world.config.origin)


def jittered_truth(
    rng: np.random.Generator,
    t: np.ndarray,
    xy: np.ndarray,
    course: np.ndarray,
    cfg: Any,
    origin: tuple[float, float] = (0.0, 0.0),
) -> FlightTruth:
    """The flown truth along a planned path ``xy`` (with its ``course``) at times ``t``:
    cross-track, yaw, altitude, exposure, pitch and roll wander by ``cfg``'s jitter amplitudes.
    Shared by the synthetic world and renders over real orthophotos."""
    # Fixed draw order, independent of n_frames: a shorter flight is a prefix of a longer one.
    side = wander(rng, t, cfg.cross_track_m, (30, 150))
    yaw = wander(rng, t, cfg.yaw_jitter_deg, (15, 90))
    alt = cfg.altitude + wander(rng, t, cfg.altitude_jitter_m, (20, 120))
    exposure = 1.0 + wander(rng, t, cfg.exposure_jitter, (10, 60))
    # Drawn after the older quantities, so that adding attitude changed none of them.
    pitch = wander(rng, t, cfg.pitch_jitter_deg, (8, 40))
    roll = wander(rng, t, cfg.roll_jitter_deg, (8, 40))
    c = np.radians(course)
    left = np.column_stack([-np.cos(c), np.sin(c)])
    pos = xy + side[:, None] * left + np.asarray(origin, float)
    return FlightTruth(pos, (course + yaw) % 360.0, alt, exposure, pitch, roll, course % 360.0)


def draw_priors(seed: int, truth: FlightTruth, cfg: Any) -> tuple[list[float], list]:
    """The altitude and heading PRIORS of every frame: the truth plus the errors of ``cfg``.

    Altitude: ``truth + altitude_prior_bias_m + altitude_prior_std_m * N(0, 1)`` (a barometer
    offset and its noise). Heading: ``truth + heading_prior_std_deg * N(0, 1)`` (a compass), or
    None for every frame when ``cfg.heading_prior`` is False. Each frame draws from its own
    ``(seed, STREAM_PRIOR, i)`` stream, in the same order whatever the options.
    """
    alts, heads = [], []
    for i in range(len(truth.heading)):
        prior = stream_rng(seed, STREAM_PRIOR, i)
        alt = float(truth.altitude[i]) + cfg.altitude_prior_bias_m
        alts.append(alt + cfg.altitude_prior_std_m * prior.standard_normal())
        head = (float(truth.heading[i]) + cfg.heading_prior_std_deg * prior.standard_normal()) % 360
        heads.append(head if cfg.heading_prior else None)
    low = [i for i, a in enumerate(alts) if not a > 0]
    if low:
        raise ConfigError(
            f"priors: altitude prior of frame {low[0]} is {alts[low[0]]:.2f} m (not above ground); "
            "lower the altitude bias or noise"
        )
    return alts, heads


def max_tilt(truth: FlightTruth) -> float:
    """Largest absolute roll or pitch (deg) of a flight."""
    tilts = [np.abs(a).max() for a in (truth.pitch, truth.roll) if a is not None and len(a)]
    return float(max(tilts, default=0.0))


def _check_inside(truth: FlightTruth, world: World, camera: CameraIntrinsics) -> None:
    e0, n0, e1, n1 = world.extent()
    half = 0.5 * math.hypot(camera.width, camera.height) * truth.altitude / camera.fx
    tilt = max_tilt(truth)
    if tilt > 0:
        half = np.maximum(half, footprint_radius(1.0, camera, tilt) * truth.altitude)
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
    alt_prior, head_prior = draw_priors(seed, truth, cfg)
    records = []
    for i in range(n):
        pos = (float(truth.positions[i, 0]), float(truth.positions[i, 1]))
        head, alt = float(truth.heading[i]), float(truth.altitude[i])
        label = world.frame_label(pos, head, alt, camera, min_fraction=cfg.label_min_fraction)
        records.append(
            FrameRecord(
                index=i,
                timestamp=i * cfg.frame_interval,
                camera=camera,
                altitude=alt_prior[i],
                heading=head_prior[i],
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
    effects = CameraEffects(
        cfg.noise_std, cfg.blur_sigma, cfg.vignetting, cfg.detail, cfg.color, cfg.motion_blur_px
    )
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
        pitch, roll = truth.attitude(i)
        return renderer[0].render(
            pos,
            float(truth.heading[i]),
            float(truth.altitude[i]),
            exposure=float(truth.exposure[i]),
            pitch=pitch,
            roll=roll,
            motion_angle_deg=truth.motion_angle(i),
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


def write_truth_csv(truth: FlightTruth, path: str | Path, *, n: int | None = None) -> Path:
    """The true state of the first ``n`` frames (default all) beside poses.csv (loaders ignore
    it; for analysis)."""
    p = Path(path)
    n = len(truth.heading) if n is None else int(n)
    cols = {
        "index": np.arange(n),
        "easting": truth.positions[:, 0],
        "northing": truth.positions[:, 1],
        "altitude": truth.altitude,
        "heading": truth.heading,
        "course": truth.heading if truth.course is None else truth.course,
        "pitch": np.zeros(n) if truth.pitch is None else truth.pitch,
        "roll": np.zeros(n) if truth.roll is None else truth.roll,
        "exposure": truth.exposure,
    }
    lines = [",".join(cols)]
    for i in range(n):
        lines.append(
            ",".join(str(int(v[i])) if k == "index" else repr(float(v[i])) for k, v in cols.items())
        )
    p.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return p
