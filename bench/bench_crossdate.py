"""Cross-date localisation: share of frames within 15 m, per pipeline and fused, per altitude.

    python bench/bench_crossdate.py                      # default: about 5 minutes on one core
    python bench/bench_crossdate.py --long               # 3 seeds, CV on every frame (~7x longer)
    python bench/bench_crossdate.py -p gauss+canny+phase --pairs naip-2010-2020 --altitudes 600

Flights (each rendered by ``mlauvv flight render``'s renderers, seeds given by ``--seeds``):

* ``naip-2010-2020``: frames rendered over NAIP 2010, reference NAIP 2020 (``../shared/data/naip``
  or ``$MLAUVV_DATA/naip``; skipped with a note when absent); ``naip-2020-2010`` the other way;
* ``synthetic``: the synthetic world's flight date against its own reference date (2.5 x 1.5 km
  world; its own camera, fx = 500 px; reference GSD twice the frame GSD, as NAIP's is at 600 m;
  the reference cropped to the corridor the search windows can reach).

Both use the renderers' default camera effects (heading prior error 3 deg std, altitude prior
bias 5 m + 2 m noise, pitch and roll wander 0.3 deg, motion blur up to 1.5 px, noise, blur,
vignetting, exposure wander); the NAIP camera is 360x288 px with fx = 240 px (900 x 720 m at
600 m).

Per flight (150 frames, 20 m/s, one a second): ``evaluate_flight`` runs every pipeline on every
5th frame (``--cv-stride``) from a prior 20 m off the truth (CV rows: a standalone fix per frame,
as ``mlauvv evaluate`` makes it; a frame counts when its fix is valid and within 15 m). The CV
rows search the headings the frame's heading prior allows: +-3 sigma of the render's stated
prior error (3 deg; ``--cv-heading-sigma`` to force one, 0: the prior taken as exact, one match
per fix, as before). ``run_fly`` flies all frames with ``mlauvv fly``'s defaults (row
"fused (fly defaults)", with its VO-alone track, the share of frames whose fix as the navigator
made it (its own window and heading, before the innovation gate) is valid and within 15 m, and
the share of frames that got a valid fix: a fused figure with no fixes is dead reckoning from
the true start). The window of the CV rows is the
frame's footprint plus the prior offset (``--window-m`` to force one), because the pipelines'
200 m default is smaller than the footprint from 300 m up; row "fused (window = CV's)" flies
with that window too. Pipelines: the paper's nine, one pipeline for every other registered
matcher (the first of a preset that uses it, else ``none+canny+MATCHER``), ``mlauvv fly``'s
default pipeline, and any given with ``-p``: matchers registered later show up by themselves.

Timing: the bare OpenCV chain (GaussianBlur + Canny of template and window + matchTemplate
TM_CCOEFF_NORMED) of the NAIP frame at the reference GSD in its window is timed in the same
run, per altitude; the last table gives each pipeline's mean time per fix over it.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import time
from collections import defaultdict
from pathlib import Path

import cv2
import numpy as np

from mlauvv.cli.fly_cmd import make_chooser
from mlauvv.datasets.overmap import crop_reference, make_overmap_config, render_overmap
from mlauvv.datasets.synthetic import render_flight
from mlauvv.framework.core.registry import registries
from mlauvv.framework.evaluation.evaluate import evaluate_flight
from mlauvv.framework.evaluation.pipeline import PRESETS, PipelineSpec, expand_pipelines
from mlauvv.framework.navigation.fly import FlyConfig, run_fly

WITHIN_M = 15.0
PRIOR_OFFSET_M = 20.0
NAIP = {"2010": "m_4709963_se_14_1_20100629.tif", "2020": "m_4709963_se_14_1_20200831.tif"}
PAIRS = ("naip-2010-2020", "naip-2020-2010", "synthetic")
SYNTHETIC_WORLD = {"width_m": 2500.0, "height_m": 1500.0, "gsd": 1.0}


def data_dir(given: str | None) -> Path | None:
    """``--data``, ``$MLAUVV_DATA`` or ``../shared/data`` beside the repository."""
    root = Path(__file__).resolve().parents[1]
    for cand in (given, os.environ.get("MLAUVV_DATA"), root.parent / "shared" / "data"):
        if cand and Path(cand).is_dir():
            return Path(cand)
    return None


def default_pipelines(fly_default: str) -> list[str]:
    """The paper's nine, one pipeline per other registered matcher, and fly's default."""
    specs = list(expand_pipelines("paper"))
    used = {PipelineSpec.parse(s).matcher for s in specs}
    for matcher in registries().matchers.names():
        if matcher in used:
            continue
        first = next(
            (s for g in PRESETS.values() for s in g if PipelineSpec.parse(s).matcher == matcher),
            f"none+canny+{matcher}",
        )
        specs.append(first)
        used.add(matcher)
    return expand_pipelines([*specs, fly_default])


def naip_flight(data: Path, frames_year: str, ref_year: str, altitude: float, seed: int, n: int):
    naip = data / "naip"
    return render_overmap(
        naip / NAIP[frames_year], naip / NAIP[ref_year], seed=seed, altitude=altitude, n_frames=n
    )


def synthetic_flight(altitude: float, seed: int, n: int):
    """The synthetic world's flight and reference dates, with the overmap camera effects."""
    fx = 500.0
    gsd = altitude / fx
    om = make_overmap_config()  # the same default effects as the NAIP flights
    half = 0.5 * math.hypot(360, 288) * gsd * 1.1 + 25
    w, h = SYNTHETIC_WORLD["width_m"], SYNTHETIC_WORLD["height_m"]
    # A U: east along one line, back along another as far apart as the world allows, so that
    # 150 frames at 20 m/s fit even from 1000 m; the seed moves the lines.
    room = max(0.0, h - 2 * half)
    y0 = half + 0.25 * room * (seed % 2)
    y1 = h - half - 0.25 * room * ((seed + 1) % 2)
    return render_flight(
        seed=seed,
        preset="straight",
        n_frames=n,
        waypoints=[(half, y0), (w - half, y0), (w - half, y1), (half, y1)],
        altitude=altitude,
        focal_px=fx,
        speed=om.speed,
        frame_interval=om.frame_interval,
        reference_gsd=2 * gsd,
        heading_prior_std_deg=om.heading_prior_std_deg,
        altitude_prior_bias_m=om.altitude_prior_bias_m,
        altitude_prior_std_m=om.altitude_prior_std_m,
        pitch_jitter_deg=om.pitch_jitter_deg,
        roll_jitter_deg=om.roll_jitter_deg,
        motion_blur_px=om.motion_blur_px,
        altitude_jitter_m=om.altitude_jitter_m,
        cross_track_m=om.cross_track_m,
        **SYNTHETIC_WORLD,
    )


