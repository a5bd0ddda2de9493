"""``Pipeline.locate``: a frame, turned north-up and scaled from its priors, is matched against the
reference's edges in a window around the prior and becomes a ``Measurement`` in map metres."""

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
from mlauvv.errors import ConfigError, GeoreferenceError, InputError, UnknownPluginError
from mlauvv.framework.core.registry import registries
from mlauvv.framework.core.types import CameraIntrinsics, Frame, ReferenceMap
from mlauvv.framework.evaluation.localize import LocateParams, search_window
from mlauvv.framework.evaluation.pipeline import (
    PAPER_PIPELINES,
    PRESETS,
    Pipeline,
    expand_pipelines,
    paper_pipelines,
)


@pytest.fixture(scope="module")
def ref() -> ReferenceMap:
    return textured_reference(0)


def frame_at(ref, col, row, heading, *, index=0, camera=CAMERA, bgr=False, **rec):
    pos = map_of_pixel(ref, col, row)
    img = render_frame_image(ref, pos, heading, camera=camera)
    if bgr:
        img = np.dstack([img] * 3)
    record = dataclasses.replace(make_record(index, pos, heading, **rec), camera=camera)
    return Frame(record, img)


def error_m(m, frame) -> float:
    return float(np.hypot(*(m.position - np.asarray(frame.position))))


@pytest.mark.parametrize("spec", ["none+canny+ncc", "average+sobel+ncc", "gauss+canny+phase"])
@pytest.mark.parametrize("heading", [0.0, 37.0, 200.0])
def test_a_rotated_scaled_frame_is_located_within_a_reference_pixel(ref, spec, heading):
    frame = frame_at(ref, 260.3, 240.8, heading)
    prior = (frame.position[0] + 18.0, frame.position[1] - 11.0)
    m = Pipeline.from_spec(spec).locate(frame, ref, prior, window_m=120.0)
    assert m.valid, m.reason
    assert m.kind == "absolute" and m.source == spec
    assert error_m(m, frame) < ref.gsd
    assert m.runtime_ms > 0 and m.confidence > 0


def test_without_a_prior_the_whole_reference_is_searched(ref):
    frame = frame_at(ref, 90.0, 420.0, 120.0)
    m = Pipeline.from_spec("gauss+canny+ncc").locate(frame, ref, None)
    assert m.valid and error_m(m, frame) < ref.gsd
    assert m.extras["window"] == (0, 0, ref.shape[1], ref.shape[0])


def test_off_centre_principal_point_is_the_located_point(ref):
    cam = dataclasses.replace(CAMERA, cx=140.0, cy=170.0)
    frame = frame_at(ref, 300.0, 200.0, 75.0, camera=cam)
    m = Pipeline.from_spec("none+canny+ncc").locate(frame, ref, frame.position, window_m=120.0)
    assert m.valid and error_m(m, frame) < ref.gsd


def test_a_bgr_frame_is_accepted(ref):
    frame = frame_at(ref, 300.0, 200.0, 10.0, bgr=True)
    m = Pipeline.from_spec("none+canny+ncc").locate(frame, ref, frame.position)
    assert m.valid and error_m(m, frame) < ref.gsd


def test_covariance_is_isotropic_and_shrinks_with_confidence(ref):
    frame = frame_at(ref, 250.0, 250.0, 0.0)
    p = Pipeline.from_spec("none+canny+ncc")
    m = p.locate(frame, ref, frame.position)
    sigma = math.sqrt(m.covariance[0, 0])
    assert m.covariance[0, 1] == 0 and m.covariance[0, 0] == m.covariance[1, 1]
    params = LocateParams()
    expected = max(params.sigma_min_px, params.sigma_scale_px / m.confidence) * ref.gsd
    assert sigma == pytest.approx(expected)
    noisy = Frame(
        frame.record,
        np.clip(
            frame.image + np.random.default_rng(0).normal(0, 40, frame.image.shape), 0, 255
        ).astype(np.uint8),
    )
    m2 = p.locate(noisy, ref, frame.position)
    assert m2.confidence < m.confidence and m2.covariance[0, 0] >= m.covariance[0, 0]


