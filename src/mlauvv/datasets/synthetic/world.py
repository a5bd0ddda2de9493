"""A synthetic world: a seeded scene, its rasters at any GSD, its label map and georeference."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np

from mlauvv.datasets.synthetic.paint import LABEL_CODES, paint_labels, paint_world
from mlauvv.datasets.synthetic.scene import DATES, Scene, WorldConfig, generate_scene
from mlauvv.errors import ConfigError, InputError
from mlauvv.framework.core.types import LAND_COVER_CLASSES, CameraIntrinsics

# Independent random streams of one seed (SeedSequence spawn keys): changing how one part draws
# numbers never changes another part.
STREAM_SCENE, STREAM_NOISE, STREAM_REFERENCE, STREAM_TRAJECTORY, STREAM_FRAME, STREAM_PRIOR = range(
    6
)


def stream_rng(seed: int, stream: int, *index: int) -> np.random.Generator:
    """The generator of ``stream`` (and optional ``index``, e.g. a frame) of ``seed``."""
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(stream, *index)))


@dataclass(frozen=True, eq=False)
class WorldRaster:
    """The world painted on one date at one GSD, north-up.

    ``image`` uint8 ``(H, W, 3)`` BGR; ``amp`` uint8 ``(H, W)``: std (gray levels) of the fine
    detail a camera adds at render time; ``west``/``north``: map coordinates of the raster's outer
    north-west corner, so pixel ``(col, row)`` has its centre at
    ``(west + (col + 0.5) * gsd, north - (row + 0.5) * gsd)``.
    """

    image: np.ndarray
    amp: np.ndarray
    gsd: float
    west: float
    north: float

    @functools.cached_property
    def gray(self) -> np.ndarray:
        """``uint8 (H, W)`` luminance of :attr:`image`."""
        if self.image.ndim == 2:
            return self.image
        return cv2.cvtColor(self.image, cv2.COLOR_BGR2GRAY)

    @property
    def transform(self) -> tuple[float, float, float, float, float, float]:
        """World-file ``(A, D, B, E, C, F)`` of the pixel centres."""
        g = self.gsd
        return (g, 0.0, 0.0, -g, self.west + g / 2, self.north - g / 2)


def label_from_fractions(fractions: dict[str, float], min_fraction: float) -> str:
    """The papers' precedence rule: the first of building, crossroad, road whose share of the
    footprint reaches ``min_fraction``; otherwise ``"smooth"``."""
    for name in LAND_COVER_CLASSES[:-1]:
        if fractions.get(name, 0.0) >= min_fraction:
            return name
    return LAND_COVER_CLASSES[-1]


class World:
    """A seeded synthetic world. Build it with :meth:`generate` (cached per seed and config)."""

    def __init__(self, seed: int, config: WorldConfig):
        self.seed = int(seed)
        self.config = config
        self.scene: Scene = generate_scene(stream_rng(seed, STREAM_SCENE), config)
        self._noise_seed = int(
            np.random.SeedSequence(self.seed, spawn_key=(STREAM_NOISE,)).generate_state(1)[0]
        )
        self._rasters: dict[tuple[str, float], WorldRaster] = {}
        self._labels: dict[float, np.ndarray] = {}
        self.cache: dict[object, object] = {}
        """Products derived from this world (e.g. reference maps), keyed by their parameters."""

    @staticmethod
    def generate(seed: int = 0, config: WorldConfig | None = None) -> World:
        """The world of ``seed`` (identical objects for equal arguments within a process)."""
        return _cached_world(int(seed), config or WorldConfig())

    @property
    def west(self) -> float:
        return float(self.config.origin[0])

    @property
    def north(self) -> float:
        return float(self.config.origin[1] + self.config.height_m)

    @property
    def crs(self) -> str:
        return self.config.crs

    def extent(self) -> tuple[float, float, float, float]:
        """``(min_e, min_n, max_e, max_n)`` of the world in map metres."""
        e0, n0 = self.config.origin
        return (e0, n0, e0 + self.config.width_m, n0 + self.config.height_m)

    def raster(
        self, date: str = "flight", gsd: float | None = None, *, cache: bool = True
    ) -> WorldRaster:
        """The world painted on ``date`` (``"flight"`` or ``"reference"``) at ``gsd`` m/px."""
        if date not in DATES:
            raise ConfigError(f"world: unknown date {date!r}; valid: {', '.join(DATES)}")
        gsd = float(gsd or self.config.gsd)
        if not (0.02 <= gsd <= 50):
            raise ConfigError(f"world: gsd must be in [0.02, 50] m/px, got {gsd}")
        key = (date, gsd)
        if key in self._rasters:
            return self._rasters[key]
        image, amp = paint_world(self.scene, date, gsd, self._noise_seed)
        out = WorldRaster(image, amp, gsd, self.west, self.north)
        if cache:
            self._rasters[key] = out
        return out

    def label_map(self, gsd: float | None = None) -> np.ndarray:
        """``uint8 (H, W)`` land-cover codes (index into :data:`LAND_COVER_CLASSES`) at ``gsd``,
        on the same grid as :meth:`raster` at that GSD."""
        gsd = float(gsd or self.config.gsd)
        if gsd not in self._labels:
            self._labels[gsd] = paint_labels(self.scene, gsd)
        return self._labels[gsd]

    def label_at(self, easting: float, northing: float) -> str:
        """Land-cover class of the base label map at a map point."""
        lab = self.label_map()
        g = self.config.gsd
        col = math.floor((easting - self.west) / g)
        row = math.floor((self.north - northing) / g)
        if not (0 <= row < lab.shape[0] and 0 <= col < lab.shape[1]):
            raise InputError(f"world: point ({easting:.1f}, {northing:.1f}) lies outside the world")
        return LAND_COVER_CLASSES[int(lab[row, col])]

    def footprint_fractions(
        self,
        position: tuple[float, float],
        heading: float,
        altitude: float,
        camera: CameraIntrinsics,
    ) -> dict[str, float]:
        """Share of each class in the ground footprint of a nadir frame (sampled on a 1/4 grid)."""
        from mlauvv.datasets.synthetic.camera import frame_to_raster_matrix

        g = self.config.gsd
        m = frame_to_raster_matrix(
            position, heading, camera.gsd(altitude), camera, g, self.west, self.north
        )
        step = 4.0
        w, h = max(1, int(camera.width / step)), max(1, int(camera.height / step))
        # Sample pixel centres (step*i + step/2 - 0.5) of the frame.
        s = np.array([[step, 0, step / 2 - 0.5], [0, step, step / 2 - 0.5], [0, 0, 1]])
        ms = np.vstack([m, [0, 0, 1]]) @ s
        sub = cv2.warpAffine(
            self.label_map(),
            ms[:2],
            (w, h),
            flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=255,
        )
        counts = np.bincount(sub.ravel(), minlength=256)
        total = max(1, int(counts[: len(LAND_COVER_CLASSES)].sum()))
        return {name: counts[code] / total for name, code in LABEL_CODES.items()}

    def frame_label(
        self,
        position: tuple[float, float],
        heading: float,
        altitude: float,
        camera: CameraIntrinsics,
        *,
        min_fraction: float = 0.02,
    ) -> str:
        """Land-cover label of a frame: :func:`label_from_fractions` over its footprint."""
        return label_from_fractions(
            self.footprint_fractions(position, heading, altitude, camera), min_fraction
        )


@functools.lru_cache(maxsize=2)
def _cached_world(seed: int, config: WorldConfig) -> World:
    return World(seed, config)
