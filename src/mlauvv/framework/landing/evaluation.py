"""The tracker on a synthetic descent: tracking success and the paper's matching study.

The paper learns 8 neurons on the landing area, presents 5000 patterns and reports matching
efficiency (share of landing-area patterns accepted: 3478 / 5000 = 71 %) and the false
acceptance rate (share of other patterns accepted: 8 %). Here the patterns come from a descent:
after the tracker has handled frame ``i`` (with its incremental learning), ``positives`` boxes
jittered around the true landing box (shift up to ``jitter`` of its side, scale 1 +- jitter)
and ``negatives`` boxes of the same size elsewhere (IoU < 0.1 with it) are classified by the
current neurons. The true landing box is the projection of the ground square the tracker holds:
the pad centre square of ``side`` m, halved whenever the tracker re-centres a smaller box.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from mlauvv.datasets.synthetic_stereo import StereoDescent, target_box_in_view
from mlauvv.framework.core.stereo_geometry import attitude_matrix
from mlauvv.plugins.landing.distance import iou as iou  # re-exported
from mlauvv.plugins.landing.stereo import Box
from mlauvv.plugins.landing.tracker import KnnTracker, TrackResult, inside_boxes


@dataclass
class TrackingRun:
    """Per frame: the tracker's result, the true box, IoU and success (accepted, IoU >= 0.5)."""

    results: list[TrackResult] = field(default_factory=list)
    truth: list[Box] = field(default_factory=list)
    iou: list[float] = field(default_factory=list)
    success: list[bool] = field(default_factory=list)
    pos_distances: list[np.ndarray] = field(default_factory=list)
    neg_distances: list[np.ndarray] = field(default_factory=list)
    threshold: int = 0

    @property
    def success_rate(self) -> float:
        return float(np.mean(self.success[1:])) if len(self.success) > 1 else math.nan

    def matching(self, threshold: int | None = None) -> tuple[float, float, int, int]:
        """``(efficiency, FAR, n_positive_patterns, n_negative_patterns)`` at ``threshold``."""
        thr = self.threshold if threshold is None else threshold
        pos = np.concatenate(self.pos_distances) if self.pos_distances else np.zeros(0)
        neg = np.concatenate(self.neg_distances) if self.neg_distances else np.zeros(0)
        eff = float((pos <= thr).mean()) if len(pos) else math.nan
        far = float((neg <= thr).mean()) if len(neg) else math.nan
        return eff, far, len(pos), len(neg)


def true_box(frame, scene, side_m: float) -> tuple[Box, bool]:
    """Image box of the pad-centred ground square of ``side_m`` m, and whether it is inside."""
    return target_box_in_view(
        scene, side_m, frame.camera, frame.centre, attitude_matrix(*frame.attitude)
    )


def _patterns(rng, truth: Box, shape, n_pos: int, n_neg: int, jitter: float):
    x, y, w, h = truth
    hh, ww = shape
    s = rng.uniform(1 - jitter, 1 + jitter, n_pos)
    pw, ph = np.maximum(4, np.rint(w * s)).astype(int), np.maximum(4, np.rint(h * s)).astype(int)
    cx = x + w / 2 + rng.uniform(-jitter, jitter, n_pos) * w
    cy = y + h / 2 + rng.uniform(-jitter, jitter, n_pos) * h
    pos = np.column_stack([np.rint(cx - pw / 2), np.rint(cy - ph / 2), pw, ph]).astype(int)
    neg: list[tuple[int, int, int, int]] = []
    for _ in range(50 * n_neg):
        if len(neg) == n_neg or ww <= w or hh <= h:
            break
        b = (int(rng.integers(0, ww - w)), int(rng.integers(0, hh - h)), w, h)
        if iou(b, truth) < 0.1:
            neg.append(b)
    return pos, np.array(neg, dtype=int).reshape(-1, 4)


def run_tracker(
    descent: StereoDescent | Sequence,
    tracker: KnnTracker,
    *,
    rng: np.random.Generator,
    start_fraction: float = 0.5,
    positives: int = 60,
    negatives: int = 60,
    jitter: float = 0.1,
) -> TrackingRun:
    """Track the pad centre through ``descent`` and run the matching study on every frame.

    The tracker starts on the square of ``start_fraction`` times the pad side at the pad
    centre in frame 0 (which must show it whole); frames whose true box leaves the image add
    no patterns. ``scale_hint`` comes from the frames' true heights (the VO's job on a UAV).
    """
    scene = descent.scene
    side = start_fraction * scene.pad_size
    run = TrackingRun(threshold=tracker.threshold_units())
    prev_h = None
    for i, f in enumerate(descent):
        truth, inside = true_box(f, scene, side)
        if i == 0:
            res = tracker.start(f.left, truth)
        else:
            res = tracker.track(f.left, scale_hint=prev_h / f.target_height)
            if res.recentred:
                side *= tracker.shrink
                truth, inside = true_box(f, scene, side)
        prev_h = f.target_height
        run.results.append(res)
        run.truth.append(truth)
        ov = iou(res.box, truth)
        run.iou.append(ov)
        run.success.append(bool(res.accepted and ov >= 0.5))
        if i > 0 and inside:
            pos, neg = _patterns(rng, truth, f.left.shape, positives, negatives, jitter)
            pos, neg = inside_boxes(pos, f.left.shape), inside_boxes(neg, f.left.shape)
            if len(pos):
                run.pos_distances.append(tracker.classify(f.left, pos)[0])
            if len(neg):
                run.neg_distances.append(tracker.classify(f.left, neg)[0])
    return run
