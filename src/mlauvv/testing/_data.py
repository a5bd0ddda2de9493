"""Small synthetic inputs of the conformance checks, made from numpy and OpenCV alone.

Each is built once per process (``functools.cache``) and handed out as a copy where a check
could write to it.
"""

from __future__ import annotations

import functools

import cv2
import numpy as np

from mlauvv.framework.core.geometry import image_to_ground
from mlauvv.framework.core.types import CameraIntrinsics, Flight, Frame, FrameRecord, ReferenceMap

REF_GSD = 0.5
ORIGIN = (500_000.0, 4_600_000.0)  # map position of the reference's top-left pixel centre
CAMERA = CameraIntrinsics(fx=480.0, fy=480.0, cx=179.5, cy=143.5, width=360, height=288)
ALTITUDE = 60.0  # -> 0.125 m/px frames
STEREO_CAMERA = CameraIntrinsics(fx=275.0, fy=275.0, cx=159.5, cy=119.5, width=320, height=240)
STEREO_BASELINE_M = 0.1


def noise_texture(shape: tuple[int, int], seed: int, sigma: float) -> np.ndarray:
    """Blurred uniform noise stretched to full contrast, uint8: texture everywhere."""
    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur(rng.random(shape).astype(np.float32), (0, 0), sigma)
    return cv2.normalize(img, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)


def sine_texture(h: int = 37, w: int = 45, seed: int = 7) -> np.ndarray:
    """A small gray image with smooth waves, noise and one bright block (edges of all kinds)."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w]
    base = 120 + 60 * np.sin(xx / 4.0) * np.cos(yy / 5.0)
    img = base + rng.normal(0, 12, (h, w))
    img[h // 3 : 2 * h // 3, w // 4 : w // 2] += 60
    return np.clip(img, 0, 255).astype(np.uint8)


@functools.cache
def search_edges() -> np.ndarray:
    """A 160x180 {0, 1} edge map to match cuts of (the matchers' search image)."""
    return (cv2.Canny(noise_texture((160, 180), 11, 2.0), 30, 60) > 0).astype(np.uint8)


@functools.cache
def search_gray() -> np.ndarray:
    """The gray texture :func:`search_edges` is made from (for ``input_kind = "gray"`` matchers)."""
    return noise_texture((160, 180), 11, 2.0)


@functools.cache
def feature_image() -> np.ndarray:
    """A 288x360 textured frame for the feature extractors."""
    return noise_texture((288, 360), 5, 1.5)


@functools.cache
def textured_reference(seed: int = 0) -> ReferenceMap:
    """A north-up 500x560 reference of blurred noise at :data:`REF_GSD` m/px."""
    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur((rng.random((500, 560)) * 255).astype(np.uint8), (0, 0), 3.0)
    img = cv2.normalize(img, None, 0, 255, cv2.NORM_MINMAX)
    return ReferenceMap(img, (REF_GSD, 0.0, 0.0, -REF_GSD, *ORIGIN), crs="EPSG:32617")


def _render(ref: ReferenceMap, record: FrameRecord) -> np.ndarray:
    """The nadir view of ``record``'s camera over ``ref`` (the geometry mlauvv itself uses)."""
    cam = record.camera
    u, v = np.meshgrid(np.arange(cam.width), np.arange(cam.height))
    assert record.position is not None and record.heading is not None
    de, dn = image_to_ground(u - cam.cx, v - cam.cy, record.heading, cam.gsd(record.altitude))
    col, row = ref.map_to_pixel(record.position[0] + de, record.position[1] + dn)
    return cv2.remap(
        ref.gray,
        col.astype(np.float32),
        row.astype(np.float32),
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REFLECT,
    )


@functools.cache
def track_pair(step_m: float = 2.0) -> tuple[Frame, Frame]:
    """Two frames of a straight eastward track, ``step_m`` apart, heading 90 degrees."""
    ref = textured_reference(0)
    e0, n0 = (float(v) for v in ref.pixel_to_map(180, 250))
    records = [
        FrameRecord(
            index=i,
            timestamp=float(i),
            camera=CAMERA,
            altitude=ALTITUDE,
            heading=90.0,
            position=(e0 + i * step_m, n0 + 0.2 * i),
            name=f"f{i:03d}",
        )
        for i in range(2)
    ]
    flight = Flight(records, functools.partial(_render, ref), ref, name="conformance-track")
    return flight[0], flight[1]


def shifted_pair(d: int, shape: tuple[int, int] = (240, 320), seed: int = 3):
    """A fronto-parallel stereo pair with integer disparity ``d``: right(x) = left(x + d)."""
    wide = noise_texture((shape[0], shape[1] + abs(d)), seed, 1.5)
    a = max(0, -d)
    return wide[:, a : a + shape[1]].copy(), wide[:, a + d : a + d + shape[1]].copy()
