"""Benchmark: the 8 statistics (``stats8``) per 288x360 frame, as a ratio to ``cv2.Canny``.

Run: ``python bench/bench_features.py [--repeat N]``. Frames are a synthetic textured image
(smooth field + edges + noise), so the numbers do not depend on any data folder. Both
operations run in the same process on the same frame, interleaved, and the median of the
repeats is reported, so the ratio is comparable across machines.
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np

from mlauvv.plugins.features import HistogramFeatures, MomentFeatures, Stats8Features, make_features


def test_frame(seed: int = 0, shape: tuple[int, int] = (288, 360)) -> np.ndarray:
    """A frame with smooth shading, rectangles (edges) and sensor noise."""
    rng = np.random.default_rng(seed)
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w]
    img = 90 + 40 * np.sin(xx / 37.0) * np.cos(yy / 23.0)
    for _ in range(25):
        y0, x0 = rng.integers(0, h - 20), rng.integers(0, w - 20)
        img[y0 : y0 + rng.integers(8, 60), x0 : x0 + rng.integers(8, 60)] += rng.normal(0, 50)
    img += rng.normal(0, 6, size=shape)
    return np.clip(img, 0, 255).astype(np.uint8)


def _median_ms(fn, frame: np.ndarray, repeat: int) -> float:
    fn(frame)  # warm-up (allocations, lazy init)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn(frame)
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=300)
    args = ap.parse_args()
    frame = test_frame()
    med = float(np.median(frame))
    ops = {
        "cv2.Canny (reference)": lambda f: cv2.Canny(f, 0.67 * med, 1.33 * med),
        "stats8": Stats8Features().extract,
        "hist (16 bins)": HistogramFeatures().extract,
        "moments": MomentFeatures().extract,
        "stats8+hist+moments": make_features("stats8+hist+moments").extract,
    }
    # Interleave rounds so that load from other processes hits every operation alike.
    rounds = 3
    per_op: dict[str, list[float]] = {k: [] for k in ops}
    for _ in range(rounds):
        for name, fn in ops.items():
            per_op[name].append(_median_ms(fn, frame, max(1, args.repeat // rounds)))
    ref = float(np.median(per_op["cv2.Canny (reference)"]))
    print(f"frame {frame.shape[0]}x{frame.shape[1]} uint8, median of {args.repeat} runs per op")
    print(f"{'operation':<24} {'ms/frame':>9} {'x Canny':>8}")
    for name, ts in per_op.items():
        ms = float(np.median(ts))
        print(f"{name:<24} {ms:9.3f} {ms / ref:8.2f}")
    s8 = float(np.median(per_op["stats8"]))
    print(
        f"stats8 target: well under 2 ms per frame -> {'met' if s8 < 1.0 else 'NOT met'} ({s8:.3f} ms)"
    )


if __name__ == "__main__":
    main()
