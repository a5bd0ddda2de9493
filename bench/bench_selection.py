"""Selection accuracy on synthetic flights: performance tables + feature tables, then Tables 2/3.

Run: ``python bench/bench_selection.py [--seeds 1 2] [--frames 280] [--stride 5] [--out DIR]``.
For each seed the flight is rendered once and the same ``Flight`` object gives both the
performance table (``evaluate_flight``, every paper pipeline, in this process) and the features
of the same frames, so the two can never come from different versions of the synthetic world.
Writes ``DIR/t<seed>.csv`` and ``DIR/t<seed>.features.csv`` (the layout ``mlauvv train`` and
``mlauvv select-eval`` read), then prints the cross-flight protocol (train on the first seed,
validate on the second) for class and frame targets. Takes a few minutes per 280 frames.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from mlauvv.datasets.synthetic import render_flight
from mlauvv.framework.evaluation.evaluate import evaluate_flight
from mlauvv.selectors.evaluation import run_protocol
from mlauvv.selectors.featuretable import compute_feature_table, write_feature_table
from mlauvv.selectors.targets import SelectionData


def make_tables(seed: int, frames: int, stride: int, out: Path) -> tuple[Path, Path]:
    fl = render_flight(seed=seed)
    positions = list(range(0, len(fl.records), stride))[:frames]
    t0 = time.perf_counter()
    table = evaluate_flight(fl, "paper", frames=positions, n_workers=1, seed=seed)
    t1 = time.perf_counter()
    feats = compute_feature_table(fl, frames=[fl.records[i].index for i in positions])
    t2 = time.perf_counter()
    tp = table.save_csv(out / f"t{seed}.csv")
    fp = write_feature_table(feats, out / f"t{seed}.features.csv")
    print(
        f"seed {seed}: {len(positions)} frames, evaluate {t1 - t0:.0f} s, features {t2 - t1:.1f} s"
    )
    return tp, fp


def _load(tp: Path, fp: Path) -> SelectionData:
    import pandas as pd

    return SelectionData.from_table(tp).with_features(pd.read_csv(fp))


def report(rep, title: str) -> None:
    print(f"\n== {title}: {rep.n_val} validation frames, {rep.target} targets")
    print("Table 2 (hit ratio):")
    for name, row in rep.table2().items():
        print(f"  {name:<12} " + "  ".join(f"{100 * row[s]:5.1f} %" for s in rep.splits))
    top = max(rep.splits)
    print(f"Table 3 (accumulated error, m; selectors trained on {100 * top:g} %):")
    for p, e in sorted(rep.fixed_error.items(), key=lambda kv: kv[1]):
        print(f"  {p:<22} {e:9.1f}")
    for r in rep.at_split(top):
        print(f"  adaptive {r.selector:<13} {r.accumulated_error:9.1f}  gap {r.closed_gap:6.3f}")
    print(f"  SBS {rep.sbs} {rep.sbs_error:.1f} m, VBS {rep.vbs_error:.1f} m")
    for r in rep.at_split(top):
        if r.selector in ("mlp", "bayes-net"):
            ratio = r.accumulated_error / rep.sbs_error
            print(
                f"  {r.selector}: AS/SBS = {ratio:.3f} ({'meets' if ratio <= 0.85 else 'misses'} <= 0.85)"
            )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs=2, default=[1, 2])
    ap.add_argument("--frames", type=int, default=280)
    ap.add_argument("--stride", type=int, default=5)
    ap.add_argument("--out", type=Path, default=Path("selection-bench"))
    ap.add_argument("--reuse", action="store_true", help="Use tables already in --out.")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    paths = []
    for s in args.seeds:
        tp, fp = args.out / f"t{s}.csv", args.out / f"t{s}.features.csv"
        if not (args.reuse and tp.is_file() and fp.is_file()):
            tp, fp = make_tables(s, args.frames, args.stride, args.out)
        paths.append((tp, fp))
    train, val = (_load(*p) for p in paths)
    for target in ("class", "frame"):
        report(run_protocol(train, val_data=val, target=target), f"train seed {args.seeds[0]}, "
               f"validate seed {args.seeds[1]}")  # fmt: skip
    for d, s in ((train, args.seeds[0]), (val, args.seeds[1])):
        report(run_protocol(d, target="class"), f"seed {s}, 30 % held out (paper protocol)")


if __name__ == "__main__":
    main()
