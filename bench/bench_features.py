"""Benchmark: the 8 statistics (``stats8``) per 288x360 frame, as a ratio to ``cv2.Canny``.

Run: ``python bench/bench_features.py [--repeat N]``. Also times the per-frame selection budget
of issue #12 (features + selection <= 2 ms at 288x360): ``stats8+lock`` image features, the
context pre-match (:mod:`mlauvv.framework.evaluation.prematch`, on a synthetic flight frame and
its reference) and a fitted ``regression-rf`` or ``lock-rf`` choice for one frame. Frames are a
synthetic textured image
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
    selection_budget(frame, ref, args.repeat)
    s8 = float(np.median(per_op["stats8"]))
    print(
        f"stats8 target: well under 2 ms per frame -> {'met' if s8 < 1.0 else 'NOT met'} ({s8:.3f} ms)"
    )


def selection_budget(frame: np.ndarray, canny_ms: float, repeat: int) -> None:
    """stats8+lock, the context pre-match and a regression-rf or lock-rf choice, per frame."""
    from mlauvv.datasets.synthetic import render_flight
    from mlauvv.framework.evaluation.prematch import PrematchFeatures
    from mlauvv.selectors.costsensitive import RegressionRFSelector
    from mlauvv.selectors.lockcost import LockCostSelector

    fl = render_flight(seed=1)
    fr = fl[0]
    img = make_features("stats8+lock")
    ctx = PrematchFeatures()
    prior = np.asarray(fr.position, dtype=float) + 10.0
    x_img = img.extract(frame)
    x_ctx = ctx.extract_frame(fr, fl.reference, prior)
    # A forest fitted on costs that depend on the features non-linearly (4 candidates, 600
    # frames): tree depth like a real table's, without needing one here.
    rng = np.random.default_rng(0)
    d = x_img.size + x_ctx.size
    X = rng.normal(size=(600, d))
    costs = np.stack(
        [X[:, 0] ** 2, np.abs(X[:, 1] - X[:, 2]), 1 + 0.3 * X[:, 3], X[:, 4] * X[:, 5]], 1
    )
    names = ["a", "b", "c", "d"]
    sel = RegressionRFSelector(tune=False).fit(
        X, np.asarray(names)[costs.argmin(1)], costs=costs, candidates=names
    )
    lock = LockCostSelector(tune=False, min_samples_leaf=4).fit(
        X, np.asarray(names)[costs.argmin(1)], costs=costs, candidates=names
    )
    x = np.concatenate([x_img, x_ctx])[None, :]
    parts = {
        "stats8+lock": lambda _f: img.extract(frame),
        "prematch (context)": lambda _f: ctx.extract_frame(fr, fl.reference, prior),
        "regression-rf choice": lambda _f: sel.predict(x),
        "lock-rf choice": lambda _f: lock.predict(x),
    }
    ms = {k: _median_ms(fn, frame, max(1, repeat // 3)) for k, fn in parts.items()}
    # One selector runs per frame: the features and the slower of the two choices.
    total = ms["stats8+lock"] + ms["prematch (context)"]
    total += max(ms["regression-rf choice"], ms["lock-rf choice"])
    for k, v in ms.items():
        print(f"{k:<24} {v:9.3f} {v / canny_ms:8.2f}")
    print(f"features + selection: {total:.3f} ms a frame = {total / canny_ms:.1f} x Canny "
          f"-> {'met' if total <= 2.0 else 'NOT met'} (<= 2 ms)")  # fmt: skip


if __name__ == "__main__":
    main()
