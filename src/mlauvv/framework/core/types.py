"""Core data types: frames, cameras, georeferenced maps, flights and measurements.

Conventions used throughout mlauvv:

* **Map coordinates** are metres in a projected CRS (usually UTM): ``(easting, northing)``,
  x east, y north.
* **Image coordinates** are ``(col, row)`` = ``(u, v)`` in pixels, origin at the *centre* of the
  top-left pixel, rows growing downwards.
* **Heading** is in degrees, clockwise from north, and is the direction on the ground that the
  *top* of the camera image points to (for a nadir camera whose image top looks forward, the
  flight heading).
* **Images** are ``numpy.uint8`` arrays, ``(H, W)`` gray or ``(H, W, 3)`` BGR (OpenCV order).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np

from mlauvv.errors import GeoreferenceError, InputError

LAND_COVER_CLASSES: tuple[str, ...] = ("building", "crossroad", "road", "smooth")
"""The papers' land-cover classes, in their precedence order (building wins over crossroad...)."""


def as_gray(image: np.ndarray, *, name: str = "image") -> np.ndarray:
    """Return a ``(H, W)`` uint8 gray view/copy of a gray or BGR uint8 image.

    Raises :class:`InputError` naming ``name`` for any other dtype or shape.
    """
    if not isinstance(image, np.ndarray):
        raise InputError(f"{name}: expected a numpy array, got {type(image).__name__}")
    if image.dtype != np.uint8:
        raise InputError(f"{name}: expected dtype uint8, got {image.dtype}")
    if image.ndim == 2:
        out = image
    elif image.ndim == 3 and image.shape[2] == 3:
        import cv2

        out = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    elif image.ndim == 3 and image.shape[2] == 1:
        out = image[:, :, 0]
    else:
        raise InputError(f"{name}: expected shape (H, W) or (H, W, 3), got {image.shape}")
    if out.shape[0] < 1 or out.shape[1] < 1:
        raise InputError(f"{name}: empty image of shape {image.shape}")
    return out


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics in pixels for images of ``width`` x ``height``."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def __post_init__(self) -> None:
        for k in ("fx", "fy"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"camera: {k} must be a positive finite number, got {v!r}")
        for k in ("cx", "cy"):
            if not math.isfinite(getattr(self, k)):
                raise InputError(f"camera: {k} must be finite")
        if self.width < 1 or self.height < 1:
            raise InputError(f"camera: size must be positive, got {self.width}x{self.height}")

    @classmethod
    def from_focal_mm(
        cls,
        focal_mm: float,
        sensor_width_mm: float,
        sensor_height_mm: float,
        width: int,
        height: int,
    ) -> CameraIntrinsics:
        """Intrinsics from a focal length and sensor size (principal point at the centre)."""
        if focal_mm <= 0 or sensor_width_mm <= 0 or sensor_height_mm <= 0:
            raise InputError("camera: focal length and sensor size must be positive")
        return cls(
            fx=focal_mm / sensor_width_mm * width,
            fy=focal_mm / sensor_height_mm * height,
            cx=(width - 1) / 2.0,
            cy=(height - 1) / 2.0,
            width=int(width),
            height=int(height),
        )

    @property
    def K(self) -> np.ndarray:
        """The 3x3 camera matrix, float64."""
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1]], dtype=float)

    def scaled(self, width: int, height: int) -> CameraIntrinsics:
        """The same camera for images resampled to ``width`` x ``height``."""
        sx, sy = width / self.width, height / self.height
        return CameraIntrinsics(
            fx=self.fx * sx,
            fy=self.fy * sy,
            cx=(self.cx + 0.5) * sx - 0.5,
            cy=(self.cy + 0.5) * sy - 0.5,
            width=int(width),
            height=int(height),
        )

    def gsd(self, altitude: float) -> float:
        """Ground sampling distance (m/px) of a nadir view from ``altitude`` metres."""
        return float(altitude) / (0.5 * (self.fx + self.fy))


