"""Robust matchers: fix latency against the bare OpenCV chain, and cross-date accuracy on NAIP.

    python bench/bench_robust.py [--reps N] [--naip-frames 30] [--seeds 3 4 5] [--skip-speed]
                                 [--clock wall|cpu]

**Speed** (one core): the scene of ``bench_pipelines.py`` (a 288x360 frame at the reference GSD
in a 400x400 window). Each pipeline's ``locate`` -- with a known heading, and with the heading
searched for a 2, 5 and 10 deg sigma -- is timed interleaved with the bare OpenCV chain
(``GaussianBlur`` 5x5 + ``Canny`` + ``matchTemplate`` ``TM_CCOEFF_NORMED`` of the same window);
the ratio is the median over adjacent pairs (``--clock cpu``: of this thread's CPU time, which a
loaded machine disturbs less than the wall clock; OpenCV runs on this one thread here). Target
(issue 11): the default robust fix <= 3x.
Relocalisation (no prior, heading unknown) is timed on the whole 800x800 reference.

**Accuracy**: NAIP 2010 frames (600 m, 2.5 m/px, random positions and headings) against the
NAIP 2020 reference (5 m/px), position prior within 100 m, heading prior with a 10 and a 30 deg
error std, that sigma given to the search (``crossdate_frames.naip_cases``). Printed: the share
of fixes within 15 m of the truth (an invalid fix counts as a miss), per pipeline, over
``--seeds``, and the median heading error of the valid fixes.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_pipelines import GSD, WINDOW, interleaved, scene
from crossdate_frames import data_dir, heading_error, naip_cases
from mlauvv.framework.evaluation.localize import ROBUST_DEFAULT_PIPELINE
from mlauvv.framework.evaluation.pipeline import Pipeline

TARGET_RATIO = 3.0
SPEED_SPECS = ("gauss+canny+ncc", "gauss+none+ncc", "gauss+none+gradorient", "none+none+sift",
               "none+none+orb")  # fmt: skip
ACCURACY_SPECS = ("gauss+canny+ncc", "gauss+none+ncc", "gauss+none+gradorient",
                  "none+none+sift", "none+none+orb")  # fmt: skip


def interleaved_cpu(fn, ref_fn, reps: int) -> tuple[float, float, float]:
    """:func:`bench_pipelines.interleaved` timed with ``time.thread_time``."""
    for _ in range(2):
        fn(), ref_fn()
    a, b = [], []
    for _ in range(max(5, reps)):
        t0 = time.thread_time()
        fn()
        t1 = time.thread_time()
        ref_fn()
        t2 = time.thread_time()
        a.append(t1 - t0)
        b.append(t2 - t1)
    ratios = [x / y for x, y in zip(a, b, strict=True) if y > 0]
    return statistics.median(a) * 1e3, statistics.median(b) * 1e3, statistics.median(ratios)


def speed(reps: int, clock: str = "wall") -> None:
    ref, frame, centre = scene()
    gray = frame.gray
    x0, y0 = 200, 230
    win_edges = np.ascontiguousarray(
        (cv2.Canny(ref.gray[y0 : y0 + WINDOW, x0 : x0 + WINDOW], 50, 150) > 0).astype(np.uint8)
    )

    def chain() -> object:
        e = cv2.Canny(cv2.GaussianBlur(gray, (5, 5), 1.0), 50, 150)
        return cv2.matchTemplate(win_edges, e, cv2.TM_CCOEFF_NORMED)

    timed = interleaved_cpu if clock == "cpu" else interleaved
    print(f"speed: frame 288x360 at the reference GSD, window {WINDOW}x{WINDOW}, one core, "
          f"{clock} clock")  # fmt: skip
    print(f"\n{'pipeline':<24}{'heading sigma':>14}{'ms':>9}{'chain ms':>10}{'ratio':>8}  target")
    for spec in SPEED_SPECS:
        pipe = Pipeline.from_spec(spec)
        for sigma in (0.0, 2.0, 5.0, 10.0):
            if sigma and pipe.matcher.__class__.__name__ in ("SiftMatcher", "OrbMatcher"):
                continue  # a similarity matcher measures the heading: no search to time

            def fix(p=pipe, s=sigma):
                return p.locate(frame, ref, centre, window_m=WINDOW * GSD, heading_sigma_deg=s)

            m = fix()
            assert m.valid and np.hypot(*(m.position - np.asarray(centre))) < 2 * GSD, (spec, m)
            t, tc, ratio = timed(fix, chain, reps)
            mark = "" if spec != ROBUST_DEFAULT_PIPELINE else (
                "ok" if ratio <= TARGET_RATIO else f"MISSES {TARGET_RATIO}x")  # fmt: skip
            print(f"{spec:<24}{sigma:>14.0f}{t:>9.2f}{tc:>10.3f}{ratio:>8.2f}  {mark}")
    noh = type(frame)(frame.record.__class__(**{**frame.record.__dict__, "heading": None}),
                      frame.image)  # fmt: skip
    print(f"\n{'relocalisation (800x800 reference, heading unknown)':<52}{'ms':>9}")
    for spec in SPEED_SPECS:
        pipe = Pipeline.from_spec(spec)
        pipe.locate(noh, ref, None)
        ts = []
        for _ in range(3):
            t0 = time.perf_counter()
            m = pipe.locate(noh, ref, None)
            ts.append(time.perf_counter() - t0)
        ok = m.valid and np.hypot(*(m.position - np.asarray(centre))) < 2 * GSD
        print(f"{spec:<52}{statistics.median(ts) * 1e3:>9.1f}  {'found' if ok else 'MISSED'}")


def accuracy(n: int, seeds: list[int]) -> None:
    pipes = {s: Pipeline.from_spec(s) for s in ACCURACY_SPECS}
    print(f"\naccuracy: NAIP 2010 frames vs 2020 reference, 600 m, {n} frames x seeds {seeds}; "
          "share of fixes within 15 m (invalid = miss)")  # fmt: skip
    print(f"{'pipeline':<24}{'heading std':>12}{'searched':>10}{'within 15 m':>13}"
          f"{'valid':>8}{'med heading err':>17}{'ms/fix':>8}")  # fmt: skip
    for std in (10.0, 30.0):
        cases = [c for s in seeds for c in naip_cases(s, n, heading_std=std)]
        for spec, pipe in pipes.items():
            for sigma in (0.0, std):
                if sigma == 0.0 and "+gradorient" not in spec and "+canny+" not in spec:
                    continue  # the unsearched rows show what the search buys, for two
                hits = valid = 0
                herr, ts = [], []
                for c in cases:
                    t0 = time.perf_counter()
                    m = pipe.locate(c.frame, c.reference, c.prior, window_m=c.window_m,
                                    heading_sigma_deg=sigma)  # fmt: skip
                    ts.append(time.perf_counter() - t0)
                    if m.valid:
                        valid += 1
                        hits += np.hypot(*(m.position - np.asarray(c.frame.position))) <= 15.0
                        herr.append(heading_error(m.extras["heading_deg"], c.true_heading))
                med = f"{np.median(herr):.1f}" if herr else "-"
                print(f"{spec:<24}{std:>12.0f}{'yes' if sigma else 'no':>10}"
                      f"{hits / len(cases):>13.1%}{valid / len(cases):>8.0%}{med:>17}"
                      f"{statistics.median(ts) * 1e3:>8.0f}")  # fmt: skip


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=40)
    ap.add_argument("--naip-frames", type=int, default=30)
    ap.add_argument("--seeds", type=int, nargs="*", default=[3, 4, 5])
    ap.add_argument("--skip-speed", action="store_true")
    ap.add_argument("--clock", choices=("wall", "cpu"), default="wall")
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    if not args.skip_speed:
        speed(args.reps, args.clock)
    if args.naip_frames:
        if data_dir() is None:
            print("\nNAIP data not found (set MLAUVV_DATA): accuracy skipped")
        else:
            accuracy(args.naip_frames, args.seeds)


if __name__ == "__main__":
    main()
