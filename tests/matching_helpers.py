"""Test scenes for template matching, built from numpy alone (independent of the synthetic world).

A reference is blurred noise (texture everywhere) at ``REF_GSD`` m/px; a frame is the reference
resampled through the same camera geometry the rest of mlauvv uses
(:func:`mlauvv.framework.core.geometry.image_to_ground`), at a chosen position, heading and altitude.
"""

from __future__ import annotations

import functools

import cv2
import numpy as np

from mlauvv.framework.core.geometry import image_to_ground
from mlauvv.framework.core.types import CameraIntrinsics, Flight, FrameRecord, ReferenceMap

REF_GSD = 0.5
ORIGIN = (500_000.0, 4_600_000.0)  # map position of the reference's top-left pixel centre
CAMERA = CameraIntrinsics(fx=480.0, fy=480.0, cx=179.5, cy=143.5, width=360, height=288)
ALTITUDE = 60.0  # -> 0.125 m/px frames


def textured_reference(seed: int = 0, size: tuple[int, int] = (500, 560)) -> ReferenceMap:
    """A north-up ``size = (H, W)`` reference of blurred noise at :data:`REF_GSD` m/px."""
    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur((rng.random(size) * 255).astype(np.uint8), (0, 0), 3.0)
    img = cv2.normalize(img, None, 0, 255, cv2.NORM_MINMAX)
    return ReferenceMap(img, (REF_GSD, 0.0, 0.0, -REF_GSD, *ORIGIN), crs="EPSG:32617")


def map_of_pixel(ref: ReferenceMap, col: float, row: float) -> tuple[float, float]:
    e, n = ref.pixel_to_map(col, row)
    return float(e), float(n)


def render_frame_image(
    ref: ReferenceMap,
    position: tuple[float, float],
    heading: float,
    *,
    camera: CameraIntrinsics = CAMERA,
    altitude: float = ALTITUDE,
) -> np.ndarray:
    """The uint8 ``(H, W)`` view of a nadir camera above ``position`` with ``heading`` degrees."""
    u, v = np.meshgrid(np.arange(camera.width), np.arange(camera.height))
    de, dn = image_to_ground(u - camera.cx, v - camera.cy, heading, camera.gsd(altitude))
    col, row = ref.map_to_pixel(position[0] + de, position[1] + dn)
    return cv2.remap(
        ref.gray, col.astype(np.float32), row.astype(np.float32), cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REFLECT,
    )  # fmt: skip


def make_record(index: int, position, heading, *, label=None, altitude=ALTITUDE) -> FrameRecord:
    return FrameRecord(
        index=index,
        timestamp=float(index),
        camera=CAMERA,
        altitude=altitude,
        heading=heading,
        position=position,
        label=label,
        name=f"f{index:03d}",
    )


def _load(ref: ReferenceMap, record: FrameRecord) -> np.ndarray:
    return render_frame_image(ref, record.position, record.heading, altitude=record.altitude)


def small_flight(seed: int = 0, n_frames: int = 6) -> Flight:
    """A lazy flight over :func:`textured_reference`: varied headings, labels cycling classes."""
    ref = textured_reference(seed)
    rng = np.random.default_rng(seed + 100)
    classes = ("building", "crossroad", "road", "smooth")
    records = []
    for i in range(n_frames):
        col = 150 + rng.uniform(0, 260)
        row = 130 + rng.uniform(0, 240)
        records.append(
            make_record(
                i, map_of_pixel(ref, col, row), float(rng.uniform(0, 360)), label=classes[i % 4]
            )
        )
    return Flight(records, functools.partial(_load, ref), ref, name=f"test-seed{seed}")
