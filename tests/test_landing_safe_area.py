"""Safe landing areas: flat, level, clear, large enough, textured; ranked boxes."""

from __future__ import annotations

import numpy as np
import pytest

from landing_helpers import SMALL_CAMERA, small_descent, textured
from mlauvv.errors import ConfigError, InputError
from mlauvv.plugins.landing import SafeAreaDetector, StereoRig

RIG = StereoRig(SMALL_CAMERA, 0.1)
OBSTACLE = (130, 95, 60, 60)  # x, y, w, h in the left image


def _pair_with_obstacle(bg_d: int = 8, ob_d: int = 14) -> tuple[np.ndarray, np.ndarray]:
    """Level ground at disparity ``bg_d`` with a raised square at ``ob_d`` (nearer)."""
    ground = textured((240, 360), seed=21)
    top = textured((240, 360), seed=22)
    x, y, w, h = OBSTACLE
    left = ground[:, 20:340].copy()
    left[y : y + h, x : x + w] = top[y : y + h, x : x + w]
    right = ground[:, 20 + bg_d : 340 + bg_d].copy()
    right[y : y + h, x - ob_d : x - ob_d + w] = top[y : y + h, x : x + w]
    return left, right


def _overlaps(box, other) -> bool:
    return not (
        box[0] + box[2] <= other[0]
        or other[0] + other[2] <= box[0]
        or box[1] + box[3] <= other[1]
        or other[1] + other[3] <= box[1]
    )


def test_boxes_avoid_an_obstacle_and_are_ranked():
    left, right = _pair_with_obstacle()
    found = SafeAreaDetector().detect(left, right, rig=RIG)
    assert len(found) >= 3
    assert all(not _overlaps(c.box, OBSTACLE) for c in found)
    scores = [c.score for c in found]
    assert scores == sorted(scores, reverse=True)
    # Size: the footprint plus its margin (1 m) at the ground's depth fB/8 = 3.44 m.
    assert found[0].box[2] == round(275.0 * 1.0 / (27.5 / 8))
    assert all(c.slope_deg < 5.0 and c.outlier_fraction <= 0.1 for c in found)


def test_a_larger_footprint_gives_larger_boxes():
    left, right = _pair_with_obstacle()
    small = SafeAreaDetector(footprint_m=0.3).detect(left, right, rig=RIG)
    large = SafeAreaDetector(footprint_m=0.7).detect(left, right, rig=RIG)
    assert small and large and large[0].box[2] > small[0].box[2]


def test_boxes_on_synthetic_descents_are_truly_safe():
    hits = total = 0
    for seed in (0,):
        for index in (0, 2, 4):
            f = small_descent(seed, 8)[index]
            rig = StereoRig(f.camera, f.baseline)
            for c in SafeAreaDetector().detect(f.left, f.right, rig=rig, attitude=f.attitude):
                x, y, w, h = c.box
                # The ground-truth mask is true where the footprint + margin centred there is safe.
                hits += bool(f.safe[y + h // 2, x + w // 2])
                total += 1
    assert total >= 10  # 5 boxes at 6 m and 3.3 m, at least one at 1.8 m
    assert hits / total >= 0.85


def test_no_texture_gives_no_candidates():
    flat = np.full((240, 320), 90, np.uint8)
    assert SafeAreaDetector().detect(flat, flat, rig=RIG) == []


def test_different_sizes_and_bad_parameters_are_refused():
    left, right = _pair_with_obstacle()
    with pytest.raises(InputError, match="right image is 320x200"):
        SafeAreaDetector().detect(left, right[:200], rig=RIG)
    with pytest.raises(ConfigError, match="footprint_m"):
        SafeAreaDetector(footprint_m=0).detect(left, right, rig=RIG)
