"""The paper's landing-area tracker: a KNN classifier of byte-wide neurons.

Each neuron stores one ``vector_bytes`` feature vector of uint8 (8 neurons of 128 bytes by
default, as on the paper's FPGA). Distances are integers (fixed point): the absolute norm
``sum |a - b|`` or the Euclidean norm with an integer square root. A pattern is accepted when
its nearest neuron lies within the acceptance threshold; learning is incremental (a new pattern
is stored when it is accepted but farther than ``learn_fraction`` of the threshold, replacing
the least recently matched neuron when all are used).

A box's feature vector is a ``g x g`` grid of mean intensities and a ``g x g`` grid of mean
gradient magnitudes (``2 g^2 = vector_bytes``), each standardised to bytes (128 +- 40 per
standard deviation), so that brightness and contrast changes cancel. Grids of every candidate
box come from integral images in one vectorised step.

Tracking: candidate boxes around the previous one (shifts on a grid, a few scales, then a finer
pass around the best) are classified; the nearest accepted one is the new box. When the box
grows past ``max_box_fraction`` of the image, it is replaced by a smaller box at its centre
(``shrink`` times the size) and the neurons relearn it, as the paper does near the ground. The
same happens when the next box, predicted from the last frame's motion and growth, would come
within ``edge_margin`` of its size to the image border (an extension: a box leaving the image
cannot be scored).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from mlauvv.errors import ConfigError, InputError
from mlauvv.framework.core.base import Algorithm
from mlauvv.framework.core.types import as_gray
from mlauvv.plugins.landing.stereo import Box, check_box

NORMS = ("l1", "l2")


class KnnNeurons:
    """``n_neurons`` x ``vector_bytes`` uint8 memory with integer distances (the classifier)."""

    def __init__(self, n_neurons: int, vector_bytes: int, norm: str):
        if norm not in NORMS:
            raise ConfigError(f"landing tracker: norm must be one of {NORMS}, got {norm!r}")
        self.norm = norm
        self.memory = np.zeros((n_neurons, vector_bytes), np.uint8)
        self.used = np.zeros(n_neurons, bool)
        self.last_hit = np.zeros(n_neurons, np.int64)
        self.view_scale = np.ones(n_neurons)
        """Size of each stored view relative to the tracked box (a 0.92 view is 8 % smaller)."""
        self.clock = 0

    def distances(self, vectors: np.ndarray) -> np.ndarray:
        """Int64 (m, n_used) distances of uint8 (m, L) vectors to the used neurons."""
        diff = vectors[:, None, :].astype(np.int32) - self.memory[self.used][None].astype(np.int32)
        if self.norm == "l1":
            return np.abs(diff).sum(axis=2, dtype=np.int64)
        sq = (diff * diff).sum(axis=2, dtype=np.int64)
        root = np.floor(np.sqrt(sq.astype(np.float64))).astype(np.int64)
        # Integer square root: correct the float estimate by one where it rounded wrongly.
        root -= (root * root > sq).astype(np.int64)
        root += ((root + 1) * (root + 1) <= sq).astype(np.int64)
        return root

    def nearest(self, vectors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(distance int64 (m,), neuron index (m,))``; distance is huge with no neurons."""
        if not self.used.any():
            return np.full(len(vectors), np.iinfo(np.int64).max), np.full(len(vectors), -1)
        dist = self.distances(vectors)
        k = np.argmin(dist, axis=1)
        return dist[np.arange(len(vectors)), k], np.flatnonzero(self.used)[k]

    def touch(self, neuron: int) -> None:
        self.clock += 1
        self.last_hit[neuron] = self.clock

    def learn(self, vector: np.ndarray, scale: float = 1.0) -> int:
        """Store ``vector`` (a view ``scale`` times the tracked box) in a free neuron, else over
        the least recently matched one."""
        free = np.flatnonzero(~self.used)
        k = int(free[0]) if len(free) else int(np.argmin(self.last_hit))
        self.memory[k] = vector
        self.view_scale[k] = scale
        self.used[k] = True
        self.touch(k)
        return k

    def clear(self) -> None:
        self.used[:] = False
        self.last_hit[:] = 0
        self.view_scale[:] = 1.0


