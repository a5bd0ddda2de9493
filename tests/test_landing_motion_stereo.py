"""Motion stereo without real data: two synthetic nadir views a known distance apart."""

from __future__ import annotations

import numpy as np
import pytest

from landing_helpers import SMALL_CAMERA, small_descent
from mlauvv.datasets.motion_stereo import rectify_pair
from mlauvv.datasets.synthetic_stereo import render_view
from mlauvv.errors import DataError
from mlauvv.framework.core.stereo_geometry import attitude_matrix
from mlauvv.plugins.landing import StereoRig, ZnccStereo


@pytest.fixture(scope="module")
def views():
    scene = small_descent(0, 8).scene
    r_wc = attitude_matrix(0.0, 0.0, 0.0)  # image top = north: flying north moves along rows
    h = scene.target_z + 8.0
    a = render_view(scene, SMALL_CAMERA, np.array([0.0, -0.4, h]), r_wc, np.random.default_rng(1))
    b = render_view(scene, SMALL_CAMERA, np.array([0.0, 0.4, h]), r_wc, np.random.default_rng(2))
    return a[0], b[0], a[1]


def test_a_vertical_flight_pair_is_transposed_and_gives_the_height(views):
    a, b, depth = views
    rp = rectify_pair(a, b, SMALL_CAMERA.K, 0.8)
    assert rp.transposed and rp.baseline == pytest.approx(0.8, rel=0.02)
    assert rp.left.shape == (320, 240)
    cam = rp.camera
    box = (cam.width // 3, cam.height // 3, cam.width // 3, cam.height // 3)
    est = ZnccStereo(bootstrap_max_disparity=60).estimate(
        rp.left, rp.right, rig=StereoRig(cam, rp.baseline), box=box
    )
    assert est.valid, est.reason
    # The pad is 8 m below; the centre third also holds some clutter, so allow 5 %.
    assert est.height_m == pytest.approx(float(np.median(depth[80:160, 107:213])), rel=0.05)


def test_views_that_do_not_overlap_are_refused(views):
    a, _, _ = views
    with pytest.raises(DataError, match="motion stereo"):
        rectify_pair(a, np.full_like(a, 100), SMALL_CAMERA.K, 0.8)
    with pytest.raises(DataError, match="different sizes"):
        rectify_pair(a, a[:-2], SMALL_CAMERA.K, 0.8)
