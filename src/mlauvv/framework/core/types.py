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
from typing import Any, Literal

import numpy as np

from mlauvv.errors import InputError

# Re-exported: they live beside their readers (imageio, georef) so that core has no circle.
from mlauvv.framework.core.georef import ReferenceMap
from mlauvv.framework.core.imageio import as_gray

LAND_COVER_CLASSES: tuple[str, ...] = ("building", "crossroad", "road", "smooth")
"""The papers' land-cover classes, in their precedence order (building wins over crossroad...)."""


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

    def __getitem__(self, i):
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
MeasurementStatus = Literal["ok", "invalid", "gated", "relocalised"]
MEASUREMENT_STATUSES: tuple[str, ...] = ("ok", "invalid", "gated", "relocalised")
"""What the navigator did with a measurement (control state; ``reason`` is the human text):
``ok`` valid and used as is; ``invalid`` no usable value (the algorithm failed, or a confidence
gate refused it); ``gated`` refused by the navigator's innovation gate, position kept so that a
replay can re-gate it; ``relocalised`` a confirmed whole-reference fix that re-seeds the filter."""
_VALID_STATUSES = {"ok": True, "relocalised": True, "invalid": False, "gated": False}


def _symmetric_psd_2x2(cov: np.ndarray) -> bool:
    """Finite, symmetric (to 1e-9 relative) and positive semi-definite, in scalar arithmetic:
    the loop builds tens of measurements a frame, and numpy's allclose + eigvalsh on a 2x2
    cost about 1 ms of CPU a frame there (closed-form smallest eigenvalue instead)."""
    a, b, c, d = (float(v) for v in cov.ravel())
    if not all(math.isfinite(v) for v in (a, b, c, d)):
        return False
    # The tolerance np.allclose(cov, cov.T, atol=1e-9 (1 + max|cov|)) had (its rtol 1e-5 too).
    if abs(b - c) > 1e-9 * (1.0 + max(abs(a), abs(b), abs(c), abs(d))) + 1e-5 * abs(c):
        return False
    m = 0.5 * (b + c)
    return 0.5 * (a + d) - math.hypot(0.5 * (a - d), m) >= -1e-12 * (1.0 + abs(a) + abs(d))


@dataclass(frozen=True)
class Measurement:
    """One estimate produced by an algorithm.

    ``kind == "absolute"``: ``position`` is ``(easting, northing)`` in map metres.
    ``kind == "displacement"``: ``position`` is ``(d_easting, d_northing)`` since the previous
    frame. ``covariance`` is 2x2 in m^2. An invalid measurement carries a ``reason`` and may
    hold NaN; a valid one never does (construction refuses it). ``status`` (see
    :data:`MEASUREMENT_STATUSES`) defaults to ``ok`` or ``invalid`` from ``valid``, and must
    agree with it; :meth:`with_` re-derives it when ``valid`` changes and no status is given.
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
    status: MeasurementStatus | Literal[""] = ""

    def __post_init__(self) -> None:
        if not self.status:
            object.__setattr__(self, "status", "ok" if self.valid else "invalid")
        elif _VALID_STATUSES.get(self.status) is not bool(self.valid):
            raise InputError(
                f"measurement from {self.source!r}: status {self.status!r} does not fit "
                f"valid={bool(self.valid)} (one of {', '.join(MEASUREMENT_STATUSES)})"
            )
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
            if not (math.isfinite(pos[0]) and math.isfinite(pos[1])):
                raise InputError(
                    f"measurement from {self.source!r}: a valid measurement has a non-finite "
                    f"position {pos.tolist()}; mark it invalid with a reason instead"
                )
            if cov is not None and not _symmetric_psd_2x2(cov):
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
        if "valid" in changes and "status" not in changes:
            changes["status"] = ""  # re-derived from the new ``valid``
        return replace(self, **changes)
