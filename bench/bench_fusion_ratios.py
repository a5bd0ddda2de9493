"""Fusion against its parts on renders with camera effects: fused / VO, fused / CV and the q sweep.

    python bench/bench_fusion_ratios.py                  # default: under 10 minutes on one core
    python bench/bench_fusion_ratios.py --tilt-deg 0.5,3 # the README's table (twice as long)
    python bench/bench_fusion_ratios.py --long           # + NAIP 300 m, 1,443 synthetic frames, 100 q
    python bench/bench_fusion_ratios.py --seeds 1,2 --conditions naip-600 --tilt-deg 6

The NExt-PF paper (Table 3, RMAX flight, 60 m) reports VO alone 6.78 m, CV alone 4.45 m,
NExt-PF q = 1 3.53 m and q = 2.57 2.83 m: fused / VO 0.42, fused / CV 0.64, q* / q = 1 0.80.
This flies renders whose VO drifts (perspective roll and pitch, a biased and noisy altitude
prior, motion blur, sensor noise, heading-prior error) and prints the same figures.

Conditions (``--conditions``):

* ``synthetic``: the synthetic world's ``default`` preset (the paper's flight: 60 m, 0.12 m/px,
  3 m/s, 4.3 frames/s), its first ``--synthetic-frames`` frames;
* ``naip-ALT``: NAIP 2010 frames rendered from ALT m (lawnmower, 20 m/s, one frame a second,
  360x288 px, fx = 240 px), the NAIP 2020 image as reference (``$MLAUVV_DATA/naip``;
  skipped with a note when absent).

Every render gets the same camera effects, as ``mlauvv flight render`` options (mapped to the
renderers' config fields by the CLI's own ``camera_options``; each render prints its command):
``--roll-deg`` = ``--pitch-deg`` = each of ``--tilt-deg`` (amplitude of the slow attitude
wander; default 3 deg, a list runs each), ``--altitude-bias`` and ``--altitude-noise`` as a
share of the altitude (+5 % and 1 %: 3 m and 0.6 m at 60 m, 30 m and 6 m at 600 m),
``--heading-error-deg 3``, ``--motion-blur 3`` (px), ``--noise 4`` (gray levels). These
levels were fixed before any of the report seeds (20-25) was flown; nothing here is tuned on
them. Column "tilt" is the mean ground distance between the point below the camera (the
truth) and the point its optical axis sees: what a fix of the image centre is off by.

Each render is flown with ``mlauvv fly``'s defaults (``run_fly`` with ``FlyConfig()``: ORB VO,
the default pipeline, NExt-PF q = 2.57, 1,000 particles, windows from the state). Per render:
VO alone (dead reckoning from the true start), its end error as a share of the distance flown
(drift %), CV alone (the pipeline's own fixes, before the innovation gate, over the frames
that have one; fix % is their share), the fused estimate (flown at q = 2.57), the two ratios,
and ``mlauvv sweep-q``'s sweep: the logged measurements re-fused at ``--n-q`` values of q over
(0, 3) (the same grid, ``sweep_values``, the same seed and gate) and at q = 1. q* is chosen on
the very run it is scored on (in sample, as the paper's sweep); column "loso/q1" gives, per
seed, the error at the q that minimises the mean error of the condition's other seeds (out of
sample) over q = 1. ``--record DIR`` writes each run's MCAP log: ``mlauvv sweep-q
DIR/NAME.mcap --n N`` then prints the same q*, and ``mlauvv fly`` on the printed render
command's folder the same table.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from mlauvv.cli.flight_render_cmd import camera_options
from mlauvv.cli.fly_cmd import make_chooser
from mlauvv.cli.replay_cmd import sweep_values
from mlauvv.datasets.overmap import render_overmap
from mlauvv.datasets.synthetic import render_flight
from mlauvv.datasets.synthetic.projection import frame_to_ground_homography
from mlauvv.framework.core.metrics import ErrorStats
from mlauvv.framework.navigation.fly import FlyConfig, FlyResult, refuse, run_fly

PAPER = {"vo": 6.78, "cv": 4.45, "q1": 3.53, "fused": 2.83}
NAIP = {"2010": "m_4709963_se_14_1_20100629.tif", "2020": "m_4709963_se_14_1_20200831.tif"}
SYNTHETIC_ALTITUDE = 60.0  # the default preset's nominal altitude


def data_dir(given: str | None) -> Path | None:
    """``--data``, ``$MLAUVV_DATA`` or ``../shared/data`` beside the repository."""
    root = Path(__file__).resolve().parents[1]
    for cand in (given, os.environ.get("MLAUVV_DATA"), root.parent / "shared" / "data"):
        if cand and Path(cand).is_dir():
            return Path(cand)
    return None


def effect_options(args, altitude: float, tilt: float) -> dict:
    """The ``mlauvv flight render`` options of this run (altitude errors scale with altitude)."""
    return {
        "roll_deg": tilt,
        "pitch_deg": tilt,
        "altitude_bias": round(args.altitude_bias_pct / 100 * altitude, 3),
        "altitude_noise": round(args.altitude_noise_pct / 100 * altitude, 3),
        "heading_error_deg": args.heading_error_deg,
        "motion_blur": args.motion_blur,
        "noise": args.noise,
    }


def render_command(condition: str, seed: int, frames: int, opts: dict, data: Path | None) -> str:
    """The ``mlauvv flight render`` line that writes the same flight into a folder."""
    flags = " ".join(f"--{k.replace('_', '-')} {v:g}" for k, v in opts.items())
    if condition == "synthetic":
        return f"mlauvv flight render --seed {seed} -n {frames} {flags} --out F"
    naip = (data or Path("$MLAUVV_DATA")) / "naip"
    alt = condition.split("-")[1]
    return (
        f"mlauvv flight render --world {naip / NAIP['2010']} --reference {naip / NAIP['2020']} "
        f"--altitude {alt} --seed {seed} -n {frames} {flags} --out F"
    )


def make_flight(condition: str, tilt: float, seed: int, args, data: Path | None):
    if condition == "synthetic":
        opts = effect_options(args, SYNTHETIC_ALTITUDE, tilt)
        frames = args.synthetic_frames
        flight = render_flight(
            seed=seed, n_frames=frames, preset="default", **camera_options(**opts)
        )
    else:
        alt = float(condition.split("-")[1])
        opts = effect_options(args, alt, tilt)
        frames = args.naip_frames
        naip = data / "naip"  # type: ignore[operator]
        flight = render_overmap(
            naip / NAIP["2010"],
            naip / NAIP["2020"],
            seed=seed,
            n_frames=frames,
            **camera_options(altitude=alt, **opts),
        )
    return flight, render_command(condition, seed, frames, opts, data)


@dataclass
class Render:
    condition: str
    seed: int
    vo: float
    cv: float
    fix_share: float
    fused: float
    vo_drift_pct: float
    tilt_m: float
    q1: float
    qs: np.ndarray
    sweep: np.ndarray
    seconds: float
    command: str
    loso: float = math.nan
    extra: dict = field(default_factory=dict)

    @property
    def q_star(self) -> float:
        return float(self.qs[int(np.nanargmin(self.sweep))])

    @property
    def e_star(self) -> float:
        return float(np.nanmin(self.sweep))


def tilt_offset_m(flight) -> float:
    """Mean ground distance between the point below the camera (the truth) and the point the
    optical axis sees: what a fix that takes the image centre for the nadir is off by."""
    truth, cam = flight.truth, flight.records[0].camera
    out = []
    for i in range(len(flight.records)):
        pitch, roll = truth.attitude(i)
        pos = (float(truth.positions[i, 0]), float(truth.positions[i, 1]))
        h = frame_to_ground_homography(
            pos, float(truth.heading[i]), float(truth.altitude[i]), cam, pitch=pitch, roll=roll
        )
        g = h @ np.array([cam.cx, cam.cy, 1.0])
        out.append(math.hypot(g[0] / g[2] - pos[0], g[1] / g[2] - pos[1]))
    return float(np.mean(out))


def refused_mean(res: FlyResult, cfg: FlyConfig, q: float) -> float:
    """Mean error of NExt-PF at ``q`` re-fused over the logged measurements (``sweep-q``'s way:
    the fly's seed and innovation gate)."""
    est = refuse(
        res.log,
        fuser="nextpf",
        params=cfg.fuser_params(q),
        seed=cfg.seed,
        init_sigma_m=cfg.navigator.init_sigma_m,
        gate_chi2=cfg.navigator.gate_chi2,
    )
    return ErrorStats.of(est, res.log.arrays()["truth"]).mean


def fly_one(condition: str, tilt: float, seed: int, args, data: Path | None, chooser, qs) -> Render:
    t0 = time.perf_counter()
    flight, command = make_flight(condition, tilt, seed, args, data)
    label = f"{condition} tilt {tilt:g}"
    cfg = FlyConfig()
    record = None
    if args.record:
        record = Path(args.record) / f"{condition}-tilt{tilt:g}-seed{seed}.mcap"
        record.parent.mkdir(parents=True, exist_ok=True)
        record.unlink(missing_ok=True)
    res = run_fly(flight, chooser, cfg, record=record)
    a = res.log.arrays()
    truth = a["truth"]
    fused = ErrorStats.of(a["estimate"], truth).mean
    path = float(np.sum(np.hypot(*np.diff(truth, axis=0).T)))
    vo_end = float(np.hypot(*(a["vo"][-1] - truth[-1])))
    sweep = np.array([refused_mean(res, cfg, float(q)) for q in qs])
    return Render(
        condition=label,
        seed=seed,
        vo=ErrorStats.of(a["vo"], truth).mean,
        cv=ErrorStats.of(a["fix"], truth).mean,
        fix_share=float(np.mean(np.isfinite(a["fix"]).all(axis=1))),
        fused=fused,
        vo_drift_pct=100 * vo_end / path if path > 0 else math.nan,
        tilt_m=tilt_offset_m(flight),
        q1=refused_mean(res, cfg, 1.0),
        qs=np.asarray(qs),
        sweep=sweep,
        seconds=time.perf_counter() - t0,
        command=command,
    )


def leave_one_seed_out(renders: list[Render]) -> None:
    """Per render, the error at the q that minimises the mean sweep of the other seeds."""
    for r in renders:
        others = [o.sweep for o in renders if o is not r]
        if not others:
            continue
        r.loso = float(r.sweep[int(np.nanargmin(np.nanmean(others, axis=0)))])


def ratio(a: float, b: float) -> float:
    return a / b if b and math.isfinite(a) and math.isfinite(b) else math.nan


COLUMNS = (
    ("VO", lambda r: r.vo, "{:8.2f}"),
    ("drift%", lambda r: r.vo_drift_pct, "{:7.2f}"),
    ("tilt", lambda r: r.tilt_m, "{:6.1f}"),
    ("CV", lambda r: r.cv, "{:8.2f}"),
    ("fix%", lambda r: 100 * r.fix_share, "{:5.0f}"),
    ("fused", lambda r: r.fused, "{:8.2f}"),
    ("f/VO", lambda r: ratio(r.fused, r.vo), "{:6.2f}"),
    ("f/CV", lambda r: ratio(r.fused, r.cv), "{:6.2f}"),
    ("q=1", lambda r: r.q1, "{:8.2f}"),
    ("q*", lambda r: r.q_star, "{:5.2f}"),
    ("e(q*)", lambda r: r.e_star, "{:8.2f}"),
    ("q*/q1", lambda r: ratio(r.e_star, r.q1), "{:6.2f}"),
    ("2.57/q1", lambda r: ratio(r.fused, r.q1), "{:7.2f}"),
    ("loso/q1", lambda r: ratio(r.loso, r.q1), "{:7.2f}"),
)


def header(first: str, w: int) -> str:
    cells = []
    for name, _, fmt in COLUMNS:
        width = len(fmt.format(0.0))
        cells.append(f"{name:>{width}}")
    return f"{first:<{w}}" + " ".join(cells)


def row(label: str, w: int, values: list[float]) -> str:
    cells = []
    for (_, _, fmt), v in zip(COLUMNS, values, strict=True):
        width = len(fmt.format(0.0))
        cells.append(fmt.format(v) if math.isfinite(v) else f"{'-':>{width}}")
    return f"{label:<{w}}" + " ".join(cells)


def report(renders: list[Render], conditions: list[str], seeds: list[int]) -> None:
    w = 28
    print(
        "\nper render: mean position error (m); CV over the frames with a fix; fused = flown "
        "NExt-PF q = 2.57; q = 1 and the sweep re-fused on the logged measurements"
    )
    print(header("condition / seed", w))
    print(row("paper (RMAX, Table 3)", w, [
        PAPER["vo"], math.nan, math.nan, PAPER["cv"], math.nan, PAPER["fused"],
        PAPER["fused"] / PAPER["vo"], PAPER["fused"] / PAPER["cv"], PAPER["q1"], 2.57,
        PAPER["fused"], PAPER["fused"] / PAPER["q1"], PAPER["fused"] / PAPER["q1"], math.nan,
    ]))  # fmt: skip
    for r in renders:
        print(row(f"{r.condition} {r.seed}", w, [f(r) for _, f, _ in COLUMNS]))
    print(
        f"\nsummary over seeds {','.join(map(str, seeds))}: mean / median of the per-seed figures"
    )
    print(header("condition", w))
    for cond in conditions:
        rs = [r for r in renders if r.condition == cond]
        if not rs:
            continue
        vals = np.array([[f(r) for _, f, _ in COLUMNS] for r in rs], float)
        seen = np.isfinite(vals).any(axis=0)  # loso needs two seeds
        for name, stat in (("mean", np.nanmean), ("median", np.nanmedian)):
            out = [
                float(stat(v[np.isfinite(v)])) if ok else math.nan
                for v, ok in zip(vals.T, seen, strict=True)
            ]
            print(row(f"{cond} {name}", w, out))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="20,21,22,23,24,25")
    ap.add_argument("--conditions", default="synthetic,naip-600,naip-1000")
    ap.add_argument("--synthetic-frames", type=int, default=300)
    ap.add_argument("--naip-frames", type=int, default=150)
    ap.add_argument("--n-q", type=int, default=30, help="q values over (0, 3), as sweep-q --n")
    ap.add_argument(
        "--tilt-deg", default="3", help="roll and pitch wander amplitudes (deg), one run each"
    )
    ap.add_argument("--altitude-bias-pct", type=float, default=5.0, help="% of the altitude")
    ap.add_argument("--altitude-noise-pct", type=float, default=1.0, help="% of the altitude")
    ap.add_argument("--heading-error-deg", type=float, default=3.0)
    ap.add_argument("--motion-blur", type=float, default=3.0, help="px")
    ap.add_argument("--noise", type=float, default=4.0, help="gray levels")
    ap.add_argument("--record", default=None, help="folder for each run's MCAP log")
    ap.add_argument("--data", default=None, help="data folder holding naip/")
    ap.add_argument(
        "--long", action="store_true", help="+ naip-300, 1,443 synthetic frames, 100 q values"
    )
    args = ap.parse_args()
    if args.long:
        args.conditions = "synthetic,naip-300,naip-600,naip-1000"
        args.synthetic_frames, args.n_q = 1443, 100
    cv2.setNumThreads(1)
    seeds = [int(s) for s in args.seeds.split(",")]
    conditions = [c.strip() for c in args.conditions.split(",") if c.strip()]
    bad = [c for c in conditions if c != "synthetic" and not c.startswith("naip-")]
    if bad:
        sys.exit(f"unknown condition {bad[0]!r}; valid: synthetic, naip-ALTITUDE")
    data = data_dir(args.data)
    if data is None or not (data / "naip").is_dir():
        skipped = [c for c in conditions if c.startswith("naip")]
        if skipped:
            print(f"NAIP data not found (--data / $MLAUVV_DATA): skipping {', '.join(skipped)}")
        conditions = [c for c in conditions if not c.startswith("naip")]
    qs = sweep_values(args.n_q)
    chooser = make_chooser(None)
    print(
        f"conditions {', '.join(conditions)}; seeds {args.seeds}; fly defaults (pipeline "
        f"{getattr(chooser, 'pipeline', '?')}, {FlyConfig().vo} VO, NExt-PF q = {FlyConfig().q:g}, "
        f"{FlyConfig().particles} particles); q sweep over {args.n_q} values in (0, 3)"
    )
    t_start, cpu_start = time.perf_counter(), time.process_time()
    renders: list[Render] = []
    tilts = [float(t) for t in args.tilt_deg.split(",")]
    for cond in conditions:
        # Seeds outside, tilts inside: the synthetic world of a seed is painted once.
        for seed in seeds:
            for tilt in tilts:
                r = fly_one(cond, tilt, seed, args, data, chooser, qs)
                renders.append(r)
                print(f"  {r.condition} seed {seed}: {r.seconds:.0f} s  ({r.command})", flush=True)
    for label in dict.fromkeys(r.condition for r in renders):
        leave_one_seed_out([r for r in renders if r.condition == label])
    report(renders, list(dict.fromkeys(r.condition for r in renders)), seeds)
    print(
        f"\ntotal {time.perf_counter() - t_start:.0f} s wall, "
        f"{time.process_time() - cpu_start:.0f} s CPU of this process"
    )


if __name__ == "__main__":
    main()
