"""The lock-on features (plugin ``lock``) on images whose answers are known by construction."""

from __future__ import annotations

import numpy as np
import pytest

from mlauvv.framework.core.registry import registries

NAMES = registries().features.create("lock").feature_names


def _lock(img):
    return dict(zip(NAMES, registries().features.create("lock").extract(img), strict=True))


def test_stripes_are_coherent_and_noise_is_not():
    x = np.arange(360)
    stripes = np.tile((127 + 100 * np.sin(x / 3.0)).astype(np.uint8), (288, 1))
    noise = np.random.default_rng(0).integers(0, 256, (288, 360), dtype=np.uint8)
    s, n = _lock(stripes), _lock(noise)
    assert s["grad_coherence"] > 0.95 and n["grad_coherence"] < 0.1
    assert s["orient_entropy"] < 0.5 and n["orient_entropy"] > 2.8  # of at most 3 bits
    # Vertical stripes: shifting along y changes nothing (slides), along x it does.
    assert s["selfmatch_y"] > 0.99 and s["selfmatch_x"] < s["selfmatch_y"]
    assert n["selfmatch_x"] < 0.2 and n["selfmatch_y"] < 0.2  # white noise: a sharp peak


def test_smooth_frame_has_a_broad_self_match_and_few_edges():
    yy, xx = np.mgrid[0:288, 0:360]
    smooth = (127 + 60 * np.sin(xx / 60.0) * np.cos(yy / 50.0)).astype(np.uint8)
    f = _lock(smooth)
    assert f["selfmatch_x"] > 0.95 and f["selfmatch_y"] > 0.95
    assert f["edge_density"] < 0.05 and f["grad_energy"] < 3


def test_constant_frame_is_defined():
    f = _lock(np.full((288, 360), 77, np.uint8))
    assert f == pytest.approx(
        {"edge_density": 0, "grad_coherence": 0, "orient_entropy": 0, "texture_entropy": 0,
         "grad_energy": 0, "selfmatch_x": 1, "selfmatch_y": 1}
    )  # fmt: skip
