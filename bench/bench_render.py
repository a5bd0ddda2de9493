"""Synthetic-world rendering speed: world build, reference, and every frame of a flight.

Run ``python bench/bench_render.py [--preset default] [--seed 0] [--frames N] [--write]``.
Everything runs on one core (OpenCV and BLAS limited to one thread). Times are per process CPU
seconds (``time.process_time``), which a busy shared machine disturbs less than wall time; wall
times are printed beside them. The reference operation is ``cv2.warpAffine`` of one 288x360
uint8 frame (rotation + scale, bilinear), timed in the same run.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections import Counter  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from mlauvv.datasets.synthetic import render_flight  # noqa: E402
from mlauvv.datasets.synthetic.world import _cached_world  # noqa: E402
from mlauvv.framework.core.types import LAND_COVER_CLASSES  # noqa: E402


class Clock:
    """CPU and wall seconds of a block."""

    def __enter__(self) -> Clock:
        self.cpu0, self.wall0 = time.process_time(), time.perf_counter()
        return self

    def __exit__(self, *exc) -> None:
        self.cpu = time.process_time() - self.cpu0
        self.wall = time.perf_counter() - self.wall0


def reference_op(repeats: int = 2000) -> float:
    """CPU seconds of one ``cv2.warpAffine`` of a 288x360 uint8 frame (median of 5 batches)."""
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (288, 360), dtype=np.uint8)
    m = cv2.getRotationMatrix2D((179.5, 143.5), 37.0, 1.1)
    out = []
    for _ in range(5):
        t0 = time.process_time()
        for _ in range(repeats // 5):
            cv2.warpAffine(img, m, (360, 288), flags=cv2.INTER_LINEAR)
        out.append((time.process_time() - t0) / (repeats // 5))
    return float(np.median(out))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="default")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--frames", type=int, default=None, help="default: the preset's")
    ap.add_argument("--write", action="store_true", help="also time writing the flight folder")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    ref_s = reference_op()
    _cached_world.cache_clear()

    rows = []
    with Clock() as c_build:
        flight = render_flight(seed=args.seed, preset=args.preset, n_frames=args.frames)
    rows.append(("scene, label map, truth, frame labels", c_build, 1))
    with Clock() as c_raster:
        flight.world.raster("flight")
    rows.append(("paint the flight-date world raster", c_raster, 1))
    with Clock() as c_ref:
        ref = flight.reference
    rows.append((f"reference ({ref.shape[1]}x{ref.shape[0]} px, paint + degrade)", c_ref, 1))
    n = len(flight)
    with Clock() as c_frames:
        for frame in flight:
            frame.image  # noqa: B018 - rendering happens on access
    rows.append((f"render all {n} frames", c_frames, n))
    if args.write:
        from mlauvv.datasets.folder import write_flight_folder

        with tempfile.TemporaryDirectory() as tmp, Clock() as c_write:
            write_flight_folder(flight, tmp)
        rows.append((f"render + write {n} frames as PNG (folder)", c_write, n))

    total_cpu = c_build.cpu + c_raster.cpu + c_ref.cpu + c_frames.cpu
    total_wall = c_build.wall + c_raster.wall + c_ref.wall + c_frames.wall
    print(f"synthetic render benchmark: preset {args.preset}, seed {args.seed}, {n} frames, 1 core")
    print(f"reference op: cv2.warpAffine 288x360 uint8 = {ref_s * 1e3:.3f} ms CPU")
    print()
    print(f"{'step':<52} {'CPU s':>8} {'wall s':>8} {'per item ms':>12} {'x ref op':>9}")
    for name, c, k in rows:
        per = c.cpu / k
        print(f"{name:<52} {c.cpu:8.2f} {c.wall:8.2f} {per * 1e3:12.2f} {per / ref_s:9.0f}")
    print(f"{'total (build + raster + reference + frames)':<52} {total_cpu:8.2f} {total_wall:8.2f}")
    print()
    print(f"frames/s (CPU): {n / c_frames.cpu:.0f}")
    counts = Counter(r.label for r in flight.records)
    print(
        "labels: "
        + ", ".join(
            f"{k} {counts.get(k, 0)} ({100 * counts.get(k, 0) / n:.1f} %)"
            for k in LAND_COVER_CLASSES
        )
    )


if __name__ == "__main__":
    main()
