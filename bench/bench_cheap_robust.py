"""Selection over cheap and robust pipelines, leave-one-flight-out, with pre-match context features.

Run: ``python bench/bench_cheap_robust.py --seeds 1 2 3 4 5 6 [--frames 120] [--stride 5]
[--out DIR] [--candidates none+canny+ncc gauss+canny+ncc gauss+none+gradorient none+none+sift]``.

For each seed the synthetic flight is rendered once; the performance table of ``--candidates``
(pipelines already in ``DIR/t<seed>.csv`` are reused, the rest evaluated and appended), the image
features (``stats8+lock``) and the context features (:mod:`mlauvv.framework.evaluation.prematch`,
at the same prior the evaluation used) come from the same ``Flight``. Then leave-one-flight-out:
each flight is judged by selectors trained on the other flights only, for ``--criteria`` (error
only, and with time weights), feature sets with and without the context columns; prints
accumulated error against the single best (chosen on the training flights) and the combined
cost against every fixed candidate.
"""

from __future__ import annotations

import argparse
import os
from functools import partial
from pathlib import Path

import numpy as np
import pandas as pd

from mlauvv.datasets.synthetic import render_flight
from mlauvv.framework.evaluation.evaluate import DEFAULT_PRIOR_OFFSET_M, evaluate_flight, prior_for
from mlauvv.framework.evaluation.localize import DEFAULT_WINDOW_M
from mlauvv.framework.evaluation.performance import COLUMNS, PerformanceTable
from mlauvv.framework.evaluation.prematch import PrematchFeatures
from mlauvv.selectors.featuretable import compute_feature_table
from mlauvv.selectors.targets import Criteria, SelectionData

CANDIDATES = ["none+canny+ncc", "gauss+canny+ncc", "gauss+none+gradorient", "none+none+sift"]
SELECTORS = ["pairwise-rf", "regression-rf", "knn", "auto"]


def _frame(table: PerformanceTable) -> pd.DataFrame:
    return pd.DataFrame({c: table[c] for c in COLUMNS})


def synthetic(seed: int, frames: int, stride: int):
    """``(flight, frame indices, window_m)`` of a synthetic seed."""
    fl = render_flight(seed=seed)
    wanted = [fl.records[i].index for i in range(0, len(fl.records), stride)][:frames]
    return fl, wanted, DEFAULT_WINDOW_M


def naip(name: str, frames: int):
    """``naip-<frames year>-<reference year>-a<altitude>-s<seed>`` -> flight over the NAIP pair."""
    from bench_crossdate import NAIP, footprint_window_m
    from mlauvv.datasets.overmap import render_overmap

    _, fy, ry, alt, seed = name.split("-")
    d = Path(os.environ.get("MLAUVV_DATA", "../shared/data")) / "naip"
    fl = render_overmap(d / NAIP[fy], d / NAIP[ry], seed=int(seed[1:]), altitude=float(alt[1:]),
                        n_frames=frames)  # fmt: skip
    return fl, [r.index for r in fl.records], footprint_window_m(fl)


def tables(name: str, make, seed: int, out: Path, cands: list[str]) -> tuple[Path, Path]:
    """``(performance csv, features csv)`` of one flight, evaluating only what is missing."""
    tp, fp = out / f"{name}.csv", out / f"{name}.ctx.features.csv"
    have = _frame(PerformanceTable.load_csv(tp)) if tp.is_file() else None
    missing = [c for c in cands if have is None or c not in set(have["pipeline"])]
    if not missing and fp.is_file():
        return tp, fp
    fl, wanted, window = make()
    if have is not None:
        wanted = sorted({int(f) for f in have["frame"]})
    pos = {int(r.index): i for i, r in enumerate(fl.records)}
    if missing:
        new = evaluate_flight(fl, missing, frames=[pos[f] for f in wanted], n_workers=1,
                              seed=seed, window_m=window)  # fmt: skip
        df = _frame(new) if have is None else pd.concat([have, _frame(new)], ignore_index=True)
        PerformanceTable.from_rows(df.to_dict("records")).sorted().save_csv(tp)
        print(f"{name}: evaluated {missing} on {len(wanted)} frames, window {window:.0f} m")
    if not fp.is_file():
        img = compute_feature_table(fl, spec="stats8+lock", frames=wanted)
        ctx = PrematchFeatures()
        rows = []
        for f in wanted:
            frame = fl[pos[f]]
            prior = prior_for(frame.record, seed, DEFAULT_PRIOR_OFFSET_M)
            rows.append(ctx.extract_frame(frame, fl.reference, prior, window_m=window))
        for j, nm in enumerate(ctx.feature_names):
            img[nm] = np.asarray(rows)[:, j]
        img.to_csv(fp, index=False)
    return tp, fp