def test_a_masked_match_also_locates_a_rotated_frame(ref):
    frame = frame_at(ref, 250.0, 250.0, 45.0)
    m = Pipeline.from_spec("none+canny+ncc").locate(
        frame, ref, frame.position, params=LocateParams(use_mask=True)
    )
    assert m.valid and error_m(m, frame) < ref.gsd


def test_reference_edges_are_computed_once_per_pipeline_and_reference(ref):
    p = Pipeline.from_spec("none+canny+ncc")
    frame = frame_at(ref, 250.0, 250.0, 0.0)
    first = p.locate(frame, ref, frame.position)
    second = p.locate(frame, ref, frame.position)
    assert "reference_edges_ms" in first.extras and "reference_edges_ms" not in second.extras
    other = textured_reference(1)
    third = p.locate(frame_at(other, 250.0, 250.0, 0.0), other, frame.position)
    assert "reference_edges_ms" in third.extras  # a new reference is not served stale edges


# -- bad input --------------------------------------------------------------------------------
def test_window_partly_outside_the_reference_is_clipped_and_still_locates(ref):
    frame = frame_at(ref, 60.0, 50.0, 0.0)  # near the top-left corner
    prior = map_of_pixel(ref, 30.0, 30.0)
    m = Pipeline.from_spec("none+canny+ncc").locate(frame, ref, prior, window_m=150.0)
    assert m.valid and error_m(m, frame) < ref.gsd
    x0, y0, _, _ = m.extras["window"]
    assert (x0, y0) == (0, 0)


def test_window_mostly_outside_the_reference_is_invalid_with_a_reason(ref):
    frame = frame_at(ref, 60.0, 50.0, 0.0)
    prior = map_of_pixel(ref, -100.0, 30.0)  # only a sliver of the window is on the map
    m = Pipeline.from_spec("none+canny+ncc").locate(frame, ref, prior, window_m=150.0)
    assert not m.valid and "too little of the search window" in m.reason
    assert np.isnan(m.position).all()


def test_window_wholly_off_the_reference_is_invalid(ref):
    frame = frame_at(ref, 60.0, 50.0, 0.0)
    m = Pipeline.from_spec("none+canny+ncc").locate(
        frame, ref, map_of_pixel(ref, -5000, -5000), window_m=150.0
    )
    assert not m.valid and "too little" in m.reason


def test_frame_larger_than_the_search_window_is_invalid_with_a_reason(ref):
    frame = frame_at(ref, 250.0, 250.0, 0.0)  # ~90 x 72 px at the reference GSD
    m = Pipeline.from_spec("none+canny+ncc").locate(frame, ref, frame.position, window_m=30.0)
    assert not m.valid and "larger than the" in m.reason and "search window" in m.reason


def test_constant_frame_is_invalid_with_a_reason(ref):
    frame = frame_at(ref, 250.0, 250.0, 30.0)
    flat = Frame(frame.record, np.full_like(frame.image, 128))
    m = Pipeline.from_spec("none+canny+ncc").locate(flat, ref, frame.position)
    assert not m.valid and "constant template" in m.reason


def test_constant_reference_region_is_invalid_with_a_reason(ref):
    img = ref.gray.copy()
    img[:, :300] = 90  # the left half of the map is featureless
    blank = ReferenceMap(img, ref.transform)
    frame = frame_at(ref, 400.0, 250.0, 0.0)  # a real view, but the window holds no texture
    m = Pipeline.from_spec("none+sobel+ncc").locate(
        frame, blank, map_of_pixel(ref, 120.0, 250.0), window_m=100.0
    )
    assert not m.valid and "constant search region" in m.reason


@pytest.mark.parametrize("prior", [(np.nan, 4.6e6), (5e5, np.inf), (1.0,), "here"])
def test_non_finite_or_malformed_prior_is_a_clear_error(ref, prior):
    frame = frame_at(ref, 250.0, 250.0, 0.0)
    with pytest.raises(InputError, match="prior position"):
        Pipeline.from_spec("none+canny+ncc").locate(frame, ref, prior)


