"""Per-frame selection on flights it has not seen: leave-one-flight-out, inner CV by flight.

Run: ``python bench/bench_cheap_robust.py --set dev|held [--out DIR] [--frames 120]
[--naip-frames 40] [--candidates ...] [--criteria error=1 error=1,time_ms=1 ...]``.

Flights (``--set``): ``dev`` = synthetic seeds 1-6 and flights rendered over the NAIP pair
(both year directions, 600 and 1000 m) with seeds 3-4, for choices; ``held`` = synthetic
seeds 30-35 and NAIP seeds 30-33, for the final figures only. Each flight's performance table
of ``--candidates`` (pipelines already in ``DIR/<flight>.csv`` are reused), its image features
(``stats8+lock``) and its context features (:mod:`mlauvv.framework.evaluation.prematch`, at
the prior the evaluation used) come from one ``Flight``. Then each flight is judged by
selectors trained on the other flights only; ``lock-rf`` and ``regression-rf`` choose their
hyperparameters by inner cross-validation over the training flights
(:func:`mlauvv.selectors.multiflight.choices_by_flight`). Printed per criteria and feature set:
accumulated error (an invalid fix charged the table's worst error) against the single best
(chosen per fold on the training flights) and against the best fixed pipeline in hindsight,
and the mean criteria cost against every fixed pipeline.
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

# Chosen on the dev flights (docs/selection-flights.md): two blur variants of the robust
# matcher, whose failures differ, and two cheaper chains right where the robust one slips.
CANDIDATES = [
    "average+none+gradorient",
    "gauss+none+gradorient",
    "none+none+phase",
    "none+sobel+ncc",
]
SELECTORS = ["lock-rf", "regression-rf", "pairwise-rf", "single-best", "oracle"]
GRIDS = {
    "lock-rf": [{"lock_cost": c, "tune": False} for c in (None, 15.0, 30.0)],
    "regression-rf": [{"target": t, "tune": False} for t in ("log", "raw")],
}
SETS = {
    "dev": ([1, 2, 3, 4, 5, 6], [3, 4]),
    "held": ([30, 31, 32, 33, 34, 35], [30, 31, 32, 33]),  # seen: no longer held out
    "held2": ([70, 71, 72, 73, 74, 75], [70, 71, 72, 73]),
}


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


def flight_names(which: str) -> list[str]:
    synth, naip_seeds = SETS[which]
    names = [f"t{s}" for s in synth]
    for s in naip_seeds:
        for alt in (600, 1000):
            names += [f"naip-2010-2020-a{alt}-s{s}", f"naip-2020-2010-a{alt}-s{s}"]
    return names


def tables(
    name: str, make, seed: int, out: Path, cands: list[str], drop: frozenset[str] = frozenset(),
    prior_offset_m: float = DEFAULT_PRIOR_OFFSET_M,
) -> tuple[Path, Path]:  # fmt: skip
    """``(performance csv, features csv)`` of one flight, evaluating only what is missing
    (context columns in ``drop`` are not needed, so their absence does not make it stale)."""
    tp, fp = out / f"{name}.csv", out / f"{name}.ctx.features.csv"
    have = _frame(PerformanceTable.load_csv(tp)) if tp.is_file() else None
    if have is not None:  # rows from before CPU time was recorded are evaluated again
        timed = have.groupby("pipeline")["cpu_ms"].apply(lambda v: bool(v.notna().all()))
        have = have[have["pipeline"].map(timed)]
    missing = [c for c in cands if have is None or c not in set(have["pipeline"])]
    ctx = PrematchFeatures()
    need = set(ctx.feature_names) - drop
    stale = fp.is_file() and not need <= set(pd.read_csv(fp, nrows=0).columns)
    if not missing and fp.is_file() and not stale:
        return tp, fp
    fl, wanted, window = make()
    if have is not None and not have.empty:
        wanted = sorted({int(f) for f in have["frame"]})
    pos = {int(r.index): i for i, r in enumerate(fl.records)}
    if missing:
        new = evaluate_flight(fl, missing, frames=[pos[f] for f in wanted], n_workers=1,
                              prior_offset_m=prior_offset_m,
                              seed=seed, window_m=window)  # fmt: skip
        df = _frame(new) if have is None or have.empty else pd.concat([have, _frame(new)])
        PerformanceTable.from_rows(df.to_dict("records")).sorted().save_csv(tp)
        print(f"{name}: evaluated {missing} on {len(wanted)} frames, window {window:.0f} m")
    if not fp.is_file() or stale:
        img = compute_feature_table(fl, spec="stats8+lock", frames=wanted)
        rows = []
        for f in wanted:
            frame = fl[pos[f]]
            prior = prior_for(frame.record, seed, prior_offset_m)
            rows.append(ctx.extract_frame(frame, fl.reference, prior, window_m=window))
        for j, nm in enumerate(ctx.feature_names):
            img[nm] = np.asarray(rows)[:, j]
        img.to_csv(fp, index=False)
    return tp, fp


def load(
    tp: Path, fp: Path, crit: str, cands: list[str], context: bool,
    drop: frozenset[str] = frozenset(), time_column: str = "runtime_ms",
) -> SelectionData:  # fmt: skip
    perf = _frame(PerformanceTable.load_csv(tp))
    perf = perf[perf["pipeline"].isin(cands)]
    feats = pd.read_csv(fp, keep_default_na=False, dtype={"frame_name": str, "label": str})
    if not context:
        feats = feats[[c for c in feats.columns if not c.startswith("ctx_")]]
    feats = feats[[c for c in feats.columns if c not in drop]]
    data = SelectionData.from_table(perf, Criteria.parse(crit), time_column=time_column)
    return data.with_features(feats)


def lofo(paths, names, crit, cands, context, selectors, drop=frozenset(), inner=3,
         time_column="runtime_ms") -> None:  # fmt: skip
    from mlauvv.selectors.multiflight import choices_by_flight
    from mlauvv.selectors.scenario import flights_scenario

    datas = [load(tp, fp, crit, cands, context, drop, time_column) for tp, fp in paths]
    scen = flights_scenario(datas, names)
    err, cost, rows = scen.extras["error_m"], scen.cost, np.arange(len(scen))
    fixed_err, fixed_cost = err.sum(axis=0), cost.mean(axis=0)
    best_fixed_err, best_fixed_cost = float(fixed_err.min()), float(fixed_cost.min())
    res = {}
    for sel in selectors:
        ch, used = choices_by_flight(sel, scen, grid=GRIDS.get(sel), n_folds=inner)
        res[sel] = (float(err[rows, ch].sum()), float(cost[rows, ch].mean()), ch, used)
    sbs_err = res["single-best"][0] if "single-best" in res else best_fixed_err
    feats = "stats8+lock+ctx" if context else "stats8+lock"
    print(f"\n== LOFO {len(names)} flights, {len(scen)} frames, features {feats}, criteria {crit}")
    print("  fixed: " + "  ".join(f"{p} err {e:.0f} m cost {c:.2f}"
                                  for p, e, c in zip(scen.algorithms, fixed_err, fixed_cost,
                                                     strict=True)))  # fmt: skip
    for sel, (e, c, ch, used) in res.items():
        n = np.bincount(ch, minlength=len(scen.algorithms))
        picked = sorted({", ".join(f"{k}={v}" for k, v in u.items() if k != "tune") for u in used})
        tuned = f"  inner-CV picks {picked}" if sel in GRIDS else ""
        print(f"  {sel:<14} err {e:8.0f} m ({e / sbs_err:.3f} x SBS, {e / best_fixed_err:.3f} x"
              f" best fixed)  cost {c:8.3f} ({c / best_fixed_cost:.3f} x best fixed,"
              f" {'<' if c < best_fixed_cost else '>='} all fixed)  choices {n.tolist()}{tuned}")  # fmt: skip


def outcomes(tp: Path, data: SelectionData) -> tuple[np.ndarray, np.ndarray]:
    """``(confidence, innovation)`` ``(n, k)`` of ``data``'s frames and pipelines."""
    perf = _frame(PerformanceTable.load_csv(tp))
    conf, inn = (
        perf.pivot(index="frame", columns="pipeline", values=c)
        .loc[data.frames, list(data.pipelines)]
        .to_numpy(np.float64)
        for c in ("confidence", "innovation_m")
    )
    return conf, inn