@dataclass(frozen=True)
class FrameRecord:
    """Everything known about a frame except its pixels (cheap to hold for 10,000 frames)."""

    index: int
    timestamp: float
    """Seconds since the start of the flight (or any monotonic epoch)."""
    camera: CameraIntrinsics
    altitude: float
    """Height above ground in metres."""
    heading: float | None = None
    """Heading prior in degrees clockwise from north (see module docstring); None if unknown."""
    position: tuple[float, float] | None = None
    """Ground truth ``(easting, northing)`` of the point below the camera centre, if known."""
    label: str | None = None
    """Land-cover label (one of :data:`LAND_COVER_CLASSES` or a user class), if known."""
    name: str = ""
    """A short identifier, e.g. the file name."""
    source: str | None = None
    """Where the pixels come from (a path), for error messages."""


@dataclass(frozen=True, eq=False)
class Frame:
    """One camera frame: a :class:`FrameRecord` plus its pixels.

    ``image`` is uint8, shape ``(H, W)`` (gray) or ``(H, W, 3)`` (BGR), with ``H, W`` equal to
    ``record.camera.height, record.camera.width``.
    """

    record: FrameRecord
    image: np.ndarray

    def __post_init__(self) -> None:
        img = self.image
        who = f"frame {self.record.index} ({self.record.name or 'unnamed'})"
        as_gray(img, name=who)
        cam = self.record.camera
        if img.shape[:2] != (cam.height, cam.width):
            raise InputError(
                f"{who}: image is {img.shape[1]}x{img.shape[0]} but its camera is "
                f"{cam.width}x{cam.height}"
            )

    # Convenience accessors so that algorithms read ``frame.altitude`` not ``frame.record...``.
    @property
    def index(self) -> int:
        return self.record.index

    @property
    def timestamp(self) -> float:
        return self.record.timestamp

    @property
    def camera(self) -> CameraIntrinsics:
        return self.record.camera

    @property
    def altitude(self) -> float:
        return self.record.altitude

    @property
    def heading(self) -> float | None:
        return self.record.heading

    @property
    def position(self) -> tuple[float, float] | None:
        return self.record.position

    @property
    def label(self) -> str | None:
        return self.record.label

    @property
    def name(self) -> str:
        return self.record.name

    @property
    def gray(self) -> np.ndarray:
        """The image as ``(H, W)`` uint8 gray."""
        return as_gray(self.image)

    @property
    def gsd(self) -> float:
        """Ground sampling distance of this frame (m/px), from altitude and intrinsics."""
        return self.record.camera.gsd(self.record.altitude)