def _standardise(block: np.ndarray) -> np.ndarray:
    mu = block.mean(axis=1, keepdims=True)
    sd = block.std(axis=1, keepdims=True)
    return np.clip(np.rint(128 + 40 * (block - mu) / (sd + 1.0)), 0, 255).astype(np.uint8)


class BoxFeatures:
    """Integral images of one frame, giving the byte vectors of many boxes at once."""

    def __init__(self, gray: np.ndarray, grid: int):
        self.grid = grid
        self.shape = gray.shape
        f = gray.astype(np.float32)
        mag = cv2.magnitude(cv2.Sobel(f, cv2.CV_32F, 1, 0), cv2.Sobel(f, cv2.CV_32F, 0, 1))
        self.ii = cv2.integral(f, sdepth=cv2.CV_64F)
        self.ig = cv2.integral(mag, sdepth=cv2.CV_64F)

    def vectors(self, boxes: np.ndarray) -> np.ndarray:
        """Uint8 (m, 2 g^2) vectors of int boxes (m, 4), each wholly inside the image."""
        g = self.grid
        b = boxes.astype(np.float64)
        t = np.linspace(0.0, 1.0, g + 1)
        xe = np.rint(b[:, :1] + b[:, 2:3] * t).astype(int)  # (m, g+1)
        ye = np.rint(b[:, 1:2] + b[:, 3:4] * t).astype(int)
        area = np.maximum(np.diff(ye, axis=1)[:, :, None] * np.diff(xe, axis=1)[:, None, :], 1)
        out = []
        for ii in (self.ii, self.ig):
            c = ii[ye[:, :, None], xe[:, None, :]]  # (m, g+1, g+1) corner sums
            s = c[:, 1:, 1:] - c[:, :-1, 1:] - c[:, 1:, :-1] + c[:, :-1, :-1]
            out.append(_standardise((s / area).reshape(len(b), g * g)))
        return np.concatenate(out, axis=1)


@dataclass(frozen=True)
class TrackResult:
    """One tracking step: the ``box`` (x, y, w, h) now held, whether the classifier accepted it
    (``accepted``), its integer ``distance`` and the ``threshold``, ``recentred`` when the box was
    replaced by a smaller centred one, ``learned`` when a neuron was (re)written."""

    box: Box
    accepted: bool
    distance: int
    threshold: int
    recentred: bool = False
    learned: bool = False
    reason: str = ""


