"""The KNN landing-area tracker: byte-wide neurons, fixed-point distances, tracking, study."""

from __future__ import annotations

import math

import numpy as np
import pytest

from landing_helpers import small_descent, textured
from mlauvv.errors import ConfigError, InputError
from mlauvv.framework.landing.evaluation import iou, run_tracker
from mlauvv.plugins.landing import KnnTracker
from mlauvv.plugins.landing.tracker import BoxFeatures, KnnNeurons


def test_neuron_memory_is_8_by_128_bytes_by_default():
    t = KnnTracker()
    t.start(textured(), (100, 60, 80, 80))
    assert t.neurons_.memory.shape == (8, 128) and t.neurons_.memory.dtype == np.uint8
    # The start learns 4 scaled views of the box; 4 neurons stay free for incremental learning.
    assert t.neurons_.used.sum() == 4
    assert sorted(t.neurons_.view_scale[t.neurons_.used]) == [0.92, 0.96, 1.0, 1.04]


@pytest.mark.parametrize("norm", ["l1", "l2"])
def test_distances_are_exact_integers(norm, rng):
    nn = KnnNeurons(8, 128, norm)
    for v in rng.integers(0, 256, (8, 128), dtype=np.uint8):
        nn.learn(v)
    q = rng.integers(0, 256, (20, 128), dtype=np.uint8)
    d = nn.distances(q)
    assert d.dtype == np.int64
    diff = q[:, None, :].astype(int) - nn.memory[None].astype(int)
    if norm == "l1":
        expect = np.abs(diff).sum(axis=2)
    else:
        expect = np.array([[math.isqrt(int(x)) for x in row] for row in (diff**2).sum(axis=2)])
    np.testing.assert_array_equal(d, expect)


def test_l2_integer_root_is_exact_at_the_largest_distance():
    nn = KnnNeurons(1, 128, "l2")
    nn.learn(np.zeros(128, np.uint8))
    d = nn.distances(np.full((1, 128), 255, np.uint8))
    assert int(d[0, 0]) == math.isqrt(128 * 255 * 255)


def test_learning_fills_free_neurons_then_replaces_the_least_recently_matched():
    nn = KnnNeurons(3, 8, "l1")
    vs = [np.full(8, v, np.uint8) for v in (10, 100, 200)]
    assert [nn.learn(v) for v in vs] == [0, 1, 2]
    nn.touch(0)  # neuron 1 is now the least recently matched
    assert nn.learn(np.full(8, 50, np.uint8)) == 1
    dist, which = nn.nearest(np.full((1, 8), 52, np.uint8))
    assert which[0] == 1 and dist[0] == 16


def test_box_vectors_ignore_brightness_and_contrast():
    img = textured(seed=8)
    brighter = np.clip(img.astype(float) * 0.7 + 40, 0, 255).astype(np.uint8)
    box = np.array([[60, 50, 96, 96]])
    a = BoxFeatures(img, 8).vectors(box)[0].astype(int)
    b = BoxFeatures(brighter, 8).vectors(box)[0].astype(int)
    assert np.abs(a - b).mean() < 2.0


def test_tracker_follows_a_shifted_texture():
    img = textured((240, 320), seed=9, sigma=3.0)
    t = KnnTracker()
    t.start(img, (120, 80, 64, 64))
    moved = np.roll(img, (-4, 7), axis=(0, 1))  # content moves right 7, up 4
    res = t.track(moved)
    assert res.accepted
    x, y, w, h = res.box
    assert abs(w - 64) <= 3 and abs(h - 64) <= 3
    assert abs(x + w / 2 - 159) <= 2 and abs(y + h / 2 - 108) <= 2


