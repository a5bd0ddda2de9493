"""Stereo landing: the paper's Table 2 stage timings, distance error vs baseline and range, and
the KNN tracker's matching efficiency / false acceptance.

Run: ``python bench/bench_landing.py [--frames 5] [--repeats 20] [--seeds 2] [--track-frames 20]``
(the defaults take about a minute on an idle core).

* Timings: rectified 640x480 pairs of a synthetic descent (6 m to 0.6 m, B = 0.1 m), the whole
  image as the box, ``max_keypoints = 500`` FAST features; one core (OpenCV and BLAS on one
  thread); CPU time of this process (``time.process_time``), median over ``repeats``. Stages:
  acquisition + pre-processing (gray views, ZNCC window sums), matching (FAST, ZNCC along the
  row in the 16-disparity box around the previous frame's disparity, sub-pixel, left-right
  check), RANSAC (64 three-point disparity planes), refinement (least squares on the inliers,
  Ed, range, horizontal displacement). Reference operations on the same pair, same run:
  ``cv2.StereoSGBM`` (16 disparities, block 7, whole image) and ``cv2.FAST`` detection.
* Distance: nadir views of the pad from height Z at baselines B, ``seeds`` scenes each; error
  = |range - true range| to the box centre (the pad's 1.25 m centre square, clipped); no
  disparity prior (the wide bootstrap places the 16-disparity box). The images are perfectly
  rectified and calibrated, so only matching noise remains; the paper's cameras were not.
  Column ZNCC* degrades the rig: right view 0.5 px lower, 4 more gray levels of noise, fB
  assumed 1 % too large (a calibration error passes into the range one to one).
* Tracker: a 640x480 descent; after each frame 2 x ``patterns`` boxes jittered 5 % around the
  true landing box (positives) and elsewhere (negatives, IoU < 0.1) are classified; efficiency
  = accepted positives, FAR = accepted negatives, at the default threshold and swept.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import time  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from mlauvv.datasets.synthetic_stereo import (  # noqa: E402
    DEFAULT_CAMERA,
    make_scene,
    render_descent,
    render_pair,
    target_box_in_view,
    truth_at,
)
from mlauvv.framework.core.stereo_geometry import (  # noqa: E402
    attitude_matrix,
    horizontal_displacement,
    pixel_rays,
)
from mlauvv.framework.landing.evaluation import run_tracker  # noqa: E402
from mlauvv.plugins.landing import SgbmStereo, StereoRig, ZnccStereo  # noqa: E402
from mlauvv.plugins.landing.plane import ransac_inliers, refine_plane  # noqa: E402
from mlauvv.plugins.landing.stereo import _WindowStats, check_pair, detect_fast  # noqa: E402
from mlauvv.plugins.landing.tracker import KnnTracker  # noqa: E402

PAPER_MS = {
    "acquisition + pre-processing": 3.0,
    "matching (500 features)": 17.0,
    "RANSAC": 4.0,
    "refinement": 1.0,
}


def cpu_ms(fn, repeats: int) -> tuple[float, object]:
    out, times = None, []
    for _ in range(repeats):
        t = time.process_time()
        out = fn()
        times.append((time.process_time() - t) * 1e3)
    return float(np.median(times)), out


def stage_timings(frames, repeats: int) -> dict[str, float]:
    z = ZnccStereo()
    rng = np.random.default_rng(0)
    acc: dict[str, list[float]] = {}
    n_feat = []
    for f in frames:
        rig = StereoRig(f.camera, f.baseline)
        prior = rig.fb / f.target_height  # stands in for the previous frame's disparity
        lo, hi = z.disparity_range(prior)
        h, w = f.left.shape

        def pre(f=f):
            lg, rg = check_pair(f.left, f.right)
            return _WindowStats(lg, z.window), _WindowStats(rg, z.window)

        t_pre, (ls, rs) = cpu_ms(pre, repeats)

        def match(ls=ls, rs=rs, lo=lo, hi=hi, f=f, w=w, h=h):
            pts = detect_fast(
                f.left,
                (0, 0, w, h),
                threshold=z.fast_threshold,
                max_points=500,
                border=z.window // 2,
            )
            xs, ys = pts[:, 0], pts[:, 1]
            keep = ls.norm[ys, xs] / z.window >= z.min_patch_std
            xs, ys = xs[keep], ys[keep]
            disp, _, good = z._match_at(ls, rs, xs, ys, lo, hi)
            good &= disp >= z.min_valid_disparity
            return np.column_stack([xs[good], ys[good]]).astype(float), disp[good]

        t_match, (uv, d) = cpu_ms(match, repeats)
        n_feat.append(len(d))
        t_ransac, inl = cpu_ms(lambda uv=uv, d=d: ransac_inliers(uv, d, rng), repeats)
        r_wc = attitude_matrix(*f.attitude)

        def refine(uv=uv, d=d, inl=inl, rig=rig, r_wc=r_wc, w=w, h=h):
            fit = refine_plane(uv, d, inl)
            ed = float(np.mean(rig.fb / d[fit.inliers]))
            dc = fit.disparity_at((w - 1) / 2, (h - 1) / 2)
            ray = pixel_rays(
                (w - 1) / 2, (h - 1) / 2, rig.camera.fx, rig.camera.fy, rig.camera.cx, rig.camera.cy
            )
            return ed, horizontal_displacement(rig.fb / dc * float(np.linalg.norm(ray)), ray, r_wc)

        t_ref, _ = cpu_ms(refine, repeats)
        t_full, _ = cpu_ms(
            lambda f=f, rig=rig, prior=prior: z.estimate(
                f.left, f.right, rig=rig, attitude=f.attitude, disparity_prior=prior
            ),
            repeats,
        )
        sgbm = cv2.StereoSGBM_create(
            minDisparity=lo, numDisparities=16, blockSize=7, P1=8 * 49, P2=32 * 49
        )
        t_sgbm, _ = cpu_ms(lambda f=f, sgbm=sgbm: sgbm.compute(f.left, f.right), repeats)
        fast = cv2.FastFeatureDetector_create(threshold=z.fast_threshold)
        t_fast, _ = cpu_ms(lambda f=f, fast=fast: fast.detect(f.left, None), repeats)
        for k, v in (
            ("acquisition + pre-processing", t_pre),
            ("matching (500 features)", t_match),
            ("RANSAC", t_ransac),
            ("refinement", t_ref),
            ("end-to-end estimate()", t_full),
            ("ref: cv2.StereoSGBM 640x480", t_sgbm),
            ("ref: cv2.FAST detect", t_fast),
        ):
            acc.setdefault(k, []).append(v)
    out = {k: float(np.mean(v)) for k, v in acc.items()}
    out["_features"] = float(np.mean(n_feat))
    return out


def distance_table(seeds: int, baselines, ranges):
    rows = {}
    cam = DEFAULT_CAMERA
    z = ZnccStereo(bootstrap_max_disparity=320)
    s = SgbmStereo(bootstrap_max_disparity=320)
    scenes = [make_scene(np.random.default_rng(100 + k)) for k in range(seeds)]
    for b in baselines:
        for rz in ranges:
            errs = {"zncc": [], "sgbm": [], "degraded": []}
            for k, scene in enumerate(scenes):
                centre = np.array([0.0, 0.0, scene.target_z + rz])
                att = (0.0, 0.0, 30.0 * k)
                f = render_pair(
                    scene,
                    camera=cam,
                    baseline=b,
                    centre=centre,
                    attitude=att,
                    rng=np.random.default_rng(k),
                )
                box, _ = target_box_in_view(
                    scene, 0.5 * scene.pad_size, cam, centre, attitude_matrix(*att)
                )
                rig = StereoRig(cam, b)
                truth = truth_at(f, box[0] + (box[2] - 1) / 2, box[1] + (box[3] - 1) / 2)["range"]
                for name, algo in (("zncc", z), ("sgbm", s)):
                    e = algo.estimate(f.left, f.right, rig=rig, box=box, attitude=att)
                    errs[name].append(abs(e.range_m - truth) if e.valid else np.nan)
                left, right = degrade(f.left, f.right, np.random.default_rng(k))
                e = z.estimate(left, right, rig=StereoRig(cam, 1.01 * b), box=box, attitude=att)
                errs["degraded"].append(abs(e.range_m - truth) if e.valid else np.nan)
            rows[(b, rz)] = errs
    return rows


def degrade(left, right, rng):
    """A cheaper rig: right view 0.5 px lower (rectification error), 4 gray levels more noise."""
    h, w = right.shape
    m = np.float32([[1, 0, 0], [0, 1, 0.5]])
    right = cv2.warpAffine(right, m, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    out = []
    for img in (left, right):
        noisy = img.astype(np.float32) + rng.normal(0, 4.0, img.shape).astype(np.float32)
        out.append(np.clip(noisy, 0, 255).astype(np.uint8))
    return out


PAPER_DIST = {
    (0.06, 0.6): "< 0.0005",
    (0.06, 1.0): "0.2",
    (0.1, 1.0): "< 0.5",
    (0.1, 2.0): "< 0.1",
    (0.3, 6.0): "usable",
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=5)
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--track-frames", type=int, default=20)
    ap.add_argument("--patterns", type=int, default=125, help="positives (and negatives) per frame")
    args = ap.parse_args()
    cv2.setNumThreads(1)

    descent = render_descent(seed=0, n_frames=args.frames)
    t = stage_timings(list(descent), args.repeats)
    print(
        f"Table 2 - stage timings, 640x480, one core, CPU ms (median of {args.repeats}, mean of {args.frames} frames; {t['_features']:.0f} matched features/frame)"
    )
    print(f"{'stage':34s} {'mlauvv ms':>10s} {'paper ms':>9s}")
    total = 0.0
    for k, paper in PAPER_MS.items():
        total += t[k]
        print(f"{k:34s} {t[k]:10.2f} {paper:9.1f}")
    print(f"{'total (sum of stages)':34s} {total:10.2f} {sum(PAPER_MS.values()):9.1f}")
    print(
        f"{'frames/s (1000 / total)':34s} {1000 / total:10.1f} {1000 / sum(PAPER_MS.values()):9.1f}"
    )
    full = t["end-to-end estimate()"]
    print(f"{'end-to-end estimate() (ms, fps)':34s} {full:10.2f} {1000 / full:9.1f}")
    for k in ("ref: cv2.StereoSGBM 640x480", "ref: cv2.FAST detect"):
        print(f"{k:34s} {t[k]:10.2f}   ratio estimate()/ref = {full / t[k]:.2f}")

    baselines, ranges = (0.06, 0.1, 0.3), (0.6, 1.0, 2.0, 4.0, 6.0)
    rows = distance_table(args.seeds, baselines, ranges)
    print(
        f"\nDistance error |range - truth| (m), mean of {args.seeds} scenes, f = {DEFAULT_CAMERA.fx:.0f} px"
    )
    print(
        f"{'B (m)':>6s} {'Z (m)':>6s} {'d (px)':>7s} {'Z^2/fB':>8s} {'ZNCC':>8s} {'SGBM':>8s} {'ZNCC*':>8s} {'paper':>10s}"
    )
    for (b, rz), e in rows.items():
        d = DEFAULT_CAMERA.fx * b / rz
        zn, sg, dg = (
            np.nanmean(e[k]) if not np.all(np.isnan(e[k])) else np.nan
            for k in ("zncc", "sgbm", "degraded")
        )
        inv = sum(np.isnan(e["zncc"]))
        print(
            f"{b:6.2f} {rz:6.1f} {d:7.1f} {rz * rz / (DEFAULT_CAMERA.fx * b):8.3f} {zn:8.4f} {sg:8.4f} {dg:8.4f} {PAPER_DIST.get((b, rz), ''):>10s}"
            + (f"  ({inv} invalid)" if inv else "")
        )

    print("ZNCC*: right view 0.5 px lower, +4 gray levels noise, fB assumed 1 % too large")

    track = render_descent(seed=1, n_frames=args.track_frames)
    print(
        f"\nKNN tracker (8 x 128-byte neurons), {args.track_frames}-frame 640x480 descent, 5 % jitter"
    )
    print(
        f"{'norm':5s} {'success':>8s} {'patterns':>9s} {'eff@thr':>8s} {'FAR@thr':>8s} {'thr for FAR<=8%':>16s} {'eff there':>10s}"
    )
    sweeps = []
    for norm in ("l1", "l2"):
        run = run_tracker(
            track,
            KnnTracker(norm=norm),
            rng=np.random.default_rng(2),
            positives=args.patterns,
            negatives=args.patterns,
            jitter=0.05,
        )
        eff, far, npos, nneg = run.matching()
        if not (run.pos_distances and run.neg_distances):
            print(f"{norm:5s} no patterns (the true box left the image in every frame)")
            continue
        neg = np.sort(np.concatenate(run.neg_distances))
        thr8 = int(neg[int(0.08 * len(neg))]) - 1 if len(neg) else 0
        eff8, far8, _, _ = run.matching(thr8)
        print(
            f"{norm:5s} {run.success_rate:8.1%} {npos + nneg:9d} {eff:8.1%} {far:8.1%} {thr8:16d} {eff8:9.1%} (FAR {far8:.1%})"
        )
        sweeps.append((norm, run))
    print("paper: 3478 of 5000 patterns matched (71 %), FAR 8 %")
    print("threshold sweep (L1: mean |diff| per byte; L2: rms per byte) -> efficiency / FAR")
    for norm, run in sweeps:
        cells = []
        for per_byte in (12, 18, 24, 30, 36):
            thr = per_byte * 128 if norm == "l1" else int(per_byte * 128**0.5)
            e, fa, _, _ = run.matching(thr)
            cells.append(f"{per_byte}: {e:.0%} / {fa:.0%}")
        print(f"  {norm}: " + ",  ".join(cells))


if __name__ == "__main__":
    main()
