"""``flight import`` of real data: its cost, and how good the priors it derives are.

Run ``python bench/bench_import.py [--pairs N] [--chain]``. Needs the Seneca data (``$MLAUVV_DATA`` or
``../shared/data``); writes only into a temporary directory.

Seneca's GPS log has no heading and only altitude above sea level, so import derives both
(GPS track + image-motion calibration, see :mod:`mlauvv.datasets.importer`). This checks them
against an independent estimate: each frame registered to the orthomosaic (SIFT + RANSAC
similarity, searched near its GPS position) gives its true heading (rotation) and, from the
scale, its height above ground. The time of the import is reported as a ratio to decoding every
frame once (the reference operation, timed in the same run).
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import time
import warnings
from pathlib import Path

import cv2
import numpy as np

from mlauvv.datasets import load_flight
from mlauvv.datasets.importer import import_flight
from mlauvv.framework.core.imageio import read_image


def data_root() -> Path:
    env = os.environ.get("MLAUVV_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[1].parent / "shared" / "data"


def register_to_reference(flight, *, radius_px: float = 250.0):
    """Per frame that registers: (record, true heading deg, true height above ground m)."""
    ref = flight.reference
    sift = cv2.SIFT_create(nfeatures=4000)
    kpm, dm = sift.detectAndCompute(ref.gray, None)
    ptm = np.float32([k.pt for k in kpm])
    bf = cv2.BFMatcher(cv2.NORM_L2)
    out = []
    for rec in flight.records:
        if rec.position is None:
            continue
        col, row = ref.map_to_pixel(*rec.position)
        near = np.hypot(ptm[:, 0] - col, ptm[:, 1] - row) < radius_px
        if near.sum() < 10:
            continue
        # Frames are brought to twice the reference's resolution by their prior GSD; SIFT's
        # scale invariance absorbs the prior's error.
        s = 2.0 * rec.camera.gsd(rec.altitude) / ref.gsd
        small = cv2.resize(
            read_image(rec.source, gray=True), None, fx=s, fy=s, interpolation=cv2.INTER_AREA
        )
        kp, d = sift.detectAndCompute(small, None)
        if d is None or len(d) < 10:
            continue
        knn = bf.knnMatch(d, dm[near], k=2)
        good = [m[0] for m in knn if len(m) == 2 and m[0].distance < 0.8 * m[1].distance]
        if len(good) < 8:
            continue
        src = np.float32([kp[g.queryIdx].pt for g in good]) / s
        dst = ptm[near][[g.trainIdx for g in good]]
        m, inl = cv2.estimateAffinePartial2D(src, dst, method=cv2.RANSAC, ransacReprojThreshold=3.0)
        if m is None or int(inl.sum()) < 8:
            continue
        up = m[:, :2] @ np.array([0.0, -1.0])  # the frame's top in the north-up reference
        heading = math.degrees(math.atan2(up[0], -up[1])) % 360.0
        gsd = math.hypot(m[0, 0], m[1, 0]) * ref.gsd
        out.append((rec, heading, gsd * 0.5 * (rec.camera.fx + rec.camera.fy)))
    return out


def accuracy_rows(flight, checked) -> list[str]:
    herr = np.array([(rec.heading - h + 180.0) % 360.0 - 180.0 for rec, h, _ in checked])
    aerr = np.array([rec.altitude - a for rec, _, a in checked])
    rows = []
    for name, e in (("heading error (deg)", herr), ("altitude error (m)", aerr)):
        rows.append(
            f"  {name:<26}{np.median(e):>9.1f}{np.median(np.abs(e)):>10.1f}"
            f"{np.percentile(np.abs(e), 90):>9.1f}"
        )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=48, help="--calibrate-pairs of the import")
    ap.add_argument(
        "--chain", action="store_true", help="also import with --chain-headings (slower)"
    )
    args = ap.parse_args()
    seneca = data_root() / "seneca"
    if not seneca.is_dir():
        print(f"Seneca data not found under {seneca.parent}: nothing to measure")
        return
    warnings.simplefilter("ignore")
    frames = sorted((seneca / "frames_900").glob("*.jpg"))
    t0 = time.perf_counter()
    for f in frames:
        read_image(f)
    t_decode = time.perf_counter() - t0
    variants = [(f"--calibrate-pairs {args.pairs}", {"calibrate_pairs": args.pairs})]
    if args.chain:
        variants.append(("--chain-headings", {"chain": True}))
    print(f"{'operation':<40}{'seconds':>9}{'ratio':>8}")
    print(f"{'decode every Seneca frame once (ref.)':<40}{t_decode:>9.2f}{1.0:>8.2f}")
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for k, (label, opts) in enumerate(variants):
            t0 = time.perf_counter()
            res = import_flight(seneca, out=Path(tmp) / f"v{k}", **opts)
            dt = time.perf_counter() - t0
            print(f"{'flight import ' + label:<40}{dt:>9.2f}{dt / t_decode:>8.2f}")
            flight = load_flight(res.manifest)
            results.append((label, res, flight, register_to_reference(flight)))
    for label, res, flight, checked in results:
        print()
        print(f"import {label}")
        print(f"  heading prior:  {res.notes['heading_source']}")
        print(f"  altitude prior: {res.notes['altitude_source']}")
        if not checked:
            print("  no frame registered to the mosaic: no accuracy figures")
            continue
        true_alt = np.median([a for _, _, a in checked])
        print(
            f"  priors vs registration to the mosaic ({len(checked)} of {len(flight)} frames, "
            f"registered height median {true_alt:.1f} m)"
        )
        print(f"  {'':<26}{'median':>9}{'|median|':>10}{'p90 |.|':>9}")
        for row in accuracy_rows(flight, checked):
            print(row)


if __name__ == "__main__":
    main()
