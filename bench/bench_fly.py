"""Navigation speed and memory: `fly` frames per second, per stage, and RSS over a long flight.

    python bench/bench_fly.py                   # speed on 300 synthetic frames (about a minute)
    python bench/bench_fly.py --memory 10000    # RSS every 1,000 frames of a 10,000-frame flight
    python bench/bench_fly.py --heading-prior-std 30   # heading priors off by 30 deg std: the
                                                       # fixes search headings while unsure

Speed runs on one core (OpenCV threads = 1) over frames rendered beforehand, so that the
synthetic renderer is not counted. Machines here are shared and noisy: the figure to compare is
the ratio to ``cv2.matchTemplate`` of a 72x90 template in a 400x400 window timed in the same run.
``cpu fr/s`` and ``/ref`` use this thread's CPU time (``time.thread_time``; OpenCV runs on one
thread here), which a loaded machine inflates less than the wall clock; ``/ref`` is the loop's CPU
ms per frame over the reference op's, timed (CPU) just before and after each loop. Column
``searched`` counts the frames whose fix searched headings (``locate``'s own search:
``search_evals`` > 1; the navigator's position-consistent one: ``heading_measured``).
"""

from __future__ import annotations

import argparse
import os
import time

import cv2
import numpy as np

from mlauvv.datasets.synthetic import render_flight
from mlauvv.framework.navigation.fly import FlightLog, FlyConfig, make_navigator
from mlauvv.framework.navigation.navigator import FixedChooser, Navigator


def rss_mb() -> float:
    """Current resident set size (MB) from /proc, or the peak where /proc is absent."""
    try:
        with open("/proc/self/statm") as fh:
            pages = int(fh.read().split()[1])
        return pages * os.sysconf("SC_PAGE_SIZE") / 2**20
    except OSError:
        import resource

        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def reference_op_ms(repeats: int = 200, clock=time.perf_counter) -> float:
    rng = np.random.default_rng(0)
    win = (rng.random((400, 400)) * 255).astype(np.uint8)
    tpl = win[150:222, 150:240].copy()
    cv2.matchTemplate(win, tpl, cv2.TM_CCOEFF_NORMED)
    t0 = clock()
    for _ in range(repeats):
        cv2.matchTemplate(win, tpl, cv2.TM_CCOEFF_NORMED)
    return (clock() - t0) / repeats * 1e3


def make_nav(pipeline: str, vo: str, particles: int) -> Navigator:
    return make_navigator(FixedChooser(pipeline), FlyConfig(vo=vo, particles=particles))


def speed(args) -> None:
    extra = (
        {} if args.heading_prior_std is None else {"heading_prior_std_deg": args.heading_prior_std}
    )
    flight = render_flight(seed=args.seed, preset="default", n_frames=args.frames, **extra)
    ref = flight.reference
    frames = list(flight)  # rendered now, so the loop below times navigation only
    h, w = frames[0].image.shape[:2]
    ref_ms = reference_op_ms()
    print(f"{len(frames)} frames {w}x{h}, reference {ref.image.shape[1]}x{ref.image.shape[0]}")
    print(f"reference op cv2.matchTemplate 72x90 in 400x400: {ref_ms:.3f} ms (wall)")
    hdr = (
        f"{'vo':<5} {'pipeline':<22} {'frames/s':>9} {'cpu fr/s':>9} {'cpu ms':>7} {'/ref':>6} "
        f"{'searched':>8}  stages (wall ms/frame)"
    )
    print(hdr)
    for vo in args.vo.split(","):
        for pipeline in args.pipelines.split(","):
            nav = make_nav(pipeline, vo, args.particles)
            log = FlightLog()
            searched = 0
            ref_cpu = reference_op_ms(50, time.thread_time)
            c0, t0 = time.thread_time(), time.perf_counter()
            for step in nav.run(frames, reference=ref, rng=np.random.default_rng(0)):
                if log.start is None:
                    log.start = nav.start_
                log.add(step)
                ex = step.fix.extras
                searched += int(ex.get("search_evals", 1) > 1 or bool(ex.get("heading_measured")))
            wall, cpu = time.perf_counter() - t0, time.thread_time() - c0
            ref_cpu = (ref_cpu + reference_op_ms(50, time.thread_time)) / 2
            cpu_ms = cpu / len(frames) * 1e3
            stages = " ".join(f"{k}={v / len(frames):.2f}" for k, v in sorted(log.stage_ms.items()))
            fps = len(frames) / wall
            print(
                f"{vo:<5} {pipeline:<22} {fps:9.1f} {1e3 / cpu_ms:9.1f} {cpu_ms:7.2f} "
                f"{cpu_ms / ref_cpu:6.2f} {searched:8d}  {stages}"
            )


def memory(args) -> None:
    # 0.15 s between frames (20 Hz) so that 10,000 frames fit on the lawnmower path.
    flight = render_flight(
        seed=args.seed, preset="lawnmower", n_frames=args.memory, frame_interval=0.15
    )
    nav = make_nav(args.pipelines.split(",")[0], args.vo.split(",")[0], args.particles)
    log = FlightLog()
    print(f"{args.memory} frames streamed from the synthetic renderer (lawnmower preset)")
    print(f"{'frame':>7} {'RSS (MB)':>9} {'s':>7}")
    base = rss_mb()
    print(f"{'start':>7} {base:9.1f} {0.0:7.1f}")
    t0 = time.perf_counter()
    every = max(1, args.memory // 10)
    for i, step in enumerate(nav.run(flight, rng=np.random.default_rng(0)), start=1):
        if log.start is None:
            log.start = nav.start_
        log.add(step)
        if i % every == 0:
            print(f"{i:7d} {rss_mb():9.1f} {time.perf_counter() - t0:7.1f}", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--particles", type=int, default=1000)
    ap.add_argument("--pipelines", default="none+canny+ncc,average+mlp-lut+ncc")
    ap.add_argument("--vo", default="orb,klt")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument(
        "--heading-prior-std", type=float, default=None, help="heading prior noise (deg std)"
    )
    ap.add_argument("--memory", type=int, default=0, help="frames of the memory run (0: skip)")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    if args.memory:
        memory(args)
    else:
        speed(args)


if __name__ == "__main__":
    main()
