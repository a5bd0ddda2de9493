"""Selection accuracy on synthetic flights: performance tables + feature tables, then Tables 2/3.

Run: ``python bench/bench_selection.py [--seeds 1 2] [--frames 280] [--stride 5] [--out DIR]``.

``--lofo`` (with two or more ``--seeds``): leave-one-flight-out over the flights -- each flight
is judged by selectors trained on the other flights only (never frames of one flight on both
sides), through the same fold evaluation as ASlib scenarios, for ``--features`` (default
``stats8+lock``) and each ``--criteria``; prints accumulated error and cost of every selector
against the best fixed pipeline in hindsight, and the features + selection time per frame.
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
from mlauvv.selectors.targets import Criteria, SelectionData


def make_tables(
    seed: int, frames: int, stride: int, out: Path, spec: str = "stats8"
) -> tuple[Path, Path]:
    fl = render_flight(seed=seed)
    positions = list(range(0, len(fl.records), stride))[:frames]
    t0 = time.perf_counter()
    tp = out / f"t{seed}.csv"
    if tp.is_file():  # the performance table does not depend on the features: reuse it
        table = None
    else:
        table = evaluate_flight(fl, "paper", frames=positions, n_workers=1, seed=seed)
    t1 = time.perf_counter()
    feats = compute_feature_table(fl, spec=spec, frames=[fl.records[i].index for i in positions])
    t2 = time.perf_counter()
    if table is not None:
        tp = table.save_csv(tp)
    fp = write_feature_table(feats, out / f"t{seed}.{spec}.features.csv")
    print(
        f"seed {seed}: {len(positions)} frames, evaluate {t1 - t0:.0f} s, features {t2 - t1:.1f} s"
    )
    return tp, fp


def _load(tp: Path, fp: Path, criteria: Criteria | None = None) -> SelectionData:
    import pandas as pd

    df = pd.read_csv(fp, keep_default_na=False, dtype={"frame_name": str, "label": str})
    return SelectionData.from_table(tp, criteria or Criteria()).with_features(df)


LOFO_SELECTORS = ["pairwise-rf", "regression-rf", "knn", "auto", "mlp"]


def lofo(paths, seeds, criteria_list: list[str], spec: str) -> None:
    """Leave-one-flight-out (see the module docstring)."""
    from mlauvv.selectors.foldeval import evaluate_scenario
    from mlauvv.selectors.scenario import flights_scenario

    for crit in criteria_list:
        datas = [_load(tp, fp, Criteria.parse(crit)) for tp, fp in paths]
        scen = flights_scenario(datas, [f"seed{s}" for s in seeds])
        rep = evaluate_scenario(scen, [*LOFO_SELECTORS, "single-best", "oracle"])
        err = rep.fixed_extras["error_m"]
        best_e = min(err, key=err.get)
        best_c = min(rep.fixed, key=rep.fixed.get)
        print(f"\n== leave-one-flight-out, seeds {seeds}, {len(scen)} frames, features {spec}, "
              f"criteria {crit}")  # fmt: skip
        print(f"  best fixed by error {best_e}: {err[best_e]:.1f} m; by cost {best_c}: "
              f"{rep.fixed[best_c]:.3f} per frame; VBS cost {rep.vbs_cost:.3f}")  # fmt: skip
        for sc in rep.scores:
            e = sc.extras["error_m"]
            print(
                f"  {sc.selector:<14} acc. error {e:9.1f} m ({e / err[best_e]:.3f} x best fixed)"
                f"  cost/frame {sc.cost:8.3f} ({sc.cost / rep.fixed[best_c]:.3f} x best fixed)"
                f"  gap {sc.closed_gap:6.3f}  {sc.seconds:5.1f} s"
            )


def per_frame_time(paths, spec: str, seed: int) -> None:
    """Features + a fitted pairwise-rf's choice for one frame, against a 5x5 Gaussian blur."""
    import cv2
    import numpy as np

    from mlauvv.plugins.features import make_features
    from mlauvv.selectors.costsensitive import PairwiseRFSelector

    d = _load(*paths[0])
    sel = PairwiseRFSelector(tune=False).fit(
        d.X, np.asarray(d.pipelines)[d.cost.argmin(1)], costs=d.cost, candidates=d.pipelines
    )
    fl = render_flight(seed=seed)
    imgs = [fl[i].gray for i in range(0, min(len(fl.records), 400), 20)]
    fs = make_features(spec)

    def run():
        for im in imgs:
            sel.predict(fs.extract(im)[None, :])

    def ref():
        for im in imgs:
            cv2.GaussianBlur(im, (5, 5), 1.0)

    for f in (run, ref):
        f()
    t = min(_timed(run) for _ in range(3)) / len(imgs)
    r = min(_timed(ref) for _ in range(3)) / len(imgs)
    print(f"\nfeatures {spec} + pairwise-rf choice at {imgs[0].shape[1]}x{imgs[0].shape[0]}: "
          f"{1e3 * t:.2f} ms a frame = {t / r:.0f} x a 5x5 Gaussian blur ({1e3 * r:.3f} ms)")  # fmt: skip


def _timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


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
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--frames", type=int, default=280)
    ap.add_argument("--stride", type=int, default=5)
    ap.add_argument("--out", type=Path, default=Path("selection-bench"))
    ap.add_argument("--reuse", action="store_true", help="Use tables already in --out.")
    ap.add_argument("--lofo", action="store_true", help="Leave-one-flight-out over --seeds.")
    ap.add_argument("--features", default=None, help="Feature spec (stats8; --lofo: stats8+lock).")
    ap.add_argument(
        "--criteria", nargs="+", default=["error=1", "error=1,time_ms=0.5"],
        help="--lofo: criteria to judge under (each a separate run).",
    )  # fmt: skip
    args = ap.parse_args()
    if args.lofo and len(args.seeds) < 2:
        ap.error("--lofo needs at least two --seeds")
    spec = args.features or ("stats8+lock" if args.lofo else "stats8")
    args.out.mkdir(parents=True, exist_ok=True)
    paths = []
    for s in args.seeds:
        tp, fp = args.out / f"t{s}.csv", args.out / f"t{s}.{spec}.features.csv"
        if not (args.reuse and tp.is_file() and fp.is_file()):
            tp, fp = make_tables(s, args.frames, args.stride, args.out, spec)
        paths.append((tp, fp))
    if args.lofo:
        lofo(paths, args.seeds, args.criteria, spec)
        per_frame_time(paths, spec, args.seeds[0])
        return
    if len(paths) != 2:
        ap.error("without --lofo give exactly two --seeds (train, validate)")
    train, val = (_load(*p) for p in paths)
    for target in ("class", "frame"):
        report(run_protocol(train, val_data=val, target=target), f"train seed {args.seeds[0]}, "
               f"validate seed {args.seeds[1]}")  # fmt: skip
    for d, s in ((train, args.seeds[0]), (val, args.seeds[1])):
        report(run_protocol(d, target="class"), f"seed {s}, 30 % held out (paper protocol)")


if __name__ == "__main__":
    main()
