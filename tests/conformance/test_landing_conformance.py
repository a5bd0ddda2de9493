"""Every registered landing plugin, by role: smoke, types, bad input, determinism, params.

Role ``estimate`` (stereo distance), ``detect`` (safe areas), ``track`` (landing-box tracker);
a third-party plugin joins the suites of the role methods it has.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from landing_helpers import SMALL_CAMERA, shifted_pair, textured
from mlauvv.errors import InputError
from mlauvv.framework.core.registry import registries

REG = registries().landing
NAMES = REG.names()


def _by_role(method: str) -> list[str]:
    return [n for n in NAMES if callable(getattr(REG[n].factory, method, None))]


ESTIMATORS, DETECTORS, TRACKERS = _by_role("estimate"), _by_role("detect"), _by_role("track")


@pytest.fixture(scope="module")
def rig():
    from mlauvv.plugins.landing import StereoRig

    return StereoRig(SMALL_CAMERA, 0.1)


def test_the_builtin_landing_plugins_are_registered():
    assert {"zncc", "sgbm"} <= set(ESTIMATORS)
    assert "safe-area" in DETECTORS and "knn" in TRACKERS


@pytest.mark.parametrize("name", NAMES)
def test_params_are_json_and_recreate_the_plugin(name):
    p = REG.create(name).get_params()
    again = REG.create(name, **json.loads(json.dumps(p)))
    assert json.dumps(again.get_params()) == json.dumps(p)


# --- estimate ------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ESTIMATORS)
def test_estimate_smoke_z_equals_fb_over_d(name, rig):
    left, right = shifted_pair(10)
    est = REG.create(name).estimate(left, right, rig=rig, box=(60, 40, 200, 160))
    assert est.valid, est.reason
    assert est.range_m == pytest.approx(rig.fb / 10.0, rel=0.02)
    for v in (est.ed_m, est.range_m, est.height_m, est.horizontal_m, est.slope_deg):
        assert isinstance(v, float) and math.isfinite(v)
    assert est.n_inliers >= 6 and est.source.startswith("landing")


@pytest.mark.parametrize("name", ESTIMATORS)
def test_estimate_accepts_bgr_and_is_deterministic(name, rig):
    left, right = shifted_pair(10)
    algo = REG.create(name)
    a = algo.estimate(np.dstack([left] * 3), np.dstack([right] * 3), rig=rig)
    l0 = left.copy()
    b = algo.estimate(left, right, rig=rig)
    c = algo.estimate(left, right, rig=rig)
    np.testing.assert_array_equal(left, l0)
    assert a.valid and b.range_m == c.range_m and a.range_m == pytest.approx(b.range_m)


@pytest.mark.parametrize("name", ESTIMATORS)
@pytest.mark.parametrize(
    "bad", [np.zeros((240, 320), np.float32), np.zeros((240, 320, 2), np.uint8)]
)
def test_estimate_refuses_bad_images(name, bad, rig):
    left, _ = shifted_pair(5)
    with pytest.raises(InputError, match="stereo right image"):
        REG.create(name).estimate(left, bad, rig=rig)


@pytest.mark.parametrize("name", ESTIMATORS)
def test_estimate_refuses_pairs_of_different_sizes(name, rig):
    left, right = shifted_pair(5)
    with pytest.raises(InputError, match="one size"):
        REG.create(name).estimate(left, right[:-1], rig=rig)


@pytest.mark.parametrize("name", ESTIMATORS)
def test_estimate_marks_invalid_frames(name, rig):
    flat = np.full((240, 320), 77, np.uint8)
    est = REG.create(name).estimate(flat, flat, rig=rig)
    assert not est.valid and est.reason and math.isnan(est.range_m)
    left, right = shifted_pair(5)
    out = REG.create(name).estimate(left, right, rig=rig, box=(-5, 0, 40, 40))
    assert not out.valid and "leaves" in out.reason


# --- detect --------------------------------------------------------------------------------


@pytest.mark.parametrize("name", DETECTORS)
def test_detect_smoke_boxes_inside_and_ranked(name, rig):
    left, right = shifted_pair(8)
    found = REG.create(name).detect(left, right, rig=rig)
    assert found
    for c in found:
        x, y, w, h = c.box
        assert x >= 0 and y >= 0 and x + w <= 320 and y + h <= 240
    assert [c.score for c in found] == sorted((c.score for c in found), reverse=True)
    again = REG.create(name).detect(left, right, rig=rig)
    assert [c.box for c in again] == [c.box for c in found]


@pytest.mark.parametrize("name", DETECTORS)
def test_detect_bad_input(name, rig):
    left, right = shifted_pair(8)
    with pytest.raises(InputError):
        REG.create(name).detect(left, right[:, :-3], rig=rig)
    flat = np.full((240, 320), 30, np.uint8)
    assert REG.create(name).detect(flat, flat, rig=rig) == []


# --- track ---------------------------------------------------------------------------------


@pytest.mark.parametrize("name", TRACKERS)
def test_track_smoke_and_determinism(name):
    img = textured(seed=4, sigma=3.0)
    moved = np.roll(img, 5, axis=1)
    runs = []
    for _ in range(2):
        t = REG.create(name)
        first = t.track(img, (100, 70, 64, 64))
        assert first.accepted and first.box == (100, 70, 64, 64)
        runs.append(t.track(moved))
    assert runs[0] == runs[1] and runs[0].accepted
    assert abs(runs[0].box[0] - 105) <= 3


@pytest.mark.parametrize("name", TRACKERS)
def test_track_bad_input(name):
    t = REG.create(name)
    with pytest.raises(InputError):
        t.track(textured(), (300, 0, 64, 64))
    with pytest.raises(InputError):
        t.track(np.zeros((10, 10), np.float64), (0, 0, 5, 5))