def corridor(flight, window: float) -> None:
    """Crop the synthetic reference to what the flight's search windows can reach: its edge
    maps are computed once per pipeline over the whole reference, which would dominate."""
    p = flight.positions()
    pad = window / 2 + 2 * flight.reference.gsd
    box = (p[:, 0].min() - pad, p[:, 1].min() - pad, p[:, 0].max() + pad, p[:, 1].max() + pad)
    e0, n0, e1, n1 = flight.reference.extent()
    box = (max(box[0], e0), max(box[1], n0), min(box[2], e1), min(box[3], n1))
    flight.reference = crop_reference(flight.reference, box)


def footprint_window_m(flight) -> float:
    """Side (m) of a window that holds the rotated footprint moved by the prior offset."""
    rec = flight.records[0]
    cam = rec.camera
    diag = math.hypot(cam.width, cam.height) * max(r.altitude for r in flight.records) / cam.fx
    return diag + 2 * PRIOR_OFFSET_M + 4 * flight.reference.gsd


def reference_op_ms(frame_px: tuple[int, int], window_px: int, repeats: int = 30) -> float:
    """Bare OpenCV chain on a random image: blur + Canny of template and window + NCC."""
    rng = np.random.default_rng(0)
    win = (rng.random((window_px, window_px)) * 255).astype(np.uint8)
    win = cv2.GaussianBlur(win, (0, 0), 2.0)
    tw, th = frame_px
    tpl = win[:th, :tw].copy()

    def chain():
        a = cv2.Canny(cv2.GaussianBlur(tpl, (5, 5), 1.0), 50, 150)
        b = cv2.Canny(cv2.GaussianBlur(win, (5, 5), 1.0), 50, 150)
        cv2.matchTemplate(b, a, cv2.TM_CCOEFF_NORMED)

    chain()
    t0 = time.perf_counter()
    for _ in range(repeats):
        chain()
    return (time.perf_counter() - t0) / repeats * 1e3


