"""``locate`` with the nav contract: heading and scale searched inside a fix, the whole reference
searched coarse-to-fine, robust pipelines (``gauss+none+gradorient``, ``none+none+sift``), and
the bad inputs that make a fix impossible (one clear invalid reason each)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from matching_helpers import (
    CAMERA,
    make_record,
    map_of_pixel,
    render_frame_image,
    textured_reference,
)
from mlauvv.errors import ConfigError, InputError
from mlauvv.framework.core.types import Frame, ReferenceMap
from mlauvv.framework.evaluation.localize import ROBUST_DEFAULT_PIPELINE
from mlauvv.framework.evaluation.pipeline import PRESETS, Pipeline, expand_pipelines

GRADORIENT = "gauss+none+gradorient"
SIFT = "none+none+sift"


@pytest.fixture(scope="module")
def ref() -> ReferenceMap:
    return textured_reference(5)


def view(ref, col, row, heading, *, prior_heading="same", altitude=60.0, prior_altitude=None,
         invert=False):  # fmt: skip
    """A frame of ``ref`` seen with ``heading``; its record carries the (maybe wrong) priors."""
    pos = map_of_pixel(ref, col, row)
    img = render_frame_image(ref, pos, heading, altitude=altitude)
    if invert:
        img = 255 - img
    h = heading if prior_heading == "same" else prior_heading
    rec = make_record(0, pos, h, altitude=altitude if prior_altitude is None else prior_altitude)
    return Frame(rec, img)


def err_m(m, frame) -> float:
    return float(np.hypot(*(m.position - np.asarray(frame.position))))


def heading_err(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


def test_robust_specs_are_valid_pipelines_and_the_default_is_one():
    assert expand_pipelines("robust") == list(PRESETS["robust"])
    assert ROBUST_DEFAULT_PIPELINE in PRESETS["robust"]
    assert Pipeline.from_spec(ROBUST_DEFAULT_PIPELINE).matcher.input_kind == "gray"


@pytest.mark.parametrize("spec", [GRADORIENT, SIFT])
def test_a_contrast_reversed_frame_is_located(ref, spec):
    frame = view(ref, 260.0, 240.0, 30.0, invert=True)
    m = Pipeline.from_spec(spec).locate(frame, ref, frame.position, window_m=120.0)
    assert m.valid, m.reason
    assert err_m(m, frame) < ref.gsd
    assert m.covariance is not None and m.covariance[0, 0] > 0


def test_gray_ncc_is_lost_on_the_same_reversed_frame(ref):
    frame = view(ref, 260.0, 240.0, 30.0, invert=True)
    m = Pipeline.from_spec("gauss+none+ncc").locate(frame, ref, frame.position, window_m=120.0)
    assert not m.valid or err_m(m, frame) > 2.0


@pytest.mark.parametrize("spec", [GRADORIENT, "gauss+canny+ncc"])
def test_a_heading_40_deg_off_is_recovered_by_the_search(ref, spec):
    frame = view(ref, 260.0, 240.0, 70.0, prior_heading=30.0)
    p = Pipeline.from_spec(spec)
    unsearched = p.locate(frame, ref, frame.position, window_m=120.0)
    m = p.locate(frame, ref, frame.position, window_m=120.0, heading_sigma_deg=15.0)
    assert m.valid and err_m(m, frame) < 2 * ref.gsd
    assert heading_err(m.extras["heading_deg"], 70.0) < 3.0
    assert m.extras["heading_measured"] and 0 < m.extras["heading_sigma_deg"] < 5.0
    assert m.confidence > unsearched.confidence


def test_the_feature_matcher_measures_a_40_deg_heading_error_without_a_search(ref):
    frame = view(ref, 260.0, 240.0, 70.0, prior_heading=30.0)
    m = Pipeline.from_spec(SIFT).locate(frame, ref, frame.position, window_m=120.0)
    assert m.valid and err_m(m, frame) < 2 * ref.gsd
    assert heading_err(m.extras["heading_deg"], 70.0) < 2.0
    assert m.extras["search_evals"] == 1


@pytest.mark.parametrize("spec", [GRADORIENT, SIFT])
def test_a_scale_of_1_2_is_recovered(ref, spec):
    frame = view(ref, 250.0, 250.0, 110.0, altitude=72.0, prior_altitude=60.0)
    m = Pipeline.from_spec(spec).locate(frame, ref, frame.position, window_m=120.0, scale_sigma=0.1)
    assert m.valid and err_m(m, frame) < 2 * ref.gsd
    assert m.extras["scale"] == pytest.approx(1.2, rel=0.03)


@pytest.mark.parametrize("spec", [GRADORIENT, SIFT, "gauss+canny+ncc"])
def test_whole_reference_relocalisation_with_unknown_heading_finds_the_frame(ref, spec):
    frame = view(ref, 150.0, 380.0, 200.0, prior_heading=None)
    m = Pipeline.from_spec(spec).locate(frame, ref, None)
    assert m.valid, m.reason
    assert err_m(m, frame) < 2 * ref.gsd
    assert heading_err(m.extras["heading_deg"], 200.0) < 3.0
    assert m.extras["window"] == (0, 0, ref.shape[1], ref.shape[0])


def test_relocalisation_of_a_large_footprint_starts_on_a_coarse_pyramid_level(ref):
    frame = view(ref, 300.0, 260.0, 130.0, prior_heading=None, altitude=150.0)  # 180x225 px
    m = Pipeline.from_spec(GRADORIENT).locate(frame, ref, None)
    assert m.valid and err_m(m, frame) < 2 * ref.gsd
    assert m.extras["search_level"] >= 1
    assert heading_err(m.extras["heading_deg"], 130.0) < 3.0


def test_a_nan_heading_prior_is_unknown_and_searched(ref):
    frame = view(ref, 260.0, 240.0, 300.0, prior_heading=math.nan)
    m = Pipeline.from_spec(GRADORIENT).locate(frame, ref, frame.position, window_m=120.0)
    assert m.valid and heading_err(m.extras["heading_deg"], 300.0) < 3.0


def test_heading_deg_overrides_the_frame_prior(ref):
    frame = view(ref, 260.0, 240.0, 70.0, prior_heading=10.0)
    m = Pipeline.from_spec("gauss+canny+ncc").locate(
        frame, ref, frame.position, window_m=120.0, heading_deg=70.0
    )
    assert m.valid and err_m(m, frame) < ref.gsd
    assert m.extras["heading_deg"] == 70.0 and m.extras["heading_sigma_deg"] == 0.0
    assert m.extras["scale"] == 1.0 and not m.extras["heading_measured"]


@pytest.mark.parametrize(
    ("kw", "error"),
    [
        ({"heading_sigma_deg": -1.0}, ConfigError),
        ({"heading_sigma_deg": math.nan}, ConfigError),
        ({"scale_sigma": math.inf}, ConfigError),
        ({"heading_deg": math.inf}, InputError),
    ],
)
def test_bad_search_arguments_are_clear_errors(ref, kw, error):
    frame = view(ref, 260.0, 240.0, 0.0)
    with pytest.raises(error, match=next(iter(kw))):
        Pipeline.from_spec(GRADORIENT).locate(frame, ref, frame.position, **kw)


# -- bad input: one clear invalid reason each -----------------------------------------------
@pytest.mark.parametrize("prior", ["at", None])
def test_a_footprint_larger_than_the_whole_reference_is_invalid(ref, prior):
    small = ReferenceMap(ref.image[:80, :80].copy(), ref.transform)
    frame = view(ref, 40.0, 40.0, 0.0)  # 90 x 72 px at the reference GSD
    m = Pipeline.from_spec(GRADORIENT).locate(
        frame, small, frame.position if prior == "at" else None
    )
    assert not m.valid and "larger than the whole reference" in m.reason


def test_a_reference_smaller_than_the_window_still_gives_a_fix(ref):
    part = ReferenceMap(ref.image[:160, :200].copy(), ref.transform)
    frame = view(ref, 100.0, 80.0, 20.0)
    m = Pipeline.from_spec(GRADORIENT).locate(frame, part, frame.position, window_m=500.0)
    assert m.valid and err_m(m, frame) < ref.gsd
    assert m.extras["window"] == (0, 0, 200, 160)


@pytest.mark.parametrize("spec", [GRADORIENT, SIFT, "gauss+canny+ncc"])
@pytest.mark.parametrize("prior", ["at", None])
def test_a_reference_without_texture_is_invalid(ref, spec, prior):
    flat = ReferenceMap(np.full(ref.shape, 120, np.uint8), ref.transform, source="flat.tif")
    frame = view(ref, 260.0, 240.0, 0.0)
    m = Pipeline.from_spec(spec).locate(frame, flat, frame.position if prior else None)
    assert (
        not m.valid
        and m.reason == "reference flat.tif has no texture (a constant image): nothing to match"
    )


def test_the_feature_matcher_on_a_featureless_window_is_invalid(ref):
    img = ref.gray.copy()
    img[:, :300] = 90
    part_flat = ReferenceMap(img, ref.transform)
    frame = view(ref, 400.0, 250.0, 0.0)
    m = Pipeline.from_spec(SIFT).locate(
        frame, part_flat, map_of_pixel(ref, 120.0, 250.0), window_m=100.0
    )
    assert not m.valid and "no texture in the reference window" in m.reason


def test_a_camera_off_centre_principal_point_with_the_feature_matcher(ref):
    cam = dataclasses.replace(CAMERA, cx=140.0, cy=170.0)
    pos = map_of_pixel(ref, 300.0, 200.0)
    img = render_frame_image(ref, pos, 75.0, camera=cam)
    frame = Frame(dataclasses.replace(make_record(0, pos, 60.0), camera=cam), img)
    m = Pipeline.from_spec(SIFT).locate(frame, ref, pos, window_m=120.0)
    assert m.valid and err_m(m, frame) < 2 * ref.gsd
    assert heading_err(m.extras["heading_deg"], 75.0) < 2.0
