"""Checks of the image spaces: filters, edges, features, matchers."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np

from mlauvv.errors import InputError
from mlauvv.testing import _data
from mlauvv.testing._base import Context, check, expect, raises

# -- filters: (H, W) uint8 -> (H, W) uint8 ---------------------------------------------------


def _filter_image() -> np.ndarray:
    return (np.random.default_rng(7).random((48, 64)) * 255).astype(np.uint8)


@check("filters")
def check_filter_keeps_shape_and_uint8(ctx: Context) -> None:
    image = _filter_image()
    out = ctx.make().apply(image)
    expect(out.shape == image.shape and out.dtype == np.uint8, f"got {out.dtype} {out.shape}")
    out = ctx.make().apply(np.dstack([image] * 3))
    expect(out.shape == image.shape, f"a BGR image gave shape {out.shape}, not {image.shape}")


@check("filters")
def check_filter_refuses_bad_input(ctx: Context) -> None:
    for bad in (np.zeros((8, 8), np.float64), np.zeros((8,), np.uint8)):
        with raises(InputError, match=f"filter '{ctx.name}'"):
            ctx.make().apply(bad)


@check("filters")
def check_filter_is_deterministic_and_keeps_its_input(ctx: Context) -> None:
    image = _filter_image()
    f, before = ctx.make(), image.copy()
    expect(np.array_equal(f.apply(image), f.apply(image)), "two runs differ")
    expect(np.array_equal(image, before), "the input image was modified")


@check("filters")
def check_filter_params_round_trip(ctx: Context) -> None:
    params = ctx.make().get_params()
    expect(ctx.make(**params).get_params() == params, f"get_params {params} does not round-trip")


# -- edges: (H, W) uint8 gray -> (H, W) uint8 in {0, 1} ---------------------------------------
# (a class with ``output_kind = "gray"``, such as ``none``, returns the gray image itself)


@check("edges")
def check_edges_dtype_and_shape(ctx: Context) -> None:
    ext, img = ctx.make(), _data.sine_texture()
    out = ctx.call(ext.extract, img)
    expect(out.dtype == np.uint8 and out.shape == img.shape, f"got {out.dtype} {out.shape}")
    if getattr(ctx.factory, "output_kind", "binary") == "gray":
        expect(np.array_equal(out, img), "a gray-output stage must return the gray image")
    else:
        expect(set(np.unique(out).tolist()) <= {0, 1}, "values outside {0, 1}")
        expect(out.any(), "no edge at all on a textured image")
    out_bgr = ctx.call(ext.extract, np.dstack([img, img, img]))
    expect(out_bgr.shape == img.shape and out_bgr.dtype == np.uint8, "a BGR image failed")


@check("edges")
def check_edges_bad_input_is_input_error(ctx: Context) -> None:
    ext = ctx.make()
    for bad in (
        np.zeros((10, 10), np.float32),
        np.zeros((10, 10), np.uint16),
        np.zeros((10, 10, 2), np.uint8),
        np.zeros((10, 10, 4, 1), np.uint8),
    ):
        with raises(InputError):
            ext.extract(bad)


@check("edges")
def check_edges_deterministic(ctx: Context) -> None:
    img = _data.sine_texture(seed=11)
    a = ctx.call(ctx.make().extract, img)
    b = ctx.call(ctx.make().extract, img.copy())
    expect(np.array_equal(a, b), "two runs differ")


# -- features: gray -> (len(feature_names),) float64 ------------------------------------------


@check("features")
def check_features_finite_float64_one_per_name(ctx: Context) -> None:
    ext = ctx.make()
    x = ext.extract(_data.feature_image())
    expect(x.dtype == np.float64 and x.ndim == 1, f"got {x.dtype} of shape {x.shape}")
    names = list(ext.feature_names)
    expect(len(x) == len(names) == len(set(names)), "one value per distinct feature name")
    expect(np.all(np.isfinite(x)), "NaN or infinite features")


@check("features")
def check_features_pure_and_keep_the_image(ctx: Context) -> None:
    ext, image = ctx.make(), _data.feature_image().copy()
    before = image.copy()
    expect(np.array_equal(ext.extract(image), ext.extract(image)), "two runs differ")
    expect(np.array_equal(image, before), "the image was modified")


@check("features")
def check_features_bgr_is_its_gray(ctx: Context) -> None:
    ext, image = ctx.make(), _data.feature_image()
    bgr = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    expect(np.allclose(ext.extract(bgr), ext.extract(image)), "BGR and gray features differ")


@check("features")
def check_features_refuse_bad_images(ctx: Context) -> None:
    for bad in (np.zeros((0, 5), np.uint8), np.zeros((4, 4, 2), np.uint8), "not an image"):
        with raises(InputError):
            ctx.make().extract(bad)


@check("features")
def check_features_constant_frame_finite_or_clear_error(ctx: Context) -> None:
    try:
        x = ctx.make().extract(np.full((288, 360), 90, np.uint8))
    except InputError as exc:
        expect("constant" in str(exc) or "undefined" in str(exc), f"unclear error: {exc}")
    else:
        expect(np.all(np.isfinite(x)), "NaN features for a constant frame")


@check("features")
def check_features_params_are_json(ctx: Context) -> None:
    json.dumps(ctx.make().get_params())


# -- matchers: match(template, search, *, mask=None) -> MatchResult ---------------------------
# A matcher whose class says ``input_kind = "gray"`` (gradorient, sift, orb) is checked on the
# gray texture; the others on its binary Canny edges, as in an edge pipeline.


def _search(ctx: Context) -> np.ndarray:
    gray = getattr(ctx.factory, "input_kind", "edges") == "gray"
    return (_data.search_gray() if gray else _data.search_edges()).copy()


@check("matchers")
def check_matcher_covariance_is_2x2_spd_when_given(ctx: Context) -> None:
    s = _search(ctx)
    cov = ctx.make().match(s[40:90, 70:130], s).covariance
    if cov is not None:
        cov = np.asarray(cov)
        expect(cov.shape == (2, 2) and bool(np.all(np.isfinite(cov))), f"covariance {cov}")
        expect(np.allclose(cov, cov.T) and np.linalg.eigvalsh(cov).min() > 0, "not SPD")


@check("matchers")
def check_matcher_finds_an_exact_cut(ctx: Context) -> None:
    s = _search(ctx)
    res = ctx.make().match(s[40:90, 70:130], s)
    expect(res.valid, f"invalid match: {res.reason}")
    x, y = res.position
    expect(abs(x - 70) <= 1 and abs(y - 40) <= 1, f"found ({x}, {y}), not (70, 40)")


@check("matchers")
def check_matcher_result_types_for_each_dtype(ctx: Context) -> None:
    for dtype in (np.uint8, np.float32, np.float64):
        s = _search(ctx).astype(dtype)
        res = ctx.make().match(s[40:90, 70:130], s)
        x, y = res.position
        expect(isinstance(x, float) and isinstance(y, float), f"{dtype}: position not floats")
        expect(0 <= x <= s.shape[1] - 60 and 0 <= y <= s.shape[0] - 50, f"{dtype}: outside")
        expect(math.isfinite(res.score), f"{dtype}: score {res.score}")
        expect(res.confidence >= 0 and res.runtime_ms >= 0, f"{dtype}: negative confidence/time")


@check("matchers")
def check_matcher_mixed_dtypes(ctx: Context) -> None:
    s = _search(ctx)
    x, y = ctx.make().match(s[40:90, 70:130].astype(np.float32), s).position
    expect(abs(x - 70) <= 1 and abs(y - 40) <= 1, f"found ({x}, {y}), not (70, 40)")


@check("matchers")
def check_matcher_refuses_bad_input(ctx: Context) -> None:
    s = _search(ctx)
    for bad in (np.zeros((5, 5), np.int16), np.zeros((5, 5, 2), np.uint8), np.full((5, 5), np.inf)):
        with raises(InputError, match=f"matcher '{ctx.name}'"):
            ctx.make().match(bad, s)
    with raises(InputError, match="larger than the search image"):
        ctx.make().match(s, s[:20, :20])


@check("matchers")
def check_matcher_undefined_correlation_is_invalid(ctx: Context) -> None:
    res = ctx.make().match(np.zeros((20, 20), np.uint8), _search(ctx))
    expect(not res.valid and res.reason, "a constant template must give an invalid result")


@check("matchers")
def check_matcher_deterministic_and_inputs_untouched(ctx: Context) -> None:
    m, s = ctx.make(), _search(ctx).copy()
    t = s[10:60, 20:90].copy()
    before_s, before_t = s.copy(), t.copy()
    a, b = m.match(t, s), m.match(t, s)
    same = a.position == b.position and a.confidence == b.confidence and a.score == b.score
    expect(same, "two runs differ")
    expect(np.array_equal(s, before_s) and np.array_equal(t, before_t), "inputs were modified")


@check("matchers")
def check_matcher_params_round_trip(ctx: Context) -> None:
    params = ctx.make().get_params()
    expect(ctx.make(**params).get_params() == params, f"get_params {params} does not round-trip")
