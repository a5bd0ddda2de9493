"""Robust matchers ``gradorient``, ``sift`` and ``orb`` on gray images: contrast reversal,
rotation and scale measured by the feature matchers, no texture as an invalid result, params."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from mlauvv.errors import ConfigError
from mlauvv.framework.core.registry import registries
from mlauvv.plugins.robust_matchers import GradientOrientationMatcher, SiftMatcher


def textured_gray(seed: int, shape=(300, 320)) -> np.ndarray:
    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur((rng.random(shape) * 255).astype(np.uint8), (0, 0), 2.5)
    return cv2.normalize(img, None, 0, 255, cv2.NORM_MINMAX)


@pytest.fixture(scope="module")
def gray() -> np.ndarray:
    return textured_gray(2)


@pytest.mark.parametrize("name", ["gradorient", "sift", "orb"])
def test_a_contrast_reversed_template_is_found_where_gray_ncc_is_lost(name, gray):
    tmpl = 255 - gray[60:160, 90:210]  # the same place, dark where it was bright
    res = registries().matchers.create(name).match(tmpl, gray)
    assert res.valid, res.reason
    assert res.position == pytest.approx((90, 60), abs=1.0)
    ncc = registries().matchers.create("ncc").match(tmpl, gray)
    assert ncc.position != pytest.approx((90, 60), abs=5.0)  # the reason these matchers exist


def test_gradorient_ignores_gain_and_offset(gray):
    m = GradientOrientationMatcher()
    tmpl = gray[60:160, 90:210]
    a = m.match(tmpl, gray)
    dim = (tmpl.astype(np.float32) * 0.4 + 30).astype(np.uint8)
    b = m.match(dim, gray)
    assert b.position == pytest.approx(a.position, abs=0.2)
    assert b.confidence == pytest.approx(a.confidence, rel=0.15)


def test_gradorient_prepared_search_gives_the_same_result(gray):
    m = GradientOrientationMatcher()
    tmpl = gray[60:160, 90:210]
    a = m.match(tmpl, gray)
    b = m.match_prepared(tmpl, m.prepare(gray))
    assert a.position == b.position and a.confidence == b.confidence


@pytest.mark.parametrize("name", ["sift", "orb"])
@pytest.mark.parametrize(("angle", "scale"), [(40.0, 1.0), (-25.0, 1.2), (0.0, 0.85)])
def test_feature_matchers_measure_rotation_and_scale(name, gray, angle, scale):
    # Search = the template turned clockwise on screen by ``angle`` and scaled by ``scale``.
    tmpl = np.ascontiguousarray(gray[70:200, 80:230])
    big = cv2.copyMakeBorder(gray, 0, 0, 0, 0, cv2.BORDER_REFLECT)
    c = (155.0, 135.0)
    rot = cv2.getRotationMatrix2D(c, -angle, scale)  # cv2: positive = counter-clockwise
    search = cv2.warpAffine(big, rot, big.shape[::-1], flags=cv2.INTER_LINEAR)
    res = registries().matchers.create(name).match(tmpl, search)
    assert res.valid, res.reason
    assert res.extras["rotation_deg"] == pytest.approx(angle, abs=1.5)
    assert res.extras["scale"] == pytest.approx(scale, rel=0.03)
    expect = rot @ np.array([80.0, 70.0, 1.0])  # where template pixel (0, 0) went
    assert res.position == pytest.approx(tuple(expect), abs=2.0)


def test_feature_point_covariance_grows_away_from_the_inliers(gray):
    m = SiftMatcher()
    m.sigma_floor_px = 0.0  # the model itself, not its floor
    noise = np.random.default_rng(0).normal(0, 12, (100, 120))
    tmpl = np.clip(gray[60:160, 90:210] + noise, 0, 255).astype(np.uint8)  # residuals > 0
    res = m.match(tmpl, gray)
    cu, cv = res.extras["inlier_centroid"]
    near = m.point_covariance(res, cu, cv)[0, 0]
    far = m.point_covariance(res, cu + 400.0, cv)[0, 0]
    assert 0 < near < far


@pytest.mark.parametrize("name", ["gradorient", "sift", "orb"])
def test_a_search_image_without_texture_is_an_invalid_result(name, gray):
    res = (
        registries().matchers.create(name).match(gray[:60, :80], np.full((200, 200), 77, np.uint8))
    )
    assert not res.valid and "no texture" in res.reason


@pytest.mark.parametrize(
    ("name", "params"),
    [
        ("gradorient", {"saturation": -1.0}),
        ("gradorient", {"saturation": math.nan}),
        ("gradorient", {"exclude_radius": -2}),
        ("sift", {"ratio": 1.5}),
        ("sift", {"min_inliers": 2}),
        ("orb", {"ransac_px": 0.0}),
        ("orb", {"max_scale_change": 0.5}),
    ],
)
def test_bad_parameters_are_config_errors_naming_the_matcher(name, params, gray):
    m = registries().matchers.create(name, **params)
    with pytest.raises(ConfigError, match=f"matcher '{name}'"):
        m.match(gray[:60, :80], gray)