@dataclass(frozen=True, eq=False)
class ReferenceMap:
    """A georeferenced reference image (orthophoto) with an affine pixel -> map transform.

    ``transform`` holds the six world-file parameters ``(A, D, B, E, C, F)`` in world-file
    order, so that for a pixel centre ``(col, row)``::

        easting  = A * col + B * row + C
        northing = D * col + E * row + F

    ``image`` is uint8 ``(H, W)`` or ``(H, W, 3)`` BGR; ``valid`` is an optional bool mask
    of the same ``(H, W)`` that is False where the image holds no data.
    """

    image: np.ndarray
    transform: tuple[float, float, float, float, float, float]
    crs: str | None = None
    valid: np.ndarray | None = None
    source: str | None = None

    def __post_init__(self) -> None:
        as_gray(self.image, name=f"reference {self.source or ''}".strip())
        t = tuple(float(v) for v in self.transform)
        if len(t) != 6 or not all(math.isfinite(v) for v in t):
            raise GeoreferenceError(
                f"reference {self.source or ''}: transform must be 6 finite numbers, got {t}",
                path=self.source,
            )
        a, d, b, e, _, _ = t
        if abs(a * e - b * d) < 1e-12:
            raise GeoreferenceError(
                f"reference {self.source or ''}: singular georeference (zero pixel size)",
                path=self.source,
            )
        object.__setattr__(self, "transform", t)
        if self.valid is not None and self.valid.shape != self.image.shape[:2]:
            raise InputError("reference: valid mask shape differs from the image")

    @property
    def gray(self) -> np.ndarray:
        return as_gray(self.image)

    @property
    def shape(self) -> tuple[int, int]:
        return self.image.shape[:2]

    @property
    def matrix(self) -> np.ndarray:
        """3x3 homogeneous matrix mapping ``(col, row, 1)`` to ``(easting, northing, 1)``."""
        a, d, b, e, c, f = self.transform
        return np.array([[a, b, c], [d, e, f], [0.0, 0.0, 1.0]])

    @property
    def gsd(self) -> float:
        """Mean ground size of a pixel (m/px)."""
        a, d, b, e, _, _ = self.transform
        return float(math.sqrt(abs(a * e - b * d)))

    @property
    def is_north_up(self) -> bool:
        a, d, b, e, _, _ = self.transform
        return abs(b) < 1e-9 * abs(a) and abs(d) < 1e-9 * abs(a) and a > 0 and e < 0

    def pixel_to_map(self, col: Any, row: Any) -> tuple[np.ndarray, np.ndarray]:
        """Map metres of pixel centres; accepts scalars or arrays."""
        a, d, b, e, c, f = self.transform
        col, row = np.asarray(col, dtype=float), np.asarray(row, dtype=float)
        return a * col + b * row + c, d * col + e * row + f

    def map_to_pixel(self, easting: Any, northing: Any) -> tuple[np.ndarray, np.ndarray]:
        """Pixel ``(col, row)`` (fractional) of map coordinates; accepts scalars or arrays."""
        a, d, b, e, c, f = self.transform
        det = a * e - b * d
        x = np.asarray(easting, dtype=float) - c
        y = np.asarray(northing, dtype=float) - f
        return (e * x - b * y) / det, (-d * x + a * y) / det

    def extent(self) -> tuple[float, float, float, float]:
        """``(min_e, min_n, max_e, max_n)`` of the image's outer pixel edges."""
        h, w = self.shape
        cols = np.array([-0.5, w - 0.5, w - 0.5, -0.5])
        rows = np.array([-0.5, -0.5, h - 0.5, h - 0.5])
        e, n = self.pixel_to_map(cols, rows)
        return float(e.min()), float(n.min()), float(e.max()), float(n.max())

    def contains(self, easting: Any, northing: Any) -> np.ndarray:
        """Bool array: does each point fall on a (valid) pixel of the image?"""
        col, row = self.map_to_pixel(easting, northing)
        h, w = self.shape
        inside = (col >= -0.5) & (col < w - 0.5) & (row >= -0.5) & (row < h - 0.5)
        if self.valid is not None:
            ci = np.clip(np.rint(col).astype(int), 0, w - 1)
            ri = np.clip(np.rint(row).astype(int), 0, h - 1)
            inside = inside & self.valid[ri, ci]
        return inside

    @classmethod
    def from_world_file(
        cls, image_path: str | Path, world_path: str | Path | None = None, crs: str | None = None
    ) -> ReferenceMap:
        """Read an image and its world file (``.jgw``, ``.pgw``, ``.tfw``, ``.wld``...)."""
        from mlauvv.framework.core.georef import read_world_filed_reference

        return read_world_filed_reference(image_path, world_path, crs)

    @classmethod
    def from_geotiff(cls, path: str | Path) -> ReferenceMap:
        """Read a GeoTIFF whose tags hold an affine georeference."""
        from mlauvv.framework.core.georef import read_geotiff_reference

        return read_geotiff_reference(path)

    @classmethod
    def from_file(cls, path: str | Path, crs: str | None = None) -> ReferenceMap:
        """Read a world-filed image or a GeoTIFF, whichever ``path`` is."""
        from mlauvv.framework.core.georef import read_reference

        return read_reference(path, crs=crs)


ImageLoader = Callable[[FrameRecord], np.ndarray]


