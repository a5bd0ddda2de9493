"""One landing run: choose a box, track it, measure the distance to it, log everything.

Per frame: the stereo estimate on the previous box gives the current height, whose ratio to the
previous one is the tracker's scale hint (on a UAV this would come from VO or the altimeter);
the tracker moves the box; the estimate on the new box is the frame's distance, horizontal
displacement and plane. Frame 0 chooses the box: the best safe-area candidate (``box="safe"``),
or the pad's centre square of a synthetic scene (``box="target"``), or the central third of the
image when tracking is off (motion-stereo pairs, seconds apart).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mlauvv.errors import ConfigError, DataError
from mlauvv.framework.core.registry import registries
from mlauvv.framework.core.safeio import interrupt_signal
from mlauvv.framework.core.stereo_geometry import StereoRig
from mlauvv.framework.landing.evaluation import iou
from mlauvv.framework.landing.sequence import finite_or_none
from mlauvv.framework.runlog.landing_topics import (
    DISTANCE,
    RUN_FORMAT,
    RUN_VERSION,
    SAFE_AREAS,
    TRACK,
)

BOX_CHOICES = ("auto", "safe", "target", "centre")


@dataclass
class LandingConfig:
    estimator: str = "zncc"
    estimator_params: dict[str, Any] = field(default_factory=dict)
    tracker: str = "knn"
    tracker_params: dict[str, Any] = field(default_factory=dict)
    safe_area: str = "safe-area"
    safe_params: dict[str, Any] = field(default_factory=dict)
    box: str = "auto"
    track: bool = True


@dataclass
class LandingRun:
    rows: list[dict[str, Any]] = field(default_factory=list)
    summary: dict[str, Any] = field(default_factory=dict)
    interrupted: int | None = None
    """The signal that stopped the run after a complete frame (None: it ran to the end)."""
    out: Path | None = None
    """Where the log was kept (beside ``out`` when an interrupted run would replace a file)."""


class _NoLog:
    """Stands in for the writer when no file is asked for."""

    def put(self, *a, **k) -> None: ...

    def frame(self, *a, **k) -> None: ...


def _box_list(b) -> list[int] | None:
    return None if b is None else [int(v) for v in b]


def _central_box(cam, fraction: float = 1 / 3):
    w, h = round(cam.width * fraction), round(cam.height * fraction)
    return ((cam.width - w) // 2, (cam.height - h) // 2, w, h)


def land(
    sequence,
    config: LandingConfig,
    *,
    out: Path | None = None,
    on_row: Callable[[dict[str, Any]], None] | None = None,
) -> LandingRun:
    """Run ``config`` over ``sequence``; log to ``out`` (MCAP) when given."""
    if config.box not in BOX_CHOICES:
        raise ConfigError(f"land: box must be one of {BOX_CHOICES}, got {config.box!r}")
    has_scene = getattr(sequence, "has_scene", False)
    box_mode = config.box
    if box_mode == "auto":
        box_mode = "target" if has_scene else "centre"
    if box_mode == "target" and not has_scene:
        raise ConfigError("land: box='target' needs a synthetic sequence (a known landing pad)")
    reg = registries().landing
    params = {**getattr(sequence, "estimator_defaults", {}), **config.estimator_params}
    estimator = reg.create(config.estimator, **params)
    tracker = reg.create(config.tracker, **config.tracker_params) if config.track else None
    from mlauvv.framework.runlog.landing_writer import LandingWriter

    writer = LandingWriter(Path(out)) if out is not None else None
    with writer if writer is not None else contextlib.nullcontext():
        log = writer if writer is not None else _NoLog()
        run = _land(sequence, config, log, estimator, tracker, reg, box_mode, has_scene, on_row)
        if writer is not None:
            writer.finish(
                {
                    "format": RUN_FORMAT,
                    "version": str(RUN_VERSION),
                    "sequence": json.dumps(getattr(sequence, "config", {"name": str(sequence)})),
                    "config": json.dumps(
                        {
                            "estimator": config.estimator,
                            "estimator_params": estimator.get_params(),
                            "tracker": config.tracker if tracker is not None else None,
                            "tracker_params": tracker.get_params() if tracker is not None else None,
                            "box": config.box,
                        }
                    ),
                    "summary": json.dumps(run.summary),
                }
            )
    run.interrupted = interrupt_signal()
    run.out = writer.kept if writer is not None else None
    return run


def _land(sequence, config, log, estimator, tracker, reg, box_mode, has_scene, on_row):
    run = LandingRun()
    box = anchor = None
    prev_height = prior = None
    last_d: list[float] = []
    candidates: list = []
    for frame in sequence:
        rig = StereoRig(frame.camera, frame.baseline)
        kw = {"rig": rig, "attitude": frame.attitude}
        track_msg = None
        first = box is None
        if box is None:
            box, candidates = _first_box(sequence, frame, box_mode, config, reg, rig, log)
            if tracker is not None:
                track_msg = tracker.track(frame.left, box)
            if has_scene:
                anchor = sequence.anchor(frame, box)
        elif tracker is not None:
            # Height now, on the previous box: the tracker's expected growth.
            pre = estimator.estimate(frame.left, frame.right, box=box, disparity_prior=prior, **kw)
            hint = prev_height / pre.height_m if pre.valid and prev_height else None
            if hint is not None and not 0.5 < hint < 2.0:
                hint = None
            track_msg = tracker.track(frame.left, scale_hint=hint)
            if track_msg.recentred and anchor is not None:
                anchor = dataclasses.replace(anchor, side_m=anchor.side_m * tracker.shrink)
            box = track_msg.box
        est = estimator.estimate(frame.left, frame.right, box=box, disparity_prior=prior, **kw)
        if not est.valid and prior is not None:
            # The narrow box may have missed a fast approach: search wide once more.
            est = estimator.estimate(frame.left, frame.right, box=box, **kw)
        if est.valid:
            prev_height = est.height_m
            last_d = [
                *last_d[-1:],
                est.plane.disparity_at(box[0] + box[2] / 2, box[1] + box[3] / 2),
            ]
            # Constant approach rate: the next disparity grows by the last ratio.
            ratio = last_d[-1] / last_d[0] if last_d[0] > 0 else 1.0
            prior = last_d[-1] * min(max(ratio, 0.8), 1.25)
        else:
            prior, last_d = None, []
        row = _row(sequence, frame, box, est, track_msg, anchor)
        run.rows.append(row)
        log.put(DISTANCE, frame.timestamp, row["distance"])
        t = row["track"]
        if t is not None:
            log.put(TRACK, frame.timestamp, t)
        d = row["distance"]
        log.frame(
            frame.timestamp,
            frame.left,
            box=box,
            accepted=None if t is None else t["accepted"],
            truth_box=None if t is None else t["truth_box"],
            candidates=[c["box"] for c in candidates[:5]] if first else (),
            chosen=box if first else None,
            text=f"range {d['range_m']:.2f} m" if d["range_m"] is not None else "no range",
        )
        if on_row is not None:
            on_row(row)
        if interrupt_signal() is not None:
            break  # SIGINT/SIGTERM: this frame is logged; the writer keeps the file readable
    if not run.rows:
        skipped = getattr(sequence, "skipped", None) or []
        why = (
            f"; {len(skipped)} pair(s) skipped, first: {skipped[0][0]}: {skipped[0][1]}"
            if skipped
            else ""
        )
        raise DataError(
            f"landing on {getattr(sequence, 'name', sequence)}: no frame to land on{why}"
        )
    run.summary = summarise(run.rows)
    return run


def _first_box(sequence, frame, mode, config, reg, rig, log):
    """The box to track. Safe areas are detected (and logged) except in ``centre`` mode; ``target`` then
    takes the pad's centre square, as the paper assumes a detected area handed to the tracker."""
    if mode == "centre":
        return _central_box(frame.camera), []
    det = reg.create(config.safe_area, **config.safe_params)
    found = det.detect(frame.left, frame.right, rig=rig, attitude=frame.attitude)
    if mode == "target":
        chosen, inside = sequence.target_box(frame)
        if not inside:
            raise ConfigError(f"land: the target square leaves frame {frame.index}; start higher")
    elif mode == "safe" and found:
        chosen = found[0].box
    else:
        chosen = _central_box(frame.camera)
    cands = []
    for c in found:
        x, y, w, h = c.box
        safe = getattr(frame, "safe", None)
        truly = None if safe is None else bool(safe[y + h // 2, x + w // 2])
        cands.append(
            {
                "box": list(c.box),
                "score": c.score,
                "residual_m": c.residual_m,
                "slope_deg": c.slope_deg,
                "truly_safe": truly,
            }
        )
    log.put(
        SAFE_AREAS,
        frame.timestamp,
        {"frame": frame.index, "candidates": cands, "chosen": list(chosen)},
    )
    return chosen, cands


def _row(sequence, frame, box, est, res, anchor) -> dict[str, Any]:
    truth = sequence.truth(frame, box)
    f = finite_or_none
    d = {
        "frame": int(frame.index),
        "source": est.source,
        "valid": bool(est.valid),
        "reason": est.reason,
        "box": _box_list(box),
        "baseline_m": float(frame.baseline),
        "ed_m": f(est.ed_m),
        "range_m": f(est.range_m),
        "height_m": f(est.height_m),
        "horizontal_m": f(est.horizontal_m),
        "offset_m": [f(est.offset_m[0]), f(est.offset_m[1])] if est.valid else None,
        "slope_deg": f(est.slope_deg),
        "n_keypoints": int(est.matches.n_keypoints) if est.matches is not None else 0,
        "n_inliers": int(est.n_inliers),
        "timings_ms": {k: float(v) for k, v in est.timings_ms.items()},
        "truth_range_m": None,
        "truth_height_m": None,
        "truth_offset_m": None,
        "range_error_m": None,
        "height_error_m": None,
        "displacement_error_m": None,
    }
    if truth is not None:
        d["truth_range_m"] = f(truth.get("range"))
        d["truth_height_m"] = f(truth.get("height"))
        if truth.get("east") is not None:
            d["truth_offset_m"] = [f(truth["east"]), f(truth["north"])]
        if est.valid:
            if d["truth_range_m"] is not None:
                d["range_error_m"] = est.range_m - truth["range"]
            if d["truth_height_m"] is not None:
                d["height_error_m"] = est.height_m - truth["height"]
            if d["truth_offset_m"] is not None:
                d["displacement_error_m"] = float(
                    math.hypot(est.offset_m[0] - truth["east"], est.offset_m[1] - truth["north"])
                )
    t = None
    if res is not None:
        t = {
            "frame": int(frame.index),
            "box": _box_list(res.box),
            "accepted": bool(res.accepted),
            "distance": int(res.distance),
            "threshold": int(res.threshold),
            "recentred": bool(res.recentred),
            "learned": bool(res.learned),
            "reason": res.reason,
            "truth_box": None,
            "iou": None,
            "success": None,
        }
        if anchor is not None:
            tb, _ = sequence.project(frame, anchor)
            ov = iou(res.box, tb)
            t.update(truth_box=list(tb), iou=ov, success=bool(res.accepted and ov >= 0.5))
    return {"distance": d, "track": t}


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Mean/RMS errors, valid share, tracking success over a run's rows (JSON-friendly)."""

    def col(key, sub="distance"):
        v = [r[sub][key] for r in rows if r[sub] is not None and r[sub].get(key) is not None]
        return np.asarray(v, dtype=float)

    rng_err, h_err, disp = col("range_error_m"), col("height_error_m"), col("displacement_error_m")
    rel = np.asarray(
        [
            abs(r["distance"]["range_error_m"]) / r["distance"]["truth_range_m"]
            for r in rows
            if r["distance"]["range_error_m"] is not None
        ],
        dtype=float,
    )
    succ = [
        r["track"]["success"] for r in rows[1:] if r["track"] and r["track"]["success"] is not None
    ]
    acc = [r["track"]["accepted"] for r in rows[1:] if r["track"]]
    stages: dict[str, list[float]] = {}
    for r in rows:
        for k, v in r["distance"]["timings_ms"].items():
            stages.setdefault(k, []).append(v)

    def stat(a, fn):
        return finite_or_none(fn(a)) if len(a) else None

    return {
        "frames": len(rows),
        "valid": int(sum(r["distance"]["valid"] for r in rows)),
        "mean_abs_range_error_m": stat(rng_err, lambda a: np.mean(np.abs(a))),
        "rms_range_error_m": stat(rng_err, lambda a: np.sqrt(np.mean(a**2))),
        "mean_rel_range_error": stat(rel, np.mean),
        "mean_abs_height_error_m": stat(h_err, lambda a: np.mean(np.abs(a))),
        "mean_displacement_error_m": stat(disp, np.mean),
        "tracking_success": float(np.mean(succ)) if succ else None,
        "tracking_accepted": float(np.mean(acc)) if acc else None,
        "mean_stage_ms": {k: float(np.mean(v)) for k, v in stages.items()},
    }
