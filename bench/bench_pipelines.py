"""Latency of template-matching stages and whole pipelines against the bare OpenCV chain.

    python bench/bench_pipelines.py [--reps N] [--threads T] [--fpga]

Inputs: a 288x360 gray frame against a 400x400 search window. The frame is a crop of a
textured reference at the reference's own GSD with heading 0, so that a pipeline's template
is the whole 288x360 frame, exactly what the reference chain matches (a real frame at
0.12 m/px shrinks to ~70x86 px at 0.5 m/px and would make the pipeline look much cheaper).

* **Stages**: every registered filter and edge extractor on the frame, every matcher with the
  frame's Canny edges (288x360) as template in a 400x400 edge window, and the north-up warp.
* **Pipelines**: ``Pipeline.locate`` per frame (warp, filter, edges, window crop, match, PSR,
  covariance) with the reference edges cached, as in a flight.
* **Reference**: the bare OpenCV chain ``cv2.GaussianBlur`` (5x5, sigma 1) + ``cv2.Canny``
  (50, 150) on the frame + ``cv2.matchTemplate`` (``TM_CCOEFF_NORMED``) against the cached
  400x400 window edges, timed interleaved with each pipeline in the same run.

Times are medians over ``--reps`` calls after warm-up (fewer for calls slower than 20 ms, so
that the run stays near a minute). A pipeline and the chain are called alternately; its ratio
is the median over pairs of adjacent calls of pipeline time / chain time. OpenCV runs on ``--threads`` threads
(default 1, so that the numbers depend less on what else the machine is doing). The FPGA-simulation edge
extractor (``mlp-fpga``, an iverilog run per image) is only timed with ``--fpga``.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import cv2
import numpy as np

from mlauvv.framework.core.geometry import warp_north_up
from mlauvv.framework.core.registry import registries
from mlauvv.framework.core.types import CameraIntrinsics, Frame, FrameRecord, ReferenceMap
from mlauvv.framework.evaluation.pipeline import PRESETS, Pipeline

H, W, WINDOW = 288, 360, 400
GSD = 0.5
TARGET_RATIO = 1.5
SLOW_EDGES = {"mlp-fpga"}
SLOW_BUDGET_S = 0.8
"""Time budget of one measurement; calls slower than this over ``reps`` get fewer reps."""


def scene(seed: int = 0) -> tuple[ReferenceMap, Frame, tuple[float, float]]:
    """A textured reference, a heading-0 frame cut from it at its GSD, and the frame's centre."""
    rng = np.random.default_rng(seed)
    noise = (rng.random((800, 800)) * 255).astype(np.uint8)
    img = cv2.normalize(cv2.GaussianBlur(noise, (0, 0), 2.0), None, 0, 255, cv2.NORM_MINMAX)
    ref = ReferenceMap(img, (GSD, 0.0, 0.0, -GSD, 500_000.0, 4_600_000.0), crs="EPSG:32617")
    cam = CameraIntrinsics(fx=120.0, fy=120.0, cx=(W - 1) / 2, cy=(H - 1) / 2, width=W, height=H)
    altitude = GSD * cam.fx  # -> the frame's GSD equals the reference's
    top, left = 250, 220
    image = np.ascontiguousarray(img[top : top + H, left : left + W])
    e, n = ref.pixel_to_map(left + cam.cx, top + cam.cy)
    rec = FrameRecord(0, 0.0, cam, altitude, heading=0.0, position=(float(e), float(n)))
    return ref, Frame(rec, image), (float(e), float(n))


def median_ms(fn: Callable[[], object], reps: int, warmup: int = 2) -> float:
    t0 = time.perf_counter()
    for _ in range(max(1, warmup)):
        fn()
    first = (time.perf_counter() - t0) / max(1, warmup)
    reps = max(3, min(reps, int(SLOW_BUDGET_S / max(first, 1e-9))))
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e3


