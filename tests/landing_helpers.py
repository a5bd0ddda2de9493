"""Small synthetic stereo data shared by the landing tests (320x240 keeps them fast)."""

from __future__ import annotations

import functools
from collections.abc import Sequence

import cv2
import numpy as np

from mlauvv.datasets.synthetic_stereo import StereoDescent, render_descent
from mlauvv.framework.core.types import CameraIntrinsics

SMALL_CAMERA = CameraIntrinsics(fx=275.0, fy=275.0, cx=159.5, cy=119.5, width=320, height=240)


class CachedDescent(Sequence):
    """A descent whose frames are rendered once per test session."""

    def __init__(self, descent: StereoDescent):
        self.descent = descent
        self.scene = descent.scene
        self._frames: dict[int, object] = {}

    def __len__(self) -> int:
        return len(self.descent)

    def __getitem__(self, i):
        if i not in self._frames:
            self._frames[i] = self.descent[i]
        return self._frames[i]


@functools.cache
def small_descent(seed: int = 0, n_frames: int = 8, baseline: float = 0.1) -> CachedDescent:
    """A 320x240 descent from 6 m to 0.6 m on a 4 cm height grid (about 0.3 s a frame)."""
    return CachedDescent(
        render_descent(
            seed=seed, n_frames=n_frames, camera=SMALL_CAMERA, baseline=baseline, cell=0.04
        )
    )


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