def load(tp: Path, fp: Path, crit: str, cands: list[str], context: bool) -> SelectionData:
    perf = _frame(PerformanceTable.load_csv(tp))
    perf = perf[perf["pipeline"].isin(cands)]
    feats = pd.read_csv(fp, keep_default_na=False, dtype={"frame_name": str, "label": str})
    if not context:
        feats = feats[[c for c in feats.columns if not c.startswith("ctx_")]]
    return SelectionData.from_table(perf, Criteria.parse(crit)).with_features(feats)


def lofo(paths, names, crit: str, cands: list[str], context: bool) -> None:
    from mlauvv.selectors.foldeval import evaluate_scenario
    from mlauvv.selectors.scenario import flights_scenario

    datas = [load(tp, fp, crit, cands, context) for tp, fp in paths]
    scen = flights_scenario(datas, names)
    rep = evaluate_scenario(scen, [*SELECTORS, "single-best", "oracle"])
    err, cost = rep.fixed_extras["error_m"], rep.fixed
    sbs = next(s for s in rep.scores if s.selector == "single-best")
    feats = "stats8+lock+ctx" if context else "stats8+lock"
    print(f"\n== LOFO {len(names)} flights, {len(scen)} frames, features {feats}, criteria {crit}")
    print("  fixed: " + "  ".join(f"{p} err {err[p]:.0f} m cost {cost[p]:.2f}" for p in cost))
    print(f"  single-best (chosen per fold on training flights): err {sbs.extras['error_m']:.0f} m"
          f" cost {sbs.cost:.2f}; VBS cost {rep.vbs_cost:.2f}")  # fmt: skip
    best_fixed = min(cost.values())
    for sc in rep.scores:
        e = sc.extras["error_m"]
        print(f"  {sc.selector:<14} err {e:8.0f} m ({e / sbs.extras['error_m']:.3f} x SBS)"
              f"  cost {sc.cost:8.3f} ({sc.cost / best_fixed:.3f} x best fixed,"
              f" {'<' if sc.cost < best_fixed else '>='} all fixed)  gap {sc.closed_gap:6.3f}")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="*", default=[1, 2, 3, 4, 5, 6])
    ap.add_argument("--frames", type=int, default=120)
    ap.add_argument("--stride", type=int, default=5)
    ap.add_argument("--out", type=Path, default=Path("selection-bench"))
    ap.add_argument("--naip", nargs="*", default=[], help="naip-2010-2020-a600-s1 ...")
    ap.add_argument("--naip-frames", type=int, default=40)
    ap.add_argument("--candidates", nargs="+", default=CANDIDATES)
    ap.add_argument("--criteria", nargs="+", default=["error=1", "error=1,time_ms=1"])
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    flights = {f"t{s}": (s, partial(synthetic, s, args.frames, args.stride)) for s in args.seeds}
    for nm in args.naip:
        flights[nm] = (int(nm.rsplit("-s", 1)[1]), partial(naip, nm, args.naip_frames))
    paths = [tables(nm, mk, sd, args.out, args.candidates) for nm, (sd, mk) in flights.items()]
    for crit in args.criteria:
        for context in (False, True):
            lofo(paths, list(flights), crit, args.candidates, context)


if __name__ == "__main__":
    main()