def test_a_box_that_grows_too_large_is_replaced_by_a_smaller_centred_one():
    import cv2

    img = textured((240, 320), seed=9, sigma=3.0)
    t = KnnTracker(max_box_fraction=0.5, shrink=0.5)
    t.start(img, (104, 64, 112, 112))  # centred on the image centre (159.5, 119.5)
    zoom = cv2.getRotationMatrix2D((159.5, 119.5), 0.0, 1.15)  # the UAV came 13 % closer
    closer = cv2.warpAffine(img, zoom, (320, 240), flags=cv2.INTER_LINEAR)
    res = t.track(closer, scale_hint=1.15)  # 112 * 1.15 = 129 > 0.5 * 240
    assert res.accepted and res.recentred and res.learned
    x, y, w, h = res.box
    assert 60 <= w <= 70 and 60 <= h <= 70
    assert abs(x + w / 2 - 160) <= 4 and abs(y + h / 2 - 120) <= 4
    again = t.track(closer)  # the neurons relearnt the small box
    assert again.accepted and iou(again.box, res.box) > 0.8


def test_a_box_reaching_the_border_is_replaced_by_a_smaller_centred_one_early():
    img = textured((240, 320), seed=9, sigma=3.0)
    t = KnnTracker(edge_margin=0.15)
    t.start(img, (230, 60, 80, 80))  # 10 px from the right border: < 0.15 x 80 px
    res = t.track(img)
    assert res.accepted and res.recentred
    x, y, w, h = res.box
    assert (w, h) == (40, 40) and abs(x + w / 2 - 270) <= 3 and abs(y + h / 2 - 100) <= 3
    calm = KnnTracker(edge_margin=0.15)
    calm.start(img, (120, 60, 80, 80))  # far from every border
    assert not calm.track(img).recentred


def test_tracking_a_synthetic_descent_with_the_matching_study():
    descent = small_descent(0, 8)
    run = run_tracker(descent, KnnTracker(), rng=np.random.default_rng(1))
    assert run.success_rate >= 0.85
    eff, far, n_pos, n_neg = run.matching()
    assert n_pos > 100 and n_neg > 100
    assert 0.0 <= far < eff <= 1.0
    # A looser threshold accepts more of both (the trade-off the paper reports at 71 % / 8 %).
    eff2, far2, _, _ = run.matching(2 * run.threshold)
    assert eff2 >= eff and far2 >= far


def test_iou():
    assert iou((0, 0, 10, 10), (0, 0, 10, 10)) == 1.0
    assert iou((0, 0, 10, 10), (5, 0, 10, 10)) == pytest.approx(1 / 3)
    assert iou((0, 0, 10, 10), (20, 20, 5, 5)) == 0.0


# --- bad input -----------------------------------------------------------------------------


def test_a_start_box_leaving_the_image_is_refused():
    with pytest.raises(InputError, match="leaves the 320x240 image"):
        KnnTracker().start(textured(), (290, 100, 64, 64))


def test_a_box_leaving_the_image_keeps_the_tracker_inside_or_marks_it_lost():
    img = textured((240, 320), seed=9, sigma=3.0)
    t = KnnTracker()
    t.start(img, (250, 90, 64, 64))
    gone = np.roll(img, 60, axis=1)  # the box content would now start at x = 310
    res = t.track(gone)
    x, y, w, h = res.box
    assert x >= 0 and y >= 0 and x + w <= 320 and y + h <= 240
    assert not res.accepted and res.reason


def test_track_before_start_and_bad_parameters_are_refused():
    with pytest.raises(InputError, match="first box"):
        KnnTracker().track(textured())
    with pytest.raises(ConfigError, match="vector_bytes"):
        KnnTracker(vector_bytes=100).start(textured(), (10, 10, 50, 50))
    with pytest.raises(ConfigError, match="norm"):
        KnnTracker(norm="cosine").start(textured(), (10, 10, 50, 50))
    t = KnnTracker()
    t.start(textured(), (10, 10, 50, 50))
    with pytest.raises(InputError, match="inside the image"):
        t.classify(textured(), np.array([[300, 10, 50, 50]]))
    with pytest.raises(InputError, match="scale_hint"):
        t.track(textured(), scale_hint=0.0)