def sequential(paths, names, crit, cands, context, kinds, drop=frozenset(), time_column="cpu_ms",
               inner=3) -> None:  # fmt: skip
    """Leave one flight out in flight order (:mod:`mlauvv.selectors.sequential_eval`)."""
    from mlauvv.selectors.scenario import flights_scenario
    from mlauvv.selectors.sequential import Outcomes
    from mlauvv.selectors.sequential_eval import FALLBACKS, PLAIN, lofo_sequential

    datas = [load(tp, fp, crit, cands, context, drop, time_column) for tp, fp in paths]
    scen = flights_scenario(datas, names)
    oc = [outcomes(tp, d) for (tp, _), d in zip(paths, datas, strict=True)]
    out = Outcomes(
        np.vstack([d.valid for d in datas]), np.vstack([c for c, _ in oc]),
        np.vstack([i for _, i in oc]), scen.extras["runtime_ms"],
    )  # fmt: skip
    groups = np.concatenate(
        [np.full(len(d), nm, dtype=object) for d, nm in zip(datas, names, strict=True)]
    )
    c = Criteria.parse(crit)
    err, cost = scen.extras["error_m"], scen.cost
    fixed_err, fixed_cost = err.sum(axis=0), cost.mean(axis=0)
    print(f"\n== sequential LOFO {len(names)} flights, {len(scen)} frames, criteria {crit},"
          f" time column {time_column}, context {'on' if context else 'off'}")  # fmt: skip
    print("  fixed: " + "  ".join(f"{p} err {e:.0f} m cost {v:.2f}" for p, e, v in
                                  zip(scen.algorithms, fixed_err, fixed_cost, strict=True)))  # fmt: skip
    sbs = None
    for kind in kinds:
        grid = [{"lock_cost": lc} for lc in (None, 15.0)] if kind != "single-best" else [{}]
        got = lofo_sequential(kind, scen.X, cost, err, out, groups, weights=(c.error, c.time_ms),
                              schedules={"select": PLAIN, "fallback": FALLBACKS}, grid=grid,
                              n_inner=inner)  # fmt: skip
        for tag, (res, picks) in got.items():
            e, v = float(res.error.sum()), float(res.cost(c.error, c.time_ms).mean())
            if kind == "single-best" and tag == "select":
                sbs = e
            n = np.bincount(res.used, minlength=len(scen.algorithms)).tolist()
            ps = sorted({f"{g.get('lock_cost')}/{s.tries}/{s.gate_m:g}" for g, s in picks})
            print(f"  {kind + ' ' + tag:<22} err {e:8.0f} m ({e / (sbs or e):.3f} x SBS,"
                  f" {e / fixed_err.min():.3f} x best fixed)  cost {v:8.3f}"
                  f" ({v / fixed_cost.min():.3f} x best fixed)  used {n}"
                  f" runs/frame {res.runs.mean():.2f}  picks {ps}")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", choices=sorted(SETS), default="dev")
    ap.add_argument("--frames", type=int, default=120)
    ap.add_argument("--stride", type=int, default=5)
    ap.add_argument("--naip-frames", type=int, default=40)
    ap.add_argument("--out", type=Path, default=Path("selection-bench"))
    ap.add_argument("--candidates", nargs="+", default=CANDIDATES)
    ap.add_argument("--selectors", nargs="+", default=SELECTORS)
    ap.add_argument("--criteria", nargs="+", default=["error=1", "error=1,time_ms=1"])
    ap.add_argument("--context", choices=["both", "on", "off"], default="both")
    ap.add_argument("--drop-features", nargs="*", default=[], help="feature columns left out")
    ap.add_argument("--inner-folds", type=int, default=3, help="inner CV folds (by flight)")
    ap.add_argument("--sequential", nargs="*", default=None,
                    help="also judge these sequential choosers in flight order"
                         " (single-best lock-rf lock-rf+prev)")  # fmt: skip
    ap.add_argument("--prior-offset", type=float, default=DEFAULT_PRIOR_OFFSET_M,
                    help="the prior's distance from the truth, uniform on a disk of this radius"
                         " (m; a table directory holds one value)")  # fmt: skip
    ap.add_argument("--time", choices=["cpu", "wall"], default="cpu",
                    help="the time column that time weights charge (cpu_ms or runtime_ms)")  # fmt: skip
    args = ap.parse_args()
    import cv2

    cv2.setNumThreads(1)  # one core per pipeline call: CPU and wall time of the same work
    args.out.mkdir(parents=True, exist_ok=True)
    names = flight_names(args.set)
    drop = frozenset(args.drop_features)
    paths = []
    for nm in names:
        if nm.startswith("t"):
            seed, make = int(nm[1:]), partial(synthetic, int(nm[1:]), args.frames, args.stride)
        else:
            seed, make = int(nm.rsplit("-s", 1)[1]), partial(naip, nm, args.naip_frames)
        paths.append(tables(nm, make, seed, args.out, args.candidates, drop, args.prior_offset))
    ctx = {"both": (False, True), "on": (True,), "off": (False,)}[args.context]
    time_column = {"cpu": "cpu_ms", "wall": "runtime_ms"}[args.time]
    for crit in args.criteria:
        for context in ctx:
            if args.selectors:
                lofo(paths, names, crit, sorted(args.candidates), context, args.selectors, drop,
                     args.inner_folds, time_column)  # fmt: skip
            if args.sequential:
                sequential(paths, names, crit, sorted(args.candidates), context, args.sequential,
                           drop, time_column, args.inner_folds)  # fmt: skip


if __name__ == "__main__":
    main()