def fly_configs(window: float) -> list[tuple[str, FlyConfig]]:
    """``mlauvv fly``'s defaults, and the same with the CV rows' window where the navigator
    still takes a fixed window (a navigator that sizes its own drops that row)."""
    out = [("fused (fly defaults)", FlyConfig())]
    nav = FlyConfig().navigator
    if "window_m" in {f.name for f in dataclasses.fields(nav)}:
        out.append(
            (
                "fused (window = CV's)",
                FlyConfig(navigator=dataclasses.replace(nav, window_m=window)),
            )
        )
    return out


def cv_heading_sigma(flight, forced: float | None) -> float:
    """The heading sigma the CV rows search with: ``forced``, else the render's stated heading
    prior error (its metadata; the synthetic flights use the overmap default's)."""
    if forced is not None:
        return float(forced)
    stated = flight.metadata.get("heading_prior_std_deg")
    return float(stated if stated is not None else make_overmap_config().heading_prior_std_deg)


def share_within(err: np.ndarray) -> float:
    err = np.asarray(err, float)
    return float(np.mean(np.where(np.isfinite(err), err, np.inf) <= WITHIN_M))


def run(args) -> None:
    cv2.setNumThreads(1)
    data = data_dir(args.data)
    fly_default = "none+canny+ncc"
    chooser = make_chooser(None)
    fly_default = getattr(chooser, "pipeline", fly_default)
    pipes = default_pipelines(fly_default) if not args.only else []
    if args.pipelines:
        pipes = expand_pipelines([*pipes, args.pipelines])
    pairs = [p.strip() for p in args.pairs.split(",") if p.strip()]
    unknown = [p for p in pairs if p not in PAIRS]
    if unknown:
        sys.exit(f"unknown pair {unknown[0]!r}; valid: {', '.join(PAIRS)}")
    if data is None or not (data / "naip").is_dir():
        skipped = [p for p in pairs if p.startswith("naip")]
        if skipped:
            print(f"NAIP data not found (--data / $MLAUVV_DATA): skipping {', '.join(skipped)}")
        pairs = [p for p in pairs if not p.startswith("naip")]
    seeds = [int(s) for s in args.seeds.split(",")]
    alts = [float(a) for a in args.altitudes.split(",")]
    print(
        f"{len(pipes)} pipelines; pairs {', '.join(pairs)}; altitudes {args.altitudes} m; "
        f"seeds {args.seeds}; {args.frames} frames each; prior {PRIOR_OFFSET_M:g} m off truth"
    )
    cv_hits: dict = defaultdict(list)  # (pipeline, column) -> per-flight shares
    runtime: dict = defaultdict(list)  # (pipeline, altitude) -> ms per fix
    ref_ms: dict = {}
    t_start = time.perf_counter()
    for alt in alts:
        probe = (
            naip_flight(data, "2010", "2020", alt, seeds[0], 2)
            if data and any(p.startswith("naip") for p in pairs)
            else None
        )
        if probe is not None:
            cam, g = probe.records[0].camera, probe.reference.gsd
            fp = (round(cam.width * alt / cam.fx / g), round(cam.height * alt / cam.fy / g))
            ref_ms[alt] = reference_op_ms(fp, round(footprint_window_m(probe) / g))
        for pair in pairs:
            col = f"{pair} {alt:g}m"
            for seed in seeds:
                t0 = time.perf_counter()
                if pair == "synthetic":
                    flight = synthetic_flight(alt, seed, args.frames)
                else:
                    _, a, b = pair.split("-")
                    flight = naip_flight(data, a, b, alt, seed, args.frames)
                window = args.window_m or footprint_window_m(flight)
                sigma_h = cv_heading_sigma(flight, args.cv_heading_sigma)
                if pair == "synthetic":
                    corridor(flight, window)
                table = evaluate_flight(
                    flight,
                    pipes,
                    prior_offset_m=PRIOR_OFFSET_M,
                    seed=seed,
                    window_m=window,
                    heading_sigma_deg=sigma_h,
                    n_workers=1,
                    frames=range(0, len(flight), args.cv_stride),
                )
                for p in pipes:
                    sel = table["pipeline"] == p
                    err = np.where(table["valid"][sel], table["error_m"][sel], np.nan)
                    cv_hits[(p, col)].append(share_within(err))
                    if pair.startswith("naip"):
                        runtime[(p, alt)].append(float(np.nanmean(table["runtime_ms"][sel])))
                for label, cfg in fly_configs(window):
                    res = run_fly(flight, chooser, cfg)
                    a = res.log.arrays()
                    cv_hits[(label, col)].append(
                        share_within(np.hypot(*(a["estimate"] - a["truth"]).T))
                    )
                    if label == "fused (fly defaults)":
                        vo = np.hypot(*(a["vo"] - a["truth"]).T)
                        cv_hits[("  VO alone (fly)", col)].append(share_within(vo))
                        fix = np.hypot(*(a["fix"] - a["truth"]).T)
                        cv_hits[("  fixes within 15 m (fly)", col)].append(share_within(fix))
                        valid = np.mean([m.valid for m in res.log.fixes])
                        cv_hits[("  frames with a fix (fly)", col)].append(float(valid))
                print(
                    f"  {col} seed {seed}: {time.perf_counter() - t0:.1f} s "
                    f"(window {window:.0f} m, CV heading sigma {sigma_h:g} deg)",
                    flush=True,
                )
    cols = list(dict.fromkeys(c for (_, c) in cv_hits))
    flown = [label for label, _ in fly_configs(1.0)]
    rows = [
        *pipes,
        flown[0],
        "  VO alone (fly)",
        "  fixes within 15 m (fly)",
        "  frames with a fix (fly)",
        *flown[1:],
    ]
    searched = (
        "the renders' stated error"
        if args.cv_heading_sigma is None
        else f"sigma {args.cv_heading_sigma:g} deg"
    )
    print(
        f"\nshare of frames within {WITHIN_M:g} m (%), mean over seeds {args.seeds}, "
        f"{args.frames} frames each; CV rows: evaluate_flight on every {args.cv_stride}th "
        f"frame, headings searched within 3 sigma ({searched}) of the prior; "
        f"fused rows: run_fly over all frames, chooser {fly_default}"
    )
    w = max(len(r) for r in rows) + 1
    cw = max(9, *(len(c) + 1 for c in cols))
    print(f"{'pipeline':<{w}}" + "".join(f"{c:>{cw}}" for c in cols))
    for r in rows:
        vals = [cv_hits.get((r, c)) for c in cols]
        print(
            f"{r:<{w}}"
            + "".join(f"{100 * np.mean(v):>{cw}.0f}" if v else f"{'-':>{cw}}" for v in vals)
        )
    if ref_ms:
        print(
            "\nms per fix on NAIP / bare OpenCV chain (blur + Canny + matchTemplate) per altitude"
        )
        print(
            f"{'':<{w}}"
            + "".join(f"{f'{a:g}m: {ref_ms[a]:.2f} ms':>{22}}" for a in alts if a in ref_ms)
        )
        for p in pipes:
            vals = [
                f"{np.mean(runtime[(p, a)]):7.2f} ms {np.mean(runtime[(p, a)]) / ref_ms[a]:5.1f}x"
                for a in alts
                if runtime.get((p, a))
            ]
            print(f"{p:<{w}}" + "".join(f"{v:>22}" for v in vals))
    print(f"\ntotal {time.perf_counter() - t_start:.0f} s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1,2")
    ap.add_argument("--altitudes", default="300,600,1000")
    ap.add_argument("--frames", type=int, default=150)
    ap.add_argument("--cv-stride", type=int, default=5, help="evaluate every k-th frame")
    ap.add_argument("--pairs", default=",".join(PAIRS))
    ap.add_argument("-p", "--pipelines", default="", help="more pipelines or presets")
    ap.add_argument("--only", action="store_true", help="only the -p pipelines")
    ap.add_argument("--window-m", type=float, default=None, help="CV search window (m)")
    ap.add_argument(
        "--cv-heading-sigma",
        type=float,
        default=None,
        help="heading sigma (deg) of the CV rows' fixes (default: the render's stated error)",
    )
    ap.add_argument("--data", default=None, help="data folder holding naip/")
    ap.add_argument("--long", action="store_true", help="seeds 1,2,3 and CV on every frame")
    args = ap.parse_args()
    if args.long:
        args.seeds, args.cv_stride = "1,2,3", 1
    run(args)


if __name__ == "__main__":
    main()
