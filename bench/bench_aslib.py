"""Closed gap of every selector on the shared ASlib scenarios (10 folds of cv.arff, PAR10,
feature costs charged), beside the baselines quoted in issue 12, and the time per scenario.

Run: ``python bench/bench_aslib.py [--data DIR] [--scenarios SAT11-HAND ...]
[--selectors pairwise-rf ...] [--presolve off|on|both] [--json OUT]``. With ``both`` (the
default) every selector is also reported as ``NAME+presolve``: a static pre-solving schedule
chosen on the training folds (:mod:`mlauvv.selectors.presolve`) runs before it, and a backup
slot for its runner-up after the features where that paid on the training folds; the time of a
selector covers both rows (one set of fits). ``--data`` defaults to ``$MLAUVV_DATA/aslib`` or
``../shared/data/aslib``. SBS convention: the best algorithm by mean PAR10 over all instances
(as the ASlib/LLAMA pages); VBS: each instance's best; closed gap ``(SBS - AS) / (SBS - VBS)``.
Baseline times are those quoted in the issue for the same machine (2 cores, shared).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from mlauvv.selectors.aslib_read import read_scenario
from mlauvv.selectors.foldeval import evaluate_scenario

SCENARIOS = ["SAT11-HAND", "QBF-2011", "CSP-2010"]
SELECTORS = ["pairwise-rf", "regression-rf", "knn", "auto"]
# Issue 12: random-forest baselines on this machine (reg. log PAR10 / reg. PAR10 / pairwise),
# the 2015 challenge's best entrant, the target, and the baselines' time range (s).
BASELINES = {
    "SAT11-HAND": ((0.67, 0.69, 0.62), 0.69, 0.69, (40, 250)),
    "QBF-2011": ((0.85, 0.86, 0.91), 0.95, 0.95, (30, 55)),
    "CSP-2010": ((0.75, 0.73, 0.71), 0.80, 0.80, (3, 41)),
}


def _data_dir(arg: Path | None) -> Path:
    if arg is not None:
        return arg
    env = os.environ.get("MLAUVV_DATA")
    root = Path(env) if env else Path(__file__).resolve().parents[2] / "shared" / "data"
    return root / "aslib"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=None)
    ap.add_argument("--scenarios", nargs="+", default=SCENARIOS)
    ap.add_argument("--selectors", nargs="+", default=SELECTORS)
    ap.add_argument("--presolve", choices=["off", "on", "both"], default="both")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    root = _data_dir(args.data)
    out = {}
    for name in args.scenarios:
        folder = root / name
        if not folder.is_dir():
            print(f"{name}: {folder} absent, skipped")
            continue
        t0 = time.perf_counter()
        scen = read_scenario(folder)
        t_read = time.perf_counter() - t0
        rep = evaluate_scenario(
            scen, [*args.selectors, "single-best", "oracle"], presolve=args.presolve
        )
        base, best2015, target, (lo, hi) = BASELINES.get(name, ((), float("nan"), 0, (0, 0)))
        print(f"\n== {scen.summary()} (read {t_read:.1f} s)")
        print(f"   SBS {rep.sbs}: PAR10 {rep.sbs_cost:.3f} ({rep.sbs_solved} solved); "
              f"VBS {rep.vbs_cost:.3f} ({rep.vbs_solved} solved)")  # fmt: skip
        if base:
            print(f"   baselines (issue 12): reg. log {base[0]:.2f} / reg. raw {base[1]:.2f} / "
                  f"pairwise {base[2]:.2f}; 2015 best {best2015:.2f}; target >= {target:.2f}; "
                  f"baseline time {lo}-{hi} s, limit {2 * hi} s")  # fmt: skip
        for s in rep.scores:
            verdict = ""
            if s.selector.removesuffix("+presolve") in args.selectors and base:
                verdict = "meets target" if s.closed_gap >= target else "misses target"
                verdict += "; in time" if s.seconds <= 2 * hi else "; over time (wall)"
            print(f"   {s.selector:<23} PAR10 {s.cost:10.3f}  solved {s.solved:5d}  "
                  f"closed gap {s.closed_gap:6.3f}  {s.seconds:6.1f} s wall "
                  f"{s.cpu_seconds:6.1f} s CPU  schedule {s.schedule:<26} {verdict}")  # fmt: skip
        best = {}
        for s in rep.scores:
            if s.selector.removesuffix("+presolve") in args.selectors:
                key = s.selector.endswith("+presolve")
                best[key] = max(best.get(key, -np.inf), s.closed_gap)
        for s in rep.scores:
            if s.selector.removesuffix("+presolve") == "auto":
                b = best[s.selector.endswith("+presolve")]
                print(f"   {s.selector}: {b - s.closed_gap:.3f} below the best registered "
                      f"selector {'with' if s.schedules is not None else 'without'} schedules "
                      f"(target <= 0.02)")  # fmt: skip
        # Each selector's time counts once (its +presolve row comes from the same fits).
        cpu = sum(s.cpu_seconds for s in rep.scores if not s.selector.endswith("+presolve"))
        print(f"   scenario total {rep.seconds:.1f} s wall, {cpu:.1f} s CPU (load average "
              f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)")  # fmt: skip
        out[name] = rep.to_dict()
    if args.json is not None:
        args.json.write_text(json.dumps(out, indent=1), encoding="utf-8")


if __name__ == "__main__":
    main()
