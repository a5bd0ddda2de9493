"""The feature space: the paper's 8 statistics, further extractors, concatenation by name.

Decision for constant frames: every ``stats8`` statistic is defined on a constant frame (std 0,
entropy 0, range 0, no edge pixels), so ``stats8`` returns finite numbers there; ``moments``
(skewness, kurtosis) is undefined and raises InputError naming the frame instead of NaN.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from mlauvv.errors import ConfigError, InputError, UnknownPluginError
from mlauvv.framework.core.registry import registries
from mlauvv.plugins.edges import CannyEdges, SobelEdges
from mlauvv.plugins.features import (
    HistogramFeatures,
    MomentFeatures,
    Stats8Features,
    extract_many,
    make_features,
)

NAMES = ["mean", "std", "entropy", "max", "min", "range", "canny_pct", "sobel_pct"]


def _stats(img):
    return dict(zip(NAMES, Stats8Features().extract(img), strict=True))


def test_stats8_is_registered_with_the_paper_order_of_names():
    ext = registries().features.create("stats8")
    assert ext.feature_names == NAMES
    assert {"stats8", "hist", "moments"} <= set(registries().features.names())


def test_two_level_image_has_known_statistics():
    # Left half 50, right half 150: mean 100, std 50, entropy 1 bit, range 100.
    img = np.full((40, 60), 50, np.uint8)
    img[:, 30:] = 150
    s = _stats(img)
    assert s["mean"] == pytest.approx(100.0)
    assert s["std"] == pytest.approx(50.0)
    assert s["entropy"] == pytest.approx(1.0)
    assert (s["max"], s["min"], s["range"]) == (150.0, 50.0, 100.0)
    # Edges only along the vertical boundary: a few columns out of 60.
    assert 0 < s["canny_pct"] <= 100 * 4 / 60
    assert 0 < s["sobel_pct"] <= 100 * 4 / 60


def test_uniform_histogram_has_entropy_of_8_bits():
    img = np.arange(256, dtype=np.uint8).reshape(16, 16)
    s = _stats(img)
    assert s["entropy"] == pytest.approx(8.0)
    assert s["mean"] == pytest.approx(127.5)
    assert s["std"] == pytest.approx(np.arange(256).std())


def test_statistics_agree_with_numpy_on_a_random_frame(rng):
    img = rng.integers(0, 256, (288, 360), dtype=np.uint8)
    s = _stats(img)
    assert s["mean"] == pytest.approx(img.mean())
    assert s["std"] == pytest.approx(img.std())
    p = np.bincount(img.ravel(), minlength=256) / img.size
    p = p[p > 0]
    assert s["entropy"] == pytest.approx(-(p * np.log2(p)).sum())
    assert s["max"] == img.max() and s["min"] == img.min()


def test_edge_percentages_match_the_registered_edge_extractors(rng):
    img = cv2.GaussianBlur(rng.integers(0, 256, (120, 150), dtype=np.uint8), (7, 7), 2)
    s = _stats(img)
    # Canny with the automatic thresholds of CannyEdges (median-based), Sobel with its default.
    assert s["canny_pct"] == pytest.approx(100 * CannyEdges().extract(img).mean())
    assert s["sobel_pct"] == pytest.approx(100 * SobelEdges().extract(img).mean())


def test_constant_frame_gives_finite_stats8_and_a_clear_moments_error():
    flat = np.full((288, 360), 77, np.uint8)
    s = _stats(flat)
    assert all(np.isfinite(v) for v in s.values())
    assert (s["std"], s["entropy"], s["range"], s["canny_pct"], s["sobel_pct"]) == (0, 0, 0, 0, 0)
    assert s["mean"] == 77
    with pytest.raises(InputError, match="constant frame"):
        MomentFeatures().extract(flat)


def test_extract_many_names_the_frame_that_fails():
    fs = make_features("stats8+moments")
    good = np.tile(np.arange(64, dtype=np.uint8), (32, 1))
    flat = np.zeros((32, 64), np.uint8)
    with pytest.raises(InputError, match="frame img_0002"):
        extract_many(fs, [good, good, flat], names=["img_0000", "img_0001", "img_0002"])
    assert extract_many(fs, []).shape == (0, 10)


def test_bgr_input_is_converted_to_gray(rng):
    gray = rng.integers(0, 256, (30, 40), dtype=np.uint8)
    bgr = np.dstack([gray] * 3)
    np.testing.assert_array_equal(Stats8Features().extract(bgr), Stats8Features().extract(gray))


def test_extractors_concatenate_by_name_in_spec_order(rng):
    img = rng.integers(0, 256, (50, 70), dtype=np.uint8)
    fs = make_features("stats8+hist+moments")
    assert fs.spec == "stats8+hist+moments"
    hist = HistogramFeatures()
    assert fs.feature_names == NAMES + hist.feature_names + ["skewness", "kurtosis"]
    x = fs.extract(img)
    np.testing.assert_array_equal(
        x,
        np.concatenate(
            [Stats8Features().extract(img), hist.extract(img), MomentFeatures().extract(img)]
        ),
    )
    assert hist.extract(img).sum() == pytest.approx(1.0)
    # Order follows the spec.
    assert make_features("hist+stats8").feature_names[:16] == hist.feature_names


def test_bad_specs_are_refused():
    with pytest.raises(ConfigError, match="appears twice"):
        make_features("stats8+stats8")
    with pytest.raises(ConfigError, match="at least one"):
        make_features("stats8+")
    with pytest.raises(UnknownPluginError):
        make_features("stats8+nope")
    with pytest.raises(ConfigError, match="bins"):
        _ = HistogramFeatures(bins=7).feature_names


def test_non_image_input_is_an_input_error():
    with pytest.raises(InputError):
        Stats8Features().extract(np.zeros((4, 4), np.float32))


@pytest.mark.realdata
def test_stats8_on_real_seneca_frames(data_dir):
    from mlauvv.framework.core.imageio import read_image

    frames = sorted((data_dir / "seneca" / "frames_900").glob("*.jpg"))[:3]
    if not frames:
        pytest.skip("no Seneca frames")
    X = extract_many(make_features("stats8"), [read_image(p, gray=True) for p in frames])
    assert X.shape == (len(frames), 8) and np.all(np.isfinite(X))
    s = dict(zip(NAMES, X[0], strict=True))
    assert 0 < s["std"] < 128 and 0 < s["entropy"] <= 8
    assert s["range"] == s["max"] - s["min"] and 0 < s["canny_pct"] < 50