class KnnTracker(Algorithm):
    """Landing-box tracker on the paper's byte-wide KNN neurons (8 x 128 bytes by default)."""

    def __init__(
        self,
        *,
        n_neurons: int = 8,
        vector_bytes: int = 128,
        norm: str = "l1",
        threshold: float = 18.0,
        learn_fraction: float = 0.5,
        search_radius: float = 0.25,
        scales: tuple[float, ...] = (0.92, 0.96, 1.0, 1.04, 1.08),
        max_box_fraction: float = 0.5,
        shrink: float = 0.5,
        min_box: int = 16,
        edge_margin: float = 0.05,
    ) -> None:
        self.n_neurons = n_neurons
        self.vector_bytes = vector_bytes
        self.norm = norm
        self.threshold = threshold
        self.learn_fraction = learn_fraction
        self.search_radius = search_radius
        self.scales = scales
        self.max_box_fraction = max_box_fraction
        self.shrink = shrink
        self.min_box = min_box
        self.edge_margin = edge_margin

    def _grid(self) -> int:
        g = math.isqrt(max(int(self.vector_bytes) // 2, 0))
        if self.vector_bytes < 8 or 2 * g * g != self.vector_bytes:
            raise ConfigError(
                f"landing tracker: vector_bytes must be 2 g^2 for a g x g grid (8, 32, 72, 128, "
                f"200, 288, 512, ...), got {self.vector_bytes!r}"
            )
        if self.n_neurons < 1:
            raise ConfigError(f"landing tracker: n_neurons must be >= 1, got {self.n_neurons!r}")
        return g

    def threshold_units(self) -> int:
        """The acceptance threshold in the integer distance units of the chosen norm."""
        per_byte = float(self.threshold)
        n = self.vector_bytes
        return int(per_byte * n) if self.norm == "l1" else int(per_byte * math.sqrt(n))

    @property
    def box_(self) -> Box:
        return self._box

    def start(self, image: np.ndarray, box: Box) -> TrackResult:
        """Learn the landing box in ``image`` (and slightly shifted/scaled copies of it)."""
        gray = as_gray(image, name="tracker image")
        box, inside = check_box(box, gray.shape)
        if not inside:
            raise InputError(
                f"tracker: initial box {box} leaves the {gray.shape[1]}x{gray.shape[0]} image"
            )
        g = self._grid()
        self.neurons_ = KnnNeurons(self.n_neurons, self.vector_bytes, self.norm)
        self._box = box
        self._last_full: Box | None = None
        self._learn_around(BoxFeatures(gray, g), box)
        return TrackResult(box, True, 0, self.threshold_units(), learned=True)

    def _learn_around(self, feats: BoxFeatures, box: Box) -> None:
        # Scaled views only, symmetric about the centre: shifted views would let a shifted box
        # match exactly and the track drift by that shift. Half the neurons stay free for the
        # incremental learning during the descent.
        # Each neuron remembers its view's scale, so a match on a smaller view still gives the
        # size of the tracked box (otherwise the views would make the scale unobservable).
        scales = np.array((1.0, 0.96, 1.04, 0.92)[: max(1, self.n_neurons // 2)])
        cands = np.array([scaled_box(box, s) for s in scales])
        ok = inside_boxes(cands, feats.shape, mask=True)
        if not ok.any():
            cands, scales, ok = np.array([box]), np.ones(1), np.ones(1, bool)
        for v, s in zip(feats.vectors(cands[ok]), scales[ok], strict=True):
            self.neurons_.learn(v, float(s))

    def track(
        self, image: np.ndarray, box: Box | None = None, *, scale_hint: float | None = None
    ) -> TrackResult:
        """Follow the box into ``image``; with ``box`` given, (re)start on it instead.

        ``scale_hint`` is the expected growth of the box since the last frame (e.g. the ratio of
        the previous to the current height prior); the search scales are centred on it.
        """
        if box is not None:
            return self.start(image, box)
        if not hasattr(self, "neurons_"):
            raise InputError("tracker: call track(image, box) or start() with a first box")
        gray = as_gray(image, name="tracker image")
        feats = BoxFeatures(gray, self._grid())
        thr = self.threshold_units()
        prior = self._box
        if scale_hint is not None:
            if not (math.isfinite(scale_hint) and 0.2 < scale_hint < 5):
                raise InputError(f"tracker: scale_hint must be in (0.2, 5), got {scale_hint!r}")
            x, y, w, h = prior
            nw, nh = max(2, round(w * scale_hint)), max(2, round(h * scale_hint))
            prior = (x + (w - nw) // 2, y + (h - nh) // 2, nw, nh)
        best, dist, neuron = self._search(feats, prior, self.search_radius)
        if best is None:
            return TrackResult(
                self._box, False, -1, thr, reason="every candidate box leaves the image"
            )
        if dist > thr:
            # Lost: keep the last box; a wider search may find it again next frame.
            wide, wdist, wneuron = self._search(feats, prior, 2 * self.search_radius)
            if wide is None or wdist > thr:
                return TrackResult(
                    self._box,
                    False,
                    int(dist),
                    thr,
                    reason="no candidate within the acceptance threshold",
                )
            best, dist, neuron = wide, wdist, wneuron
        self.neurons_.touch(int(neuron))
        view = float(self.neurons_.view_scale[neuron])
        learned = False
        if dist > self.learn_fraction * thr:
            self.neurons_.learn(feats.vectors(np.array([best]))[0], view)
            learned = True
        # The box the matched view stands for; it may reach past the border, so it is clipped
        # only after the re-centring test (clipping first would shift the centre).
        full = scaled_box(best, 1.0 / view)
        self._box = clip_box(full, gray.shape)
        recentred = False
        limit = self.max_box_fraction * min(gray.shape)
        # If the next frame's box (this one moved and grown as since the last frame) would
        # reach the border, no candidate there could be scored: re-centre early, as for a box
        # that grew too large.
        gap = _predicted_gap(full, self._last_full, gray.shape)
        near_edge = gap < self.edge_margin * max(full[2], full[3])
        near_edge &= min(full[2], full[3]) * self.shrink >= self.min_box
        self._last_full = full
        if max(full[2], full[3]) > limit or near_edge:
            small = scaled_box(full, self.shrink)
            small = (small[0], small[1], max(self.min_box, small[2]), max(self.min_box, small[3]))
            self._box = clip_box(small, gray.shape)
            self._last_full = None
            self.neurons_.clear()
            self._learn_around(feats, self._box)
            recentred = learned = True
        return TrackResult(self._box, True, int(dist), thr, recentred=recentred, learned=learned)

    def _search(self, feats: BoxFeatures, box: Box, radius: float):
        x, y, w, h = box
        best, best_d, best_n = None, 0, -1
        for step_div, span in ((8, radius), (32, 1.5 / 8)):
            if best is not None:
                x, y, w, h = best
            step = max(1, round(w / step_div))
            r = max(1, round(span * w / step)) if step_div == 8 else 4
            offs = np.arange(-r, r + 1) * step
            scales = np.asarray(self.scales if step_div == 8 else (0.98, 1.0, 1.02), float)
            nw = np.maximum(2, np.rint(w * scales)).astype(int)
            nh = np.maximum(2, np.rint(h * scales)).astype(int)
            ox, oy, si = (
                g.ravel() for g in np.meshgrid(offs, offs, np.arange(len(scales)), indexing="ij")
            )
            cands = np.column_stack(
                [x + ox + (w - nw[si]) // 2, y + oy + (h - nh[si]) // 2, nw[si], nh[si]]
            )
            cands = inside_boxes(cands, feats.shape)
            if len(cands) == 0:
                return best, best_d, best_n
            d, n = self.neurons_.nearest(feats.vectors(cands))
            k = int(np.argmin(d))
            best, best_d, best_n = tuple(int(v) for v in cands[k]), int(d[k]), int(n[k])
        return best, best_d, best_n

    def classify(self, image: np.ndarray, boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(distance int64 (m,), accepted bool (m,))`` of boxes (m, 4) inside ``image``."""
        gray = as_gray(image, name="tracker image")
        boxes = np.asarray(boxes, dtype=int).reshape(-1, 4)
        if len(inside_boxes(boxes, gray.shape)) != len(boxes):
            raise InputError("tracker.classify: every box must lie inside the image")
        d, _ = self.neurons_.nearest(BoxFeatures(gray, self._grid()).vectors(boxes))
        return d, d <= self.threshold_units()


def _predicted_gap(box, last, shape: tuple[int, int]) -> float:
    """Pixels between the border and ``box`` moved and grown once more as since ``last``
    (negative: it would leave the image); without ``last``, the gap of ``box`` itself."""
    x, y, w, h = box
    cx, cy = x + w / 2, y + h / 2
    if last is not None and last[2] > 0:
        g = w / last[2]
        cx, cy = cx + (cx - last[0] - last[2] / 2), cy + (cy - last[1] - last[3] / 2)
        w, h = w * g, h * g
    return min(cx - w / 2, cy - h / 2, shape[1] - cx - w / 2, shape[0] - cy - h / 2)


def scaled_box(box, s: float) -> Box:
    """``box`` scaled by ``s`` about its centre (at least 2 px a side)."""
    x, y, w, h = box
    nw, nh = max(2, round(w * s)), max(2, round(h * s))
    return (round(x + w / 2 - nw / 2), round(y + h / 2 - nh / 2), nw, nh)


def clip_box(box, shape: tuple[int, int]) -> Box:
    """The part of ``box`` inside an image of ``shape`` (H, W)."""
    x0, y0 = max(0, box[0]), max(0, box[1])
    x1, y1 = min(shape[1], box[0] + box[2]), min(shape[0], box[1] + box[3])
    return (int(x0), int(y0), int(max(2, x1 - x0)), int(max(2, y1 - y0)))


def inside_boxes(boxes: np.ndarray, shape: tuple[int, int], *, mask: bool = False) -> np.ndarray:
    """The boxes (m, 4) wholly inside an image of ``shape``; with ``mask``, the bool mask."""
    boxes = np.asarray(boxes).reshape(-1, 4)
    if len(boxes) == 0:
        return np.zeros(0, bool) if mask else boxes
    ok = (boxes[:, 0] >= 0) & (boxes[:, 1] >= 0) & (boxes[:, 2] >= 2) & (boxes[:, 3] >= 2)
    ok &= (boxes[:, 0] + boxes[:, 2] <= shape[1]) & (boxes[:, 1] + boxes[:, 3] <= shape[0])
    return ok if mask else boxes[ok]
