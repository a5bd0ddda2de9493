"""Benchmark: one NExt-PF frame (predict + update + estimate) with 1,000 particles, per q.

Run: ``python bench/bench_fusion.py [--particles 1000] [--frames 400] [--repeat 5]``.

A second table sweeps q on the same simulated measurements (10 % gross outliers of 40 m among
4 m fixes, 10 % missing, biased VO) and prints the mean position error per q over 3 seeds
against VO alone and the fixes alone: the fusion problem without vision, where the heavy tails
of q > 1 are meant to pay.
Measurements come from :func:`mlauvv.datasets.simulate.simulate_sequence` (fixed seed), so
resampling happens as often as in a real flight. The reference operation, timed in the same
run and on the same particle count, is one ``(M, 2) @ (2, 2)`` product plus ``np.exp`` of
``M`` floats (the irreducible numpy work a vectorised step cannot avoid), so the ratio is
comparable across machines. The median over repeats of the per-frame mean is reported. Times
are CPU seconds of this process (``time.process_time``; BLAS on one thread), which a busy shared
machine disturbs less than wall time.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from mlauvv.datasets.simulate import simulate_sequence  # noqa: E402
from mlauvv.framework.core.registry import registries  # noqa: E402

QS = (0.5, 1.0, 2.57)


def time_filter(q: float, particles: int, frames: int, repeat: int) -> dict[str, float]:
    seq = simulate_sequence(n_frames=frames + 1, seed=0)
    out: dict[str, list[float]] = {"step": [], "predict": [], "update": [], "estimate": []}
    resampled = 0
    for r in range(repeat):
        f = registries().fusers.create("nextpf", q=q, n_particles=particles)
        f.initialize(seq[0].truth, np.eye(2) * 25.0, rng=np.random.default_rng(r))
        f.update(seq[0].fix)
        tp = tu = te = 0.0
        resampled = 0
        for s in seq[1:]:
            t0 = time.process_time()
            f.predict(s.displacement)
            t1 = time.process_time()
            f.update(s.fix)
            t2 = time.process_time()
            f.estimate()
            t3 = time.process_time()
            tp, tu, te = tp + t1 - t0, tu + t2 - t1, te + t3 - t2
            resampled += bool(f.last_resampled_)
        for k, v in (("predict", tp), ("update", tu), ("estimate", te), ("step", tp + tu + te)):
            out[k].append(1e6 * v / frames)
    res = {k: float(np.median(v)) for k, v in out.items()}
    res["resampled"] = resampled / frames
    return res


def time_reference(particles: int, frames: int, repeat: int) -> float:
    rng = np.random.default_rng(0)
    x = rng.standard_normal((particles, 2))
    a = np.array([[1.0, 0.2], [0.0, 0.9]])
    per = []
    for _ in range(repeat):
        t0 = time.process_time()
        for _ in range(frames):
            y = x @ a.T
            np.exp(-0.5 * y[:, 0])
        per.append(1e6 * (time.process_time() - t0) / frames)
    return float(np.median(per))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=1000)
    ap.add_argument("--frames", type=int, default=400)
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args()
    print(f"NExt-PF, {a.particles} particles, {a.frames} frames x {a.repeat} repeats")
    print("reference: (M,2)@(2,2) + exp of M floats, timed right before each row")
    head = f"{'q':>5} {'step us':>8} {'predict':>8} {'update':>8} {'estimate':>9} "
    print(head + f"{'resampled':>10} {'ref us':>7} {'step/ref':>9}")
    for q in QS:
        ref = time_reference(a.particles, a.frames, a.repeat)
        r = time_filter(q, a.particles, a.frames, a.repeat)
        print(
            f"{q:>5.2f} {r['step']:>8.1f} {r['predict']:>8.1f} {r['update']:>8.1f} "
            f"{r['estimate']:>9.1f} {r['resampled']:>10.0%} {ref:>7.1f} {r['step'] / ref:>9.1f}"
        )

    accuracy_sweep(a.particles)


def accuracy_sweep(particles: int, seeds: tuple[int, ...] = (0, 1, 2), frames: int = 300) -> None:
    from mlauvv.framework.core.metrics import ErrorStats

    qs = (0.5, 1.0, 1.5, 2.0, 2.57, 2.9)
    rows: dict[str, list[float]] = {f"q={q:g}": [] for q in qs}
    rows["VO alone"], rows["fixes alone"] = [], []
    for seed in seeds:
        seq = simulate_sequence(n_frames=frames, seed=seed)
        truth = np.array([s.truth for s in seq])
        fixes = np.array([s.fix.position for s in seq])  # NaN where missing
        vo = np.cumsum([np.zeros(2)] + [s.displacement.position for s in seq[1:]], axis=0)
        rows["VO alone"].append(ErrorStats.of(vo + truth[0], truth).mean)
        rows["fixes alone"].append(ErrorStats.of(fixes, truth).mean)
        for q in qs:
            f = registries().fusers.create("nextpf", q=q, n_particles=particles)
            f.initialize(truth[0], np.eye(2) * 25.0, rng=np.random.default_rng(seed))
            est = np.array([f.step(s.displacement, s.fix).mean for s in seq])
            rows[f"q={q:g}"].append(ErrorStats.of(est, truth).mean)
    print(f"\naccuracy on simulated measurements ({frames} frames, seeds {list(seeds)}):")
    print(f"{'':12} {'mean error (m)':>15}   per seed")
    for k, v in rows.items():
        print(f"{k:12} {np.mean(v):>15.2f}   {' '.join(f'{x:.2f}' for x in v)}")


if __name__ == "__main__":
    main()
