"""Stereo distance: ZNCC matching, Z = fB/d, RANSAC plane, Ed, displacement; SGBM beside it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from landing_helpers import SMALL_CAMERA, shifted_pair, small_frame, textured
from mlauvv.datasets.synthetic_stereo import truth_at
from mlauvv.errors import ConfigError, InputError
from mlauvv.framework.core.stereo_geometry import attitude_matrix, horizontal_displacement
from mlauvv.plugins.landing import SgbmStereo, StereoRig, ZnccStereo
from mlauvv.plugins.landing.plane import plane_slope_deg, ransac_plane

RIG = StereoRig(SMALL_CAMERA, 0.1)


def test_integer_shift_gives_its_disparity_and_z_equals_fb_over_d():
    left, right = shifted_pair(9)
    est = ZnccStereo().estimate(left, right, rig=RIG, disparity_prior=10.0)
    assert est.valid, est.reason
    assert np.median(est.matches.disparity) == pytest.approx(9.0, abs=0.05)
    assert est.ed_m == pytest.approx(RIG.fb / 9.0, rel=0.01)
    assert est.n_inliers >= 100


def test_search_box_is_16_disparities_centred_on_the_prior():
    z = ZnccStereo()
    assert z.disparity_range(40.0) == (32, 47)
    assert z.disparity_range(None) == (0, 15)


def test_without_a_prior_the_wide_bootstrap_finds_a_large_disparity():
    left, right = shifted_pair(57)
    m = ZnccStereo().match(left, right)
    lo, hi = m.search_range
    assert lo <= 57 <= hi and hi - lo == 15
    assert np.median(m.disparity) == pytest.approx(57.0, abs=0.05)


def test_subpixel_refinement_recovers_a_fractional_shift():
    import cv2

    left = textured(seed=5, sigma=2.5)
    m = np.float32([[1, 0, 6.4], [0, 1, 0]])  # right(x) = left(x + 6.4)
    flags = cv2.INTER_CUBIC | cv2.WARP_INVERSE_MAP
    right = cv2.warpAffine(left, m, (left.shape[1], left.shape[0]), flags=flags)
    est = ZnccStereo().estimate(left, right, rig=RIG, box=(40, 20, 240, 200), disparity_prior=6)
    assert est.valid
    assert np.median(est.matches.disparity) == pytest.approx(6.4, abs=0.12)


@pytest.mark.parametrize("index", [0, 4, 7])
def test_distance_to_the_target_pad_on_a_synthetic_descent(index):
    f = small_frame(0, index)
    rig = StereoRig(f.camera, f.baseline)
    x, y, w, h = f.target_box
    est = ZnccStereo().estimate(f.left, f.right, rig=rig, box=f.target_box, attitude=f.attitude)
    assert est.valid, est.reason
    truth = truth_at(f, x + (w - 1) / 2, y + (h - 1) / 2)
    assert est.range_m == pytest.approx(truth["range"], rel=0.03)
    assert est.height_m == pytest.approx(truth["height"], rel=0.03)
    # Ed is the mean depth of the inliers: the pad is level, so it is close to the height.
    assert est.ed_m == pytest.approx(truth["depth"], rel=0.05)
    assert abs(est.horizontal_m - truth["horizontal"]) < 0.05 * truth["range"] + 0.02
    assert est.slope_deg < 5.0


def test_sgbm_agrees_with_zncc_on_the_same_frame():
    f = small_frame(0, 4)
    rig = StereoRig(f.camera, f.baseline)
    kw = {"rig": rig, "box": f.target_box, "attitude": f.attitude}
    a = ZnccStereo().estimate(f.left, f.right, **kw)
    b = SgbmStereo().estimate(f.left, f.right, **kw)
    assert a.valid and b.valid
    assert b.range_m == pytest.approx(a.range_m, rel=0.05)


def test_horizontal_displacement_follows_the_papers_trigonometry():
    # Camera level, target 30 degrees off the vertical, 2 m away.
    r_wc = attitude_matrix(0.0, 0.0, 0.0)
    ray = np.array([0.0, -math.tan(math.radians(30.0)), 1.0])  # image up = north
    height, horiz, (east, north) = horizontal_displacement(2.0, ray, r_wc)
    assert height == pytest.approx(2.0 * math.cos(math.radians(30)))
    assert horiz == pytest.approx(1.0)
    assert east == pytest.approx(0.0, abs=1e-12) and north == pytest.approx(1.0)


def test_ransac_plane_rejects_outliers_and_measures_slope(rng):
    uv = rng.uniform(0, 300, size=(200, 2))
    d = 0.01 * uv[:, 0] + 12.0 + rng.normal(0, 0.05, 200)
    d[:40] += rng.uniform(3, 10, 40)  # obstacles: much nearer
    fit = ransac_plane(uv, d, rng, threshold_px=0.3)
    assert fit.inliers[:40].sum() == 0 and fit.inliers[40:].mean() > 0.95
    assert fit.coef == pytest.approx([0.01, 0.0, 12.0], abs=0.02)
    level = ransac_plane(uv[40:], np.full(160, 12.0), rng)
    assert plane_slope_deg(level.coef, RIG, attitude_matrix()) == pytest.approx(0.0, abs=1e-6)
    assert plane_slope_deg(fit.coef, RIG, attitude_matrix()) > 5.0


# --- bad input -----------------------------------------------------------------------------


def test_stereo_images_of_different_sizes_are_refused():
    left, right = shifted_pair(5)
    for algo in (ZnccStereo(), SgbmStereo()):
        with pytest.raises(InputError, match="left image is 320x240 but right image is 300x240"):
            algo.estimate(left, right[:, :300], rig=RIG)


def test_no_texture_gives_an_invalid_estimate_naming_it():
    flat = np.full((240, 320), 128, np.uint8)
    est = ZnccStereo().estimate(flat, flat, rig=RIG)
    assert not est.valid and "no texture" in est.reason
    assert math.isnan(est.range_m)
    assert not est.to_measurement().valid


def test_zero_disparity_is_rejected_not_divided_by():
    left, right = shifted_pair(0)
    est = ZnccStereo(min_disparity=-8).estimate(left, right, rig=RIG)
    assert not est.valid and "no positive disparities" in est.reason


def test_negative_disparities_are_rejected():
    left, right = shifted_pair(-5)  # swapped cameras: every point would lie behind the rig
    est = ZnccStereo(min_disparity=-12, bootstrap_max_disparity=0).estimate(left, right, rig=RIG)
    assert not est.valid and "no positive disparities" in est.reason
    assert est.matches.n_rejected_nonpositive > 50


@pytest.mark.parametrize("algo", [ZnccStereo(), SgbmStereo()], ids=["zncc", "sgbm"])
def test_a_box_leaving_the_image_gives_an_invalid_estimate(algo):
    left, right = shifted_pair(5)
    est = algo.estimate(left, right, rig=RIG, box=(300, 200, 50, 50))
    assert not est.valid and "leaves the 320x240 image" in est.reason


@pytest.mark.parametrize("box", [(0, 0, 0, 10), (0, 0, "a", 5), (np.nan, 0, 5, 5)])
def test_a_malformed_box_is_refused(box):
    left, right = shifted_pair(5)
    with pytest.raises(InputError, match="landing box"):
        ZnccStereo().estimate(left, right, rig=RIG, box=box)


def test_bad_rig_and_parameters_are_refused():
    with pytest.raises(InputError, match="baseline"):
        StereoRig(SMALL_CAMERA, 0.0)
    left, right = shifted_pair(5)
    with pytest.raises(ConfigError, match="window"):
        ZnccStereo(window=4).estimate(left, right, rig=RIG)
    with pytest.raises(InputError, match="prior"):
        ZnccStereo().estimate(left, right, rig=RIG, disparity_prior=math.inf)