class Flight(Sequence[Frame]):
    """A reference map plus a sequence of frames whose pixels are read only when accessed.

    Iterating holds one frame at a time, so a 10,000-frame flight costs the memory of its
    :class:`FrameRecord` list, not of its images.
    """

    def __init__(
        self,
        records: Sequence[FrameRecord],
        loader: ImageLoader,
        reference: ReferenceMap | None = None,
        *,
        name: str = "flight",
        crs: str | None = None,
        metadata: dict[str, Any] | None = None,
    ):
        self.records: list[FrameRecord] = list(records)
        self._loader = loader
        self.reference = reference
        self.name = name
        self.crs = crs if crs is not None else (reference.crs if reference else None)
        self.metadata: dict[str, Any] = dict(metadata or {})

    def __len__(self) -> int:
        return len(self.records)

    def __getitem__(self, i):  # type: ignore[override]
        if isinstance(i, slice):
            return Flight(
                self.records[i],
                self._loader,
                self.reference,
                name=self.name,
                crs=self.crs,
                metadata=self.metadata,
            )
        rec = self.records[i]
        return Frame(rec, self._loader(rec))

    def __iter__(self) -> Iterator[Frame]:
        for rec in self.records:
            yield Frame(rec, self._loader(rec))

    def positions(self) -> np.ndarray:
        """``(N, 2)`` ground-truth positions, NaN where unknown."""
        out = np.full((len(self.records), 2), np.nan)
        for i, r in enumerate(self.records):
            if r.position is not None:
                out[i] = r.position
        return out

    def timestamps(self) -> np.ndarray:
        return np.array([r.timestamp for r in self.records], dtype=float)

    def labels(self) -> list[str | None]:
        return [r.label for r in self.records]

    def with_records(self, records: Sequence[FrameRecord]) -> Flight:
        """A flight over other records (e.g. with labels added) sharing loader and reference."""
        return Flight(
            records,
            self._loader,
            self.reference,
            name=self.name,
            crs=self.crs,
            metadata=self.metadata,
        )


MeasurementKind = Literal["absolute", "displacement"]


@dataclass(frozen=True)
class Measurement:
    """One estimate produced by an algorithm.

    ``kind == "absolute"``: ``position`` is ``(easting, northing)`` in map metres.
    ``kind == "displacement"``: ``position`` is ``(d_easting, d_northing)`` since the previous
    frame. ``covariance`` is 2x2 in m^2. An invalid measurement carries a ``reason`` and may
    hold NaN; a valid one never does (construction refuses it).
    """

    position: np.ndarray
    covariance: np.ndarray | None = None
    confidence: float = float("nan")
    valid: bool = True
    reason: str = ""
    source: str = ""
    runtime_ms: float = float("nan")
    kind: MeasurementKind = "absolute"
    extras: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        pos = np.asarray(self.position, dtype=float).reshape(-1)
        if pos.shape != (2,):
            raise InputError(f"measurement from {self.source!r}: position must have 2 values")
        object.__setattr__(self, "position", pos)
        cov = self.covariance
        if cov is not None:
            cov = np.asarray(cov, dtype=float)
            if cov.shape != (2, 2):
                raise InputError(f"measurement from {self.source!r}: covariance must be 2x2")
            object.__setattr__(self, "covariance", cov)
        if self.valid:
            if not np.all(np.isfinite(pos)):
                raise InputError(
                    f"measurement from {self.source!r}: a valid measurement has a non-finite "
                    f"position {pos.tolist()}; mark it invalid with a reason instead"
                )
            if cov is not None and (
                not np.all(np.isfinite(cov))
                or not np.allclose(cov, cov.T, atol=1e-9 * (1 + np.abs(cov).max()))
                or np.linalg.eigvalsh(0.5 * (cov + cov.T)).min() < 0
            ):
                raise InputError(
                    f"measurement from {self.source!r}: covariance is not symmetric "
                    "positive semi-definite"
                )
        elif not self.reason:
            raise InputError(
                f"measurement from {self.source!r}: an invalid measurement needs a reason"
            )

    @classmethod
    def invalid(
        cls,
        reason: str,
        *,
        source: str = "",
        runtime_ms: float = float("nan"),
        kind: MeasurementKind = "absolute",
        confidence: float = float("nan"),
        extras: dict[str, Any] | None = None,
    ) -> Measurement:
        """An invalid measurement: NaN position, with the reason it could not be made."""
        return cls(
            position=np.array([np.nan, np.nan]),
            valid=False,
            reason=reason,
            source=source,
            runtime_ms=runtime_ms,
            kind=kind,
            confidence=confidence,
            extras=dict(extras or {}),
        )

    def with_(self, **changes: Any) -> Measurement:
        return replace(self, **changes)
