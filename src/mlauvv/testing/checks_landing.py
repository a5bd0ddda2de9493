"""Checks of the ``landing`` space, by role: ``estimate`` (stereo distance), ``detect`` (safe
areas), ``track`` (landing-box tracker). A plugin gets the checks of the role methods it has."""

from __future__ import annotations

import json
import math

import numpy as np

from mlauvv.errors import InputError
from mlauvv.framework.core.stereo_geometry import StereoRig
from mlauvv.testing import _data
from mlauvv.testing._base import Context, check, expect, raises


def _rig() -> StereoRig:
    return StereoRig(_data.STEREO_CAMERA, _data.STEREO_BASELINE_M)


@check("landing")
def check_landing_params_are_json_and_recreate(ctx: Context) -> None:
    p = ctx.make().get_params()
    again = ctx.make(**json.loads(json.dumps(p)))
    expect(json.dumps(again.get_params()) == json.dumps(p), "params do not round-trip")


# -- estimate -------------------------------------------------------------------------------


@check("landing", role="estimate")
def check_estimate_z_equals_fb_over_d(ctx: Context) -> None:
    rig = _rig()
    left, right = _data.shifted_pair(10)
    est = ctx.make().estimate(left, right, rig=rig, box=(60, 40, 200, 160))
    expect(est.valid, f"invalid: {est.reason}")
    expect(abs(est.range_m - rig.fb / 10.0) <= 0.02 * rig.fb / 10.0, f"range {est.range_m}")
    for v in (est.ed_m, est.range_m, est.height_m, est.horizontal_m, est.slope_deg):
        expect(isinstance(v, float) and math.isfinite(v), f"non-finite value {v!r}")
    expect(est.n_inliers >= 6 and est.source.startswith("landing"), "inliers or source")


@check("landing", role="estimate")
def check_estimate_bgr_and_deterministic(ctx: Context) -> None:
    rig = _rig()
    left, right = _data.shifted_pair(10)
    algo = ctx.make()
    a = algo.estimate(np.dstack([left] * 3), np.dstack([right] * 3), rig=rig)
    l0 = left.copy()
    b = algo.estimate(left, right, rig=rig)
    c = algo.estimate(left, right, rig=rig)
    expect(np.array_equal(left, l0), "the left image was modified")
    expect(a.valid and b.range_m == c.range_m, "BGR invalid or two runs differ")
    expect(math.isclose(a.range_m, b.range_m, rel_tol=1e-6), "BGR and gray ranges differ")


@check("landing", role="estimate")
def check_estimate_refuses_bad_images(ctx: Context) -> None:
    rig = _rig()
    left, right = _data.shifted_pair(5)
    for bad in (np.zeros((240, 320), np.float32), np.zeros((240, 320, 2), np.uint8)):
        with raises(InputError, match="stereo right image"):
            ctx.make().estimate(left, bad, rig=rig)
    with raises(InputError, match="one size"):
        ctx.make().estimate(left, right[:-1], rig=rig)


@check("landing", role="estimate")
def check_estimate_marks_invalid_frames(ctx: Context) -> None:
    rig = _rig()
    flat = np.full((240, 320), 77, np.uint8)
    est = ctx.make().estimate(flat, flat, rig=rig)
    expect(not est.valid and est.reason and math.isnan(est.range_m), "a flat pair must be invalid")
    left, right = _data.shifted_pair(5)
    out = ctx.make().estimate(left, right, rig=rig, box=(-5, 0, 40, 40))
    expect(not out.valid and "leaves" in out.reason, "a box leaving the image must be invalid")


# -- detect ---------------------------------------------------------------------------------


@check("landing", role="detect")
def check_detect_boxes_inside_and_ranked(ctx: Context) -> None:
    rig = _rig()
    left, right = _data.shifted_pair(8)
    found = ctx.make().detect(left, right, rig=rig)
    expect(found, "no safe area on a flat textured pair")
    for c in found:
        x, y, w, h = c.box
        expect(x >= 0 and y >= 0 and x + w <= 320 and y + h <= 240, f"box {c.box} leaves")
    scores = [c.score for c in found]
    expect(scores == sorted(scores, reverse=True), "not ranked best first")
    again = ctx.make().detect(left, right, rig=rig)
    expect([c.box for c in again] == [c.box for c in found], "two runs differ")


@check("landing", role="detect")
def check_detect_bad_input(ctx: Context) -> None:
    rig = _rig()
    left, right = _data.shifted_pair(8)
    with raises(InputError):
        ctx.make().detect(left, right[:, :-3], rig=rig)
    flat = np.full((240, 320), 30, np.uint8)
    expect(ctx.make().detect(flat, flat, rig=rig) == [], "a flat pair has no safe area")


# -- track ----------------------------------------------------------------------------------


@check("landing", role="track")
def check_track_follows_a_shift_deterministically(ctx: Context) -> None:
    img = _data.noise_texture((240, 320), 4, 3.0)
    moved = np.roll(img, 5, axis=1)
    runs = []
    for _ in range(2):
        t = ctx.make()
        first = t.track(img, (100, 70, 64, 64))
        expect(first.accepted and first.box == (100, 70, 64, 64), f"start gave {first}")
        runs.append(t.track(moved))
    expect(runs[0] == runs[1] and runs[0].accepted, "two runs differ or the track was lost")
    expect(abs(runs[0].box[0] - 105) <= 3, f"box at x={runs[0].box[0]}, not 105")


@check("landing", role="track")
def check_track_bad_input(ctx: Context) -> None:
    t = ctx.make()
    with raises(InputError):
        t.track(_data.noise_texture((240, 320), 3, 1.5), (300, 0, 64, 64))
    with raises(InputError):
        t.track(np.zeros((10, 10), np.float64), (0, 0, 5, 5))
