"""The synthetic stereo world: height map, rectified pairs, descents with ground truth."""

from __future__ import annotations

import numpy as np
import pytest

from landing_helpers import SMALL_CAMERA, small_descent, small_frame
from mlauvv.datasets.synthetic_stereo import make_scene, render_descent, truth_at
from mlauvv.errors import ConfigError


def test_descent_is_deterministic_per_seed():
    a = small_frame(0, 1)
    b = render_descent(seed=0, n_frames=8, camera=SMALL_CAMERA, cell=0.04)[1]
    np.testing.assert_array_equal(a.left, b.left)
    np.testing.assert_array_equal(a.right, b.right)
    s5, s6 = (make_scene(np.random.default_rng(k), cell=0.08).height for k in (5, 6))
    assert not np.array_equal(s5, s6)


def test_descent_heights_range_and_truth_are_consistent():
    d = small_descent(0, 8)
    heights = list(d.descent.heights - d.scene.target_z)
    assert heights[0] == pytest.approx(6.0) and heights[-1] == pytest.approx(0.6)
    assert all(np.diff(heights) < 0)
    for f in (d[0], d[7]):
        assert f.left.shape == f.right.shape == (240, 320) and f.left.dtype == np.uint8
        assert f.target_range == pytest.approx(np.hypot(f.target_horizontal, f.target_height))
        u, v = f.target_centre_px
        t = truth_at(f, u, v)  # the depth map agrees with the analytic target geometry
        assert t["range"] == pytest.approx(f.target_range, rel=0.01)
        assert t["height"] == pytest.approx(f.target_height, rel=0.01)


def test_the_right_view_is_the_left_shifted_by_fb_over_z():
    f = small_descent(0, 8)[4]
    u, v = (round(c) for c in f.target_centre_px)
    d = f.camera.fx * f.baseline / float(f.depth[v, u])
    patch = f.left[v - 7 : v + 8, u - 7 : u + 8].astype(float)
    shifts = np.arange(int(d) - 5, int(d) + 6)
    errs = [np.abs(f.right[v - 7 : v + 8, u - s - 7 : u - s + 8] - patch).mean() for s in shifts]
    assert abs(shifts[int(np.argmin(errs))] - d) <= 1.0


def test_the_safe_mask_holds_the_pad_and_excludes_obstacles():
    scene = make_scene(np.random.default_rng(2), cell=0.04)
    n = scene.height.shape[0]
    assert scene.safe[n // 2, n // 2]  # the target pad's centre
    ground = np.percentile(scene.height, 10)
    assert not scene.safe[scene.height > ground + 0.15].any()  # boxes, trees, ramp tops
    assert 0.2 < scene.safe.mean() < 0.9


def test_bad_descent_parameters_are_refused():
    with pytest.raises(ConfigError, match="n_frames"):
        render_descent(seed=0, n_frames=0)
    with pytest.raises(ConfigError, match="end_height"):
        render_descent(seed=0, n_frames=3, start_height=1.0, end_height=2.0)
    with pytest.raises(ConfigError, match="baseline"):
        render_descent(seed=0, n_frames=2, camera=SMALL_CAMERA, baseline=-0.1)
