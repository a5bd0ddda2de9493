"""Heading recovery on synthetic flights: heading priors off by 30 deg (std), or none at all.

    python bench/bench_heading.py --seeds 42,43,44,45,46,47,48,49   # the dev seeds, 600 frames
    python bench/bench_heading.py --seeds 60,61,62,63,64,65         # the held-out seeds

Each seed is rendered twice into a temporary folder by ``mlauvv flight render --seed S -n N
--heading-error-deg 30`` and by ``... --no-heading`` (the synthetic world's default preset: a
street grid where a frame turned by 90 or 180 deg often matches elsewhere about as well), and the
folder flown with ``mlauvv fly``'s defaults (``--plain-with-priors``: with
``NavigatorConfig(recover_heading_with_priors=False)``: a flight with priors never enters the
recovery, whatever its priors): the same flights and estimates as those commands.
Printed per flight: the share of frames whose fused estimate lies within 15 m of the truth (the
#11 target: >= 90 %), the fused mean and max error, the mean and 95th percentile of the heading
state's error against ``truth.csv``, and how many fixes searched the heading. Nothing is timed.
"""

from __future__ import annotations

import argparse
import csv
import tempfile
from pathlib import Path

import numpy as np

from mlauvv.cli import main as cli
from mlauvv.cli.fly_cmd import make_chooser
from mlauvv.datasets.flightsource import parse_flight_source
from mlauvv.framework.navigation.config import NavigatorConfig
from mlauvv.framework.navigation.fly import FlyConfig, make_navigator
from mlauvv.framework.navigation.heading import wrap180

WITHIN_M = 15.0
VARIANTS = {"30 deg priors": ["--heading-error-deg", "30"], "no heading": ["--no-heading"]}


def fly(folder: Path, recover_with_priors: bool = True) -> dict[str, float]:
    flight = parse_flight_source(str(folder / "flight.toml")).open()
    with open(folder / "truth.csv", newline="") as f:
        truth = {int(r["index"]): float(r["heading"]) for r in csv.DictReader(f)}
    cfg = FlyConfig(navigator=NavigatorConfig(recover_heading_with_priors=recover_with_priors))
    nav = make_navigator(make_chooser(None), cfg)
    err, herr, searched = [], [], 0
    for step in nav.run(flight, reference=flight.reference, rng=np.random.default_rng(0)):
        err.append(float(np.hypot(*(step.estimate - step.truth))))
        herr.append(abs(wrap180(step.heading_deg - truth[step.frame])))
        searched += bool(step.fix.extras.get("heading_measured"))
    e, h = np.asarray(err), np.asarray(herr)
    return {
        "within": 100.0 * float(np.mean(e <= WITHIN_M)),
        "mean": float(e.mean()),
        "max": float(e.max()),
        "head": float(h.mean()),
        "head95": float(np.percentile(h, 95)),
        "searched": float(searched),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="42,43", help="comma-separated synthetic seeds")
    ap.add_argument("-n", "--frames", type=int, default=600)
    ap.add_argument("--variant", choices=sorted(VARIANTS), help="only this variant")
    ap.add_argument(
        "--plain-with-priors",
        action="store_true",
        help="NavigatorConfig(recover_heading_with_priors=False): a flight with priors keeps "
        "the plain rules even when its priors are noise (default: mlauvv fly's defaults)",
    )
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    print(f"{'seed':>4}  {'variant':<14} {'within 15 m':>11} {'mean m':>7} {'max m':>7} "
          f"{'head err':>8} {'p95':>6} {'searched':>8}")  # fmt: skip
    rows = []
    for seed in seeds:
        for name, options in VARIANTS.items():
            if args.variant and name != args.variant:
                continue
            with tempfile.TemporaryDirectory() as tmp:
                folder = Path(tmp) / "flight"
                argv = ["flight", "render", "--out", str(folder), "--seed", str(seed)]
                if cli([*argv, "-n", str(args.frames), *options]) != 0:
                    raise SystemExit(f"mlauvv flight render failed for seed {seed}")
                r = fly(folder, not args.plain_with_priors)
            rows.append((name, r))
            print(
                f"{seed:>4}  {name:<14} {r['within']:>10.1f}% {r['mean']:>7.2f} {r['max']:>7.1f} "
                f"{r['head']:>8.2f} {r['head95']:>6.1f} {int(r['searched']):>8d}",
                flush=True,
            )
    for name in VARIANTS:
        got = [r["within"] for n, r in rows if n == name]
        if not got:
            continue
        print(f"{name}: within {WITHIN_M:g} m {np.mean(got):.1f} % mean, {min(got):.1f} % worst")


if __name__ == "__main__":
    main()
