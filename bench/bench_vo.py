"""Visual-odometry accuracy: median displacement error against ground truth per estimator/model.

Run: ``python bench/bench_vo.py [--synthetic-pairs 20] [--brighton-pairs 6] [--seneca-pairs 6]
[--no-real]`` (the defaults keep it near a minute; the report used 15 and 12 real pairs).

* synthetic: consecutive frames of ``render_flight(seed=0)`` (the default RMAX-like flight,
  0.7 m between frames) and frames 5 apart (3.5 m); error = ``|d_vo - d_truth|`` (m); the VO
  uses the frames' heading and altitude PRIORS, as the navigator does.
* Brighton: up to 15 consecutive pairs inside its three strips (~13 m apart); image top points
  NE (heading 45) throughout; error vs the GPS displacement (consumer GPS, 2-5 m).
* Seneca: consecutive pairs less than 45 m apart (no heading is known, so only the step
  length is compared: ``| |d_vo| - |d_gps| |``); altitude from the measured 0.099 m/px GSD.

Real data come from ``$MLAUVV_DATA`` or ``../shared/data`` and are skipped when absent. The
reference operation is ``cv2.ORB_create().detectAndCompute`` on the first synthetic frame,
timed in the same run, so runtimes are also given as a ratio. Times are CPU seconds of this
process (``time.process_time``, OpenCV on one thread), which a busy shared machine disturbs
less than wall time.
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from mlauvv.datasets.synthetic import render_flight
from mlauvv.framework.core.imageio import read_image
from mlauvv.framework.core.registry import registries
from mlauvv.framework.core.types import CameraIntrinsics, Frame, FrameRecord

ESTIMATORS = ("orb", "sift", "klt")
MODELS = ("affine", "homography", "fundamental")
_CAMERAS = {"seneca": (4.3, 6.17), "brighton": (3.61, 6.17)}  # focal mm, sensor width mm


def data_dir() -> Path | None:
    env = os.environ.get("MLAUVV_DATA")
    cand = Path(env) if env else Path(__file__).resolve().parents[2] / "shared" / "data"
    return cand if cand.is_dir() else None


def synthetic_pairs(n: int, gap: int) -> list[tuple[Frame, Frame, np.ndarray]]:
    fl = render_flight(seed=0, n_frames=n * gap + 1)
    out = []
    for i in range(0, n * gap, gap):
        a, b = fl[i], fl[i + gap]
        out.append((a, b, np.subtract(b.position, a.position)))
    return out


def _real_frame(root: Path, ds: str, folder: str, row: dict, index: int) -> Frame:
    img = read_image(root / ds / folder / row["file"], gray=True)
    h, w = img.shape
    cam = CameraIntrinsics.from_focal_mm(*_CAMERAS[ds], 6.17 * h / w, w, h)
    alt = 0.099 * cam.fx if ds == "seneca" else float(row["rel_alt_m"])
    rec = FrameRecord(
        index=index,
        timestamp=float(index),
        camera=cam,
        altitude=alt,
        heading=45.0 if ds == "brighton" else None,
        position=(float(row["utm_e"]), float(row["utm_n"])),
        name=row["file"],
    )
    return Frame(rec, img)


def real_pairs(
    root: Path, ds: str, folder: str, limit: int
) -> list[tuple[Frame, Frame, np.ndarray]]:
    rows = list(csv.DictReader((root / ds / "frames_gps.csv").open()))
    out = []
    for i in range(len(rows) - 1):
        if ds == "seneca" and i == 0:
            continue  # IMG_0446 was downscaled from another size: its scale differs
        if ds == "brighton" and i % 6 == 5:
            continue  # the turn between two strips: no overlap
        d = np.array([float(rows[i + 1][k]) - float(rows[i][k]) for k in ("utm_e", "utm_n")])
        if ds == "seneca" and np.hypot(*d) > 45.0:
            continue  # strip turns
        out.append((_real_frame(root, ds, folder, rows[i], i),
                    _real_frame(root, ds, folder, rows[i + 1], i + 1), d))  # fmt: skip
        if len(out) >= limit:
            break
    return out


def evaluate(pairs, *, magnitude_only: bool) -> dict[tuple[str, str], tuple[float, int, float]]:
    """(estimator, model) -> (median error m, invalid pairs, mean runtime ms)."""
    res = {}
    for est in ESTIMATORS:
        for model in MODELS:
            vo = registries().vo.create(est, model=model)
            errs, bad, ms = [], 0, []
            for a, b, truth in pairs:
                t0 = time.process_time()
                m = vo.estimate(a, b)
                ms.append(1e3 * (time.process_time() - t0))
                if not m.valid:
                    bad += 1
                    continue
                if magnitude_only:
                    errs.append(abs(np.hypot(*m.position) - np.hypot(*truth)))
                else:
                    errs.append(float(np.hypot(*(m.position - truth))))
            med = float(np.median(errs)) if errs else float("nan")
            res[(est, model)] = (med, bad, float(np.mean(ms)))
    return res


def print_table(title: str, n: int, res, ref_ms: float) -> None:
    print(f"\n{title} ({n} pairs): median error (m) / invalid / runtime ms (x ORB detect)")
    print(f"{'':6}" + "".join(f"{m:>30}" for m in MODELS))
    for est in ESTIMATORS:
        cells = []
        for model in MODELS:
            med, bad, ms = res[(est, model)]
            cells.append(f"{med:>8.2f} m {bad:>3d} inv {ms:>6.0f} ms ({ms / ref_ms:>4.1f}x)")
        print(f"{est:6}" + "".join(f"{c:>30}" for c in cells))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--synthetic-pairs", type=int, default=20)
    ap.add_argument("--brighton-pairs", type=int, default=6)
    ap.add_argument("--seneca-pairs", type=int, default=6)
    ap.add_argument("--no-real", action="store_true")
    a = ap.parse_args()
    cv2.setNumThreads(1)
    syn1 = synthetic_pairs(a.synthetic_pairs, 1)
    img = syn1[0][0].gray
    orb = cv2.ORB_create(nfeatures=1500)
    t0 = time.process_time()
    for _ in range(20):
        orb.detectAndCompute(img, None)
    ref_ms = 1e3 * (time.process_time() - t0) / 20
    print(f"reference: ORB detectAndCompute on one 288x360 frame = {ref_ms:.2f} ms")
    print_table("synthetic, consecutive frames (~0.7 m)", len(syn1),
                evaluate(syn1, magnitude_only=False), ref_ms)  # fmt: skip
    syn5 = synthetic_pairs(a.synthetic_pairs, 5)
    print_table("synthetic, 5 frames apart (~3.5 m)", len(syn5),
                evaluate(syn5, magnitude_only=False), ref_ms)  # fmt: skip
    root = None if a.no_real else data_dir()
    if root is None:
        print(
            "\nreal data not found (set MLAUVV_DATA): Brighton and Seneca skipped", file=sys.stderr
        )
        return
    br = real_pairs(root, "brighton", "frames_2000", a.brighton_pairs)
    print_table("Brighton 2000x1125, heading 45, vs GPS displacement", len(br),
                evaluate(br, magnitude_only=False), ref_ms)  # fmt: skip
    se = real_pairs(root, "seneca", "frames_900", a.seneca_pairs)
    print_table("Seneca 900x675, no heading, | |d| - |d_gps| |", len(se),
                evaluate(se, magnitude_only=True), ref_ms)  # fmt: skip


if __name__ == "__main__":
    main()
