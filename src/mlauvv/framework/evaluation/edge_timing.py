"""Timing of the edge back ends against OpenCV references on the same frames, in one run.

Used by ``bench/bench_edges.py`` and ``mlauvv lut bench``. Each pass times every operation once
over all frames, operations interleaved, so that load from other processes hits them alike;
each pass starts with one untimed call (the operation before may have evicted the caches); the
reported time is the best pass's mean per-frame time (timeit's rule: slower passes measure the
machine's other work, not the operation).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import cv2
import numpy as np

from mlauvv.plugins.neural_edges import LUTEdges, MLPEdges

# The paper's Table 2 (Raspberry Pi B + LOGI Pi Spartan-6, one 288x360 frame), seconds.
PAPER_TABLE2_S: dict[str, float] = {
    "Sobel CPU": 0.083,
    "Canny CPU": 0.074,
    "MLP CPU": 1.684,
    "MLP-LUT FPGA": 0.587,
}


def textured_frame(height: int = 288, width: int = 360, seed: int = 0) -> np.ndarray:
    """A deterministic aerial-like test frame: fields, a road, blocks, noise; ``(H, W)`` uint8."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float64)
    img = 110 + 25 * np.sin(xx / 23.0) * np.cos(yy / 31.0)
    img += 60 * (np.abs((xx - 0.6 * yy) - width * 0.3) < 9)  # a diagonal road
    for _ in range(12):  # buildings
        r, c = rng.integers(0, height - 20), rng.integers(0, width - 20)
        img[r : r + rng.integers(6, 20), c : c + rng.integers(6, 20)] += rng.choice([-70, 80])
    img += rng.normal(0, 10, img.shape)
    return cv2.GaussianBlur(np.clip(img, 0, 255).astype(np.uint8), (3, 3), 0)


def sobel_threshold(gray: np.ndarray) -> np.ndarray:
    """The plain OpenCV reference: 3x3 Sobel L1 magnitude, Otsu-thresholded -> {0, 1}."""
    gx = cv2.Sobel(gray, cv2.CV_16S, 1, 0, ksize=3)
    gy = cv2.Sobel(gray, cv2.CV_16S, 0, 1, ksize=3)
    mag = cv2.add(cv2.convertScaleAbs(gx), cv2.convertScaleAbs(gy))
    _, edges = cv2.threshold(mag, 0, 1, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
    return edges


def canny(gray: np.ndarray) -> np.ndarray:
    return (cv2.Canny(gray, 50, 150) > 0).view(np.uint8)


def edge_operations() -> dict[str, Callable[[np.ndarray], np.ndarray]]:
    """The timed operations, each ``(H, W)`` uint8 -> ``(H, W)`` {0,1}."""
    return {
        "float MLP": MLPEdges().extract,
        "CPU LUT": LUTEdges().extract,
        "cv2.Sobel + threshold": sobel_threshold,
        "cv2.Canny": canny,
    }


def time_operations(
    frames: list[np.ndarray],
    *,
    repeats: int = 5,
    ops: dict[str, Callable[[np.ndarray], np.ndarray]] | None = None,
) -> dict[str, float]:
    """Best (over ``repeats`` interleaved passes) mean seconds per frame of each operation."""
    ops = ops if ops is not None else edge_operations()
    for fn in ops.values():  # warm-up: lazy weight loading, LUT compilation, caches
        fn(frames[0])
    best = dict.fromkeys(ops, np.inf)
    for _ in range(repeats):
        for name, fn in ops.items():
            fn(frames[-1])  # untimed: the previous operation (the float MLP) evicted the caches
            t0 = time.perf_counter()
            for f in frames:
                fn(f)
            best[name] = min(best[name], (time.perf_counter() - t0) / len(frames))
    return {name: float(t) for name, t in best.items()}
