"""MPCA against random search at equal numbers of evaluations, on the edge-MLP functional.

Run ``python bench/bench_mpca.py [--seeds 8] [--first-seed 0] [--budget 40] [--max-epochs 40]
[--early-stop] [--scatter-on particle|candidate]``. For each seed both searches get the same
budget of objective evaluations (one training run each); the table gives the mean and median
best ``J`` and how often MPCA ended lower. Defaults keep it to a few seconds; the comparisons
in docs/hardware.md use ``--seeds 24 --first-seed 100 --budget 60`` with the options shown there.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from mlauvv.backends.mpca import EdgeMLPFunctional, mpca, random_search


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--budget", type=int, default=40)
    ap.add_argument("--max-epochs", type=int, default=40)
    ap.add_argument("--early-stop", action="store_true", help="the CLI's default functional")
    ap.add_argument("--scatter-on", default="particle", choices=("particle", "candidate"))
    args = ap.parse_args()
    fun = EdgeMLPFunctional(
        max_epochs=args.max_epochs,
        early_stop=args.early_stop,
        c_epochs=1.0 if args.early_stop else 0.0,
    )
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    t0 = time.perf_counter()
    m = np.array(
        [
            mpca(
                fun, 4, rng=np.random.default_rng(s), budget=args.budget, scatter_on=args.scatter_on
            ).f
            for s in seeds
        ]
    )
    t_m = time.perf_counter() - t0
    t0 = time.perf_counter()
    r = np.array(
        [random_search(fun, 4, rng=np.random.default_rng(s), budget=args.budget).f for s in seeds]
    )
    t_r = time.perf_counter() - t0
    print(
        f"functional: max_epochs={args.max_epochs} early_stop={args.early_stop}; "
        f"{args.budget} evaluations x {args.seeds} seeds from {args.first_seed}; "
        f"MPCA scatter_on={args.scatter_on}"
    )
    print(f"{'search':8s} {'mean J':>9s} {'median J':>9s} {'s total':>8s}")
    print(f"{'MPCA':8s} {m.mean():9.5f} {np.median(m):9.5f} {t_m:8.1f}")
    print(f"{'random':8s} {r.mean():9.5f} {np.median(r):9.5f} {t_r:8.1f}")
    print(
        f"MPCA lower on {(m < r).sum()} of {args.seeds} seeds; mean ratio MPCA/random = {m.mean() / r.mean():.3f}"
    )


if __name__ == "__main__":
    main()
