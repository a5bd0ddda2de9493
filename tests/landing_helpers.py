"""Small synthetic stereo data shared by the landing tests (320x240 keeps them fast)."""

from __future__ import annotations

import functools

import cv2
import numpy as np

from mlauvv.datasets.synthetic_stereo import StereoDescent, render_descent
from mlauvv.framework.types import CameraIntrinsics

SMALL_CAMERA = CameraIntrinsics(fx=275.0, fy=275.0, cx=159.5, cy=119.5, width=320, height=240)


@functools.cache
def small_descent(seed: int = 0, n_frames: int = 8, baseline: float = 0.1) -> StereoDescent:
    return render_descent(seed=seed, n_frames=n_frames, camera=SMALL_CAMERA, baseline=baseline)


@functools.cache
def small_frame(seed: int, index: int, n_frames: int = 8):
    return small_descent(seed, n_frames)[index]


def textured(shape=(240, 320), seed=3, sigma=1.5) -> np.ndarray:
    """A random smooth texture, uint8, full contrast."""
    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur(rng.random(shape).astype(np.float32), (0, 0), sigma)
    return cv2.normalize(img, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)


def shifted_pair(d: int, shape=(240, 320), seed=3) -> tuple[np.ndarray, np.ndarray]:
    """A fronto-parallel pair with integer disparity ``d``: right(x) = left(x + d)."""
    wide = textured((shape[0], shape[1] + abs(d)), seed=seed)
    a = max(0, -d)
    left = wide[:, a : a + shape[1]].copy()
    right = wide[:, a + d : a + d + shape[1]].copy()
    return left, right