def test_missing_heading_prior_means_the_heading_is_searched(ref):
    frame = frame_at(ref, 250.0, 250.0, 140.0)
    no_heading = Frame(dataclasses.replace(frame.record, heading=None), frame.image)
    m = Pipeline.from_spec("none+canny+ncc").locate(no_heading, ref, frame.position)
    assert m.valid and error_m(m, frame) < 2 * ref.gsd
    assert abs((m.extras["heading_deg"] - 140.0 + 180.0) % 360.0 - 180.0) < 3.0


@pytest.mark.parametrize("altitude", [math.nan, 0.0, -5.0])
def test_missing_altitude_prior_is_a_clear_error(ref, altitude):
    frame = frame_at(ref, 250.0, 250.0, 0.0)
    bad = Frame(dataclasses.replace(frame.record, altitude=altitude), frame.image)
    with pytest.raises(InputError, match="altitude prior missing"):
        Pipeline.from_spec("none+canny+ncc").locate(bad, ref, frame.position)


@pytest.mark.parametrize("window", [0.0, -10.0, math.nan])
def test_bad_window_size_is_a_clear_error(ref, window):
    frame = frame_at(ref, 250.0, 250.0, 0.0)
    with pytest.raises(ConfigError, match="search window"):
        Pipeline.from_spec("none+canny+ncc").locate(frame, ref, frame.position, window_m=window)


def test_rotated_reference_is_refused(ref):
    c, s = math.cos(0.3) * 0.5, math.sin(0.3) * 0.5
    rotated = ReferenceMap(ref.image, (c, s, s, -c, *ref.transform[4:]))
    frame = frame_at(ref, 250.0, 250.0, 0.0)
    with pytest.raises(GeoreferenceError, match="north-up"):
        Pipeline.from_spec("none+canny+ncc").locate(frame, rotated, frame.position)


def test_unknown_pipeline_names_are_refused_listing_valid_ones():
    with pytest.raises(UnknownPluginError, match="unknown edges plugin 'laplace'.*canny"):
        Pipeline.from_spec("gauss+laplace+ncc")
    with pytest.raises(UnknownPluginError, match="unknown matchers plugin 'sad'.*ncc"):
        expand_pipelines(["gauss+canny+sad"])
    with pytest.raises(ConfigError, match="unknown pipeline or preset 'best'.*paper"):
        expand_pipelines("best")


def test_search_window_is_centred_on_the_prior(ref):
    x0, y0, x1, y1, side = search_window(ref, map_of_pixel(ref, 200.0, 100.0), 50.0)
    assert side == 100 and (x1 - x0, y1 - y0) == (100, 100)
    assert (x0 + x1 - 1) / 2 == pytest.approx(200.0, abs=0.5)
    assert (y0 + y1 - 1) / 2 == pytest.approx(100.0, abs=0.5)


# -- presets ----------------------------------------------------------------------------------
def test_the_paper_nine_are_filters_by_edges_with_ncc_in_table_1_order():
    assert len(PAPER_PIPELINES) == len(set(PAPER_PIPELINES)) == 9
    assert {tuple(p.split("+")) for p in PAPER_PIPELINES} == {
        (f, e, "ncc") for f in ("none", "average", "gauss") for e in ("canny", "sobel", "mlp")
    }
    assert PAPER_PIPELINES[0] == "gauss+canny+ncc" and PAPER_PIPELINES[4] == "average+mlp+ncc"
    assert expand_pipelines("paper") == list(PAPER_PIPELINES)


def test_presets_expand_and_deduplicate():
    got = expand_pipelines(["classical", "none+canny+ncc", "gauss+canny+phase,none+sobel+ncc"])
    assert got == [*PRESETS["classical"], "gauss+canny+phase"]


@pytest.mark.skipif("mlp" not in registries().edges, reason="edge extractor 'mlp' not registered")
def test_the_nine_paper_pipelines_resolve_and_locate(ref):
    frame = frame_at(ref, 250.0, 250.0, 20.0)
    for p in paper_pipelines():
        m = p.locate(frame, ref, frame.position, window_m=120.0)
        assert m.valid or m.reason, p.name
        if m.valid:
            assert np.isfinite(m.position).all()


def test_intrinsics_helper_is_consistent():
    assert CAMERA.gsd(60.0) == pytest.approx(0.125)
    assert isinstance(CAMERA, CameraIntrinsics)
