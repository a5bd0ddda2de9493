"""Edge extractors on 288x360 frames: float MLP, CPU LUT, cv2.Sobel + threshold, cv2.Canny.

Run ``python bench/bench_edges.py [--frames N] [--repeats R] [--threads T]``. Frames are real
Seneca frames (median-filtered, resized to 360x288) when the data directory is found
(``$MLAUVV_DATA`` or ``../shared/data``), synthetic aerial-like frames otherwise. All four
operations run in the same process on the same frames, interleaved (see
:func:`mlauvv.framework.evaluation.edge_timing.time_operations`); ratios are what to compare across machines,
the paper's Table 2 (Raspberry Pi B, 700 MHz ARM11; Spartan-6 over SPI) is printed beside them.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import cv2
import numpy as np

from mlauvv.framework.evaluation.edge_timing import (
    PAPER_TABLE2_S,
    edge_operations,
    textured_frame,
    time_operations,
)

H, W = 288, 360


def load_frames(n: int) -> tuple[list[np.ndarray], str]:
    env = os.environ.get("MLAUVV_DATA")
    root = Path(env) if env else Path(__file__).resolve().parents[1].parent / "shared" / "data"
    files = sorted((root / "seneca" / "frames_900").glob("*.jpg"))
    if files:
        pick = [files[i] for i in np.linspace(0, len(files) - 1, n).astype(int)]
        frames = []
        for f in pick:
            gray = cv2.imread(str(f), cv2.IMREAD_GRAYSCALE)
            frames.append(cv2.medianBlur(cv2.resize(gray, (W, H), interpolation=cv2.INTER_AREA), 3))
        return frames, f"{n} real Seneca frames (resized to {W}x{H}, median 3x3)"
    return [textured_frame(H, W, seed=s) for s in range(n)], f"{n} synthetic {W}x{H} frames"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=8)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--threads", type=int, default=None, help="cv2.setNumThreads (default: cv2's)")
    args = ap.parse_args()
    if args.threads is not None:
        cv2.setNumThreads(args.threads)
    frames, what = load_frames(args.frames)
    ops = edge_operations()
    lut = ops["CPU LUT"]
    assert all(np.array_equal(lut(f), ops["float MLP"](f)) for f in frames), "LUT != float MLP"
    t = time_operations(frames, repeats=args.repeats, ops=ops)
    paper = {
        "float MLP": PAPER_TABLE2_S["MLP CPU"],
        "CPU LUT": PAPER_TABLE2_S["MLP-LUT FPGA"],  # the paper's LUT ran on the FPGA
        "cv2.Sobel + threshold": PAPER_TABLE2_S["Sobel CPU"],
        "cv2.Canny": PAPER_TABLE2_S["Canny CPU"],
    }
    sobel = t["cv2.Sobel + threshold"]
    print(f"{what}; best of {args.repeats} interleaved passes; cv2 threads {cv2.getNumThreads()}")
    print(
        f"{'operation':24s} {'ms/frame':>10s} {'/ Sobel':>8s} {'paper s':>8s} {'paper / Sobel':>14s}"
    )
    for name, sec in t.items():
        p = paper[name]
        print(
            f"{name:24s} {sec * 1e3:10.3f} {sec / sobel:8.2f} {p:8.3f} "
            f"{p / PAPER_TABLE2_S['Sobel CPU']:14.2f}"
        )
    print(
        f"float MLP / CPU LUT = {t['float MLP'] / t['CPU LUT']:.0f}x (target >= 50; paper "
        f"MLP CPU / MLP-LUT FPGA = {PAPER_TABLE2_S['MLP CPU'] / PAPER_TABLE2_S['MLP-LUT FPGA']:.1f}x)"
    )
    print(f"CPU LUT / Sobel+threshold = {t['CPU LUT'] / sobel:.2f} (target <= 2)")
    print("paper column 'CPU LUT' is its MLP-LUT on the FPGA, transfer included (Table 2)")


if __name__ == "__main__":
    main()