def interleaved(
    fn: Callable[[], object], ref_fn: Callable[[], object], reps: int
) -> tuple[float, float, float]:
    """Medians of ``fn`` and ``ref_fn`` called alternately, and the median of the ratios of
    adjacent calls (a slow spell of a shared machine then hits both sides of a ratio)."""
    for _ in range(2):
        fn(), ref_fn()
    t0 = time.perf_counter()
    fn()
    reps = max(5, min(reps, int(SLOW_BUDGET_S / max(time.perf_counter() - t0, 1e-9))))
    a, b = [], []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        t1 = time.perf_counter()
        ref_fn()
        t2 = time.perf_counter()
        a.append(t1 - t0)
        b.append(t2 - t1)
    ratios = [x / y for x, y in zip(a, b, strict=True)]
    return statistics.median(a) * 1e3, statistics.median(b) * 1e3, statistics.median(ratios)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=60)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--fpga", action="store_true", help="also time the mlp-fpga simulation")
    args = ap.parse_args(argv)
    cv2.setNumThreads(args.threads)
    regs = registries()
    ref, frame, centre = scene()
    gray = frame.gray
    x0, y0 = 200, 230  # the window holds the frame at offset (20, 20)
    win_gray = ref.gray[y0 : y0 + WINDOW, x0 : x0 + WINDOW]
    win_edges = np.ascontiguousarray((cv2.Canny(win_gray, 50, 150) > 0).astype(np.uint8))
    tmpl_edges = (cv2.Canny(gray, 50, 150) > 0).astype(np.uint8)
    reps = args.reps

    print(f"frame {H}x{W}, search window {WINDOW}x{WINDOW}, OpenCV threads {args.threads}, "
          f"median of {reps} calls")  # fmt: skip
    print(f"\n{'stage':<24}{'ms':>9}")
    for name in regs.filters:
        f = regs.filters.create(name)
        print(f"{'filter ' + name:<24}{median_ms(lambda f=f: f.apply(gray), reps):>9.3f}")
    for name in regs.edges:
        if name in SLOW_EDGES and not args.fpga:
            print(f"{'edges ' + name:<24}{'skipped (--fpga)':>9}")
            continue
        e = regs.edges.create(name)
        ms = median_ms(lambda e=e: e.extract(gray), reps)
        print(f"{'edges ' + name:<24}{ms:>9.3f}")
    for name in regs.matchers:
        m = regs.matchers.create(name)
        ms = median_ms(lambda m=m: m.match(tmpl_edges, win_edges), reps)
        print(f"{'match ' + name:<24}{ms:>9.3f}")
    warp0 = median_ms(lambda: warp_north_up(gray, 0.0, GSD, GSD), reps)
    warp37 = median_ms(lambda: warp_north_up(gray, 37.0, 0.12, GSD), reps)
    print(f"{'warp heading 0, 1:1':<24}{warp0:>9.3f}")
    print(f"{'warp 37 deg, 0.12->0.5':<24}{warp37:>9.3f}")

    def chain() -> object:
        e = cv2.Canny(cv2.GaussianBlur(gray, (5, 5), 1.0), 50, 150)
        return cv2.matchTemplate(win_edges, e, cv2.TM_CCOEFF_NORMED)

    # The chain's edges are 0/255 and the window's 0/1: NCC is scale-free, the cost the same.
    specs = list(dict.fromkeys(PRESETS["paper"] + PRESETS["paper-phase"][:3]))
    print(f"\n{'pipeline':<22}{'ms':>9}{'chain ms':>10}{'ratio':>8}  target")
    prior = centre
    misses = []
    for spec in specs:
        pipe = Pipeline.from_spec(spec, regs)
        m = pipe.locate(frame, ref, prior, window_m=WINDOW * GSD)
        assert m.valid and np.hypot(*(m.position - np.asarray(centre))) < GSD, (spec, m)
        t_pipe, t_chain, ratio = interleaved(
            lambda p=pipe: p.locate(frame, ref, prior, window_m=WINDOW * GSD), chain, reps
        )
        float_mlp = "+mlp+" in spec
        verdict = "(float mlp: as is)" if float_mlp else (
            "ok" if ratio <= TARGET_RATIO else f"MISSES {TARGET_RATIO}x"
        )  # fmt: skip
        if not float_mlp and ratio > TARGET_RATIO:
            misses.append(spec)
        print(f"{spec:<22}{t_pipe:>9.3f}{t_chain:>10.3f}{ratio:>8.2f}  {verdict}")
    print(
        f"\n{len(specs) - len(misses)} of {len(specs)} pipelines within target or float mlp"
        + (f"; over {TARGET_RATIO}x: {', '.join(misses)}" if misses else "")
    )


if __name__ == "__main__":
    main()
