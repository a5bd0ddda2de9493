"""Calibrate the robust matchers' confidence -> covariance models, and check them on held-out data.

    python bench/calibrate_fix_covariance.py [--fit-seeds 1 2] [--check-seeds 3 4 5]
        [--stride 20] [--heading-std 10] [--naip 40]

Fixes of ``gauss+none+gradorient`` and ``none+none+sift`` (and the paper heuristic of
``gauss+canny+ncc`` for comparison) are made on synthetic-world frames (every ``stride``-th
frame, position prior within 20 m, heading prior with ``--heading-std`` deg error and that
sigma given to the search), see ``crossdate_frames.py``.

* **Fit** (``--fit-seeds``): maximum likelihood of a 2-D isotropic Gaussian of the position
  error over *all* valid fixes (a gross mismatch is what a low confidence means, so it belongs
  in the fit), for ``gradorient``: ``sigma_px = hypot(a * PSR^-k, b)``; the same for the
  searched heading. ``sift`` matches too rarely across dates to be fitted there: its variance
  ``gain^2 * model`` (the matcher's residual/geometry model) is fitted on NAIP same-date frames
  (seed 1) and checked on seed 2.
* **Check** (``--check-seeds``, and ``--naip`` NAIP 2010-vs-2020 frames at 600 m): the share of
  *all* valid fixes whose error lies inside the reported 95 % ellipse (``d^2 <= 5.99``), and of
  headings inside +-1.96 sigma. Only these held-out figures are evidence.

The fitted constants are printed; they are set by hand in
``mlauvv.plugins.robust_matchers`` (``sigma_*``) and ``fix_search`` (``HEADING_SIGMA_*``).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from crossdate_frames import data_dir, heading_error, naip_cases, synthetic_cases
from mlauvv.framework.evaluation import fix_search
from mlauvv.framework.evaluation.pipeline import Pipeline
from mlauvv.plugins.robust_matchers import GradientOrientationMatcher, SiftMatcher

SPECS = ("gauss+none+gradorient", "none+none+sift", "gauss+canny+ncc")
CHI2_95 = 5.991


def collect(pipes, cases):
    rows = []
    for c in cases:
        for spec, p in pipes.items():
            m = p.locate(c.frame, c.reference, c.prior, window_m=c.window_m,
                         heading_sigma_deg=c.heading_std)  # fmt: skip
            if not m.valid:
                rows.append({"spec": spec, "valid": False})
                continue
            err = m.position - np.asarray(c.frame.position)
            rows.append({
                "spec": spec, "valid": True, "err": err, "cov": m.covariance,
                "gsd": c.reference.gsd, "conf": m.confidence,
                "herr": heading_error(m.extras["heading_deg"], c.true_heading),
                "hsig": m.extras["heading_sigma_deg"],
                "hmeas": m.extras["heading_measured"],
            })  # fmt: skip
    return rows


def fit_power(err: np.ndarray, conf: np.ndarray, dim: int) -> tuple[float, float, float]:
    """ML ``(a, k, b)`` of ``sigma = hypot(a * conf ** -k, b)`` for error norms ``err``, ``dim``-D."""
    a = np.geomspace(0.05, 1e5, 180)[:, None, None]
    b = np.geomspace(0.01, 20, 80)[None, :, None]
    c = np.maximum(conf, 1e-3)[None, None, :]
    e2 = (err**2)[None, None, :]
    best, arg = math.inf, (1.0, 1.0, 1.0)
    for k in np.arange(0.0, 6.01, 0.25):
        s2 = (a * c**-k) ** 2 + b * b
        nll = np.sum(dim * np.log(s2) + e2 / s2, axis=2)
        i, j = np.unravel_index(int(np.argmin(nll)), nll.shape)
        if nll[i, j] < best:
            best, arg = float(nll[i, j]), (float(a[i, 0, 0]), float(k), float(b[0, j, 0]))
    return arg


def coverage(rows, spec):
    r = [x for x in rows if x["spec"] == spec]
    v = [x for x in r if x["valid"]]
    if not v:
        return len(r), 0, float("nan"), float("nan"), float("nan")
    d2 = [float(x["err"] @ np.linalg.solve(x["cov"], x["err"])) for x in v]
    within = float(np.mean(np.asarray(d2) <= CHI2_95))
    hs = [x for x in v if x["hmeas"]]
    hcov = float(np.mean([x["herr"] <= 1.96 * x["hsig"] for x in hs])) if hs else float("nan")
    w15 = float(np.mean([np.hypot(*x["err"]) <= 15 for x in v]))
    return len(r), len(v), within, hcov, w15


def report(title, rows):
    print(f"\n{title}")
    print(f"{'pipeline':<24}{'fixes':>6}{'valid':>6}{'in 95% ellipse':>16}"
          f"{'heading in 95%':>16}{'valid within 15 m':>19}")  # fmt: skip
    for spec in SPECS:
        n, v, pos, hd, w15 = coverage(rows, spec)
        print(f"{spec:<24}{n:>6}{v:>6}{pos:>16.1%}{hd:>16.1%}{w15:>19.1%}")


def fit_constants(args, pipes, fit) -> None:
    """Print the ML constants of the models fitted on ``fit`` (and NAIP same-date seed 1)."""
    go = [x for x in fit if x["valid"] and x["spec"] == SPECS[0]]
    e_px = np.array([np.hypot(*x["err"]) / x["gsd"] for x in go])
    conf = np.array([x["conf"] for x in go])
    a, k, b = fit_power(e_px, conf, 2)
    gm = GradientOrientationMatcher
    print(f"\ngradorient, {len(go)} valid fixes ({np.mean(e_px * 0.5 > 5):.0%} beyond 5 m): fit "
          f"sigma_px = hypot({a:.3g} * PSR^-{k:.3g}, {b:.3g}) (now {gm.sigma_scale_px}, "
          f"{gm.sigma_power}, {gm.sigma_floor_px})")  # fmt: skip
    hin = [x for x in go if x["hmeas"]]
    ha, hk, hb = fit_power(
        np.array([x["herr"] for x in hin]), np.array([x["conf"] for x in hin]), 1
    )
    print(f"gradorient heading: fit sigma_deg = hypot({ha:.3g} * PSR^-{hk:.3g}, {hb:.3g}) (now "
          f"{fix_search.HEADING_SIGMA_SCALE_DEG}, {fix_search.HEADING_SIGMA_POWER}, "
          f"{fix_search.HEADING_SIGMA_FLOOR_DEG})")  # fmt: skip
    if args.naip and data_dir() is not None:
        # The feature matcher rarely matches across dates: its model is fitted same-date.
        same = collect(pipes, naip_cases(1, args.naip, heading_std=args.heading_std,
                                         same_date=True))  # fmt: skip
        sf = [x for x in same if x["valid"] and x["spec"] == SPECS[1]]
        if sf:
            # cov = gain0^2 * model (above the floor): the ML gain of a 2-D Gaussian is
            # sqrt(mean(e^2 / (2 model))), model = cov / gain0^2.
            g0 = SiftMatcher.sigma_gain
            ratio = [float(x["err"] @ x["err"]) / (2 * x["cov"][0, 0] / g0**2) for x in sf]
            print(f"sift (NAIP same-date seed 1): {len(sf)} valid fixes; fit gain "
                  f"{math.sqrt(float(np.mean(ratio))):.3g} (now {g0})")  # fmt: skip
            r0 = SiftMatcher.rotation_sigma_gain
            hr = [(x["herr"] / (x["hsig"] / r0)) ** 2 for x in sf]
            print(f"sift rotation: fit rotation_sigma_gain {math.sqrt(float(np.mean(hr))):.3g} "
                  f"(now {r0})")  # fmt: skip


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fit-seeds", type=int, nargs="*", default=[1, 2])
    ap.add_argument("--check-seeds", type=int, nargs="*", default=[3, 4, 5])
    ap.add_argument("--stride", type=int, default=20)
    ap.add_argument("--heading-std", type=float, default=10.0)
    ap.add_argument("--naip", type=int, default=40, help="NAIP frames to check on (0: none)")
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    pipes = {s: Pipeline.from_spec(s) for s in SPECS}
    kw = {"stride": args.stride, "heading_std": args.heading_std}
    fit = [r for s in args.fit_seeds for r in collect(pipes, synthetic_cases(s, **kw))]
    report(f"fit data: synthetic seeds {args.fit_seeds} (current constants)", fit)

    if fit:
        fit_constants(args, pipes, fit)
    check = [r for s in args.check_seeds for r in collect(pipes, synthetic_cases(s, **kw))]
    report(f"held out: synthetic seeds {args.check_seeds}", check)
    if args.naip and data_dir() is not None:
        rows = collect(pipes, naip_cases(2, args.naip, heading_std=args.heading_std,
                                         same_date=True))  # fmt: skip
        report("held out: NAIP 2010 frames vs 2010 reference (same date), seed 2", rows)
        rows = collect(pipes, naip_cases(11, args.naip, heading_std=args.heading_std))
        report(f"held out: NAIP 2010 frames vs 2020 reference, 600 m, {args.naip} frames", rows)
    elif args.naip:
        print("\nNAIP data not found: set MLAUVV_DATA (skipped)")


if __name__ == "__main__":
    main()
