"""Checks of the motion spaces: visual odometry (``vo``) and fusers (``fusers``)."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np

from mlauvv.errors import InputError
from mlauvv.framework.core.types import Frame, Measurement
from mlauvv.testing import _data
from mlauvv.testing._base import Context, check, expect, raises

# -- vo: estimate(prev, cur) -> Measurement(kind="displacement") ------------------------------


@check("vo")
def check_vo_returns_a_displacement(ctx: Context) -> None:
    m = ctx.make().estimate(*_data.track_pair())
    expect(isinstance(m, Measurement) and m.kind == "displacement", f"got {m!r}")
    expect(math.isfinite(m.runtime_ms) and m.runtime_ms >= 0, f"runtime_ms {m.runtime_ms}")
    if m.valid:
        expect(m.position.shape == (2,) and np.all(np.isfinite(m.position)), "bad position")
        expect(m.covariance is not None, "a valid displacement needs a covariance")
        assert m.covariance is not None
        expect(np.linalg.eigvalsh(m.covariance).min() >= 0, "covariance not positive")
    else:
        expect(m.reason, "an invalid displacement needs a reason")


@check("vo")
def check_vo_same_inputs_same_answer(ctx: Context) -> None:
    a = ctx.make().estimate(*_data.track_pair())
    b = ctx.make().estimate(*_data.track_pair())
    expect(a.valid == b.valid and np.array_equal(a.position, b.position, equal_nan=True), "differ")


@check("vo")
def check_vo_blank_frame_is_invalid_not_an_exception(ctx: Context) -> None:
    prev, cur = _data.track_pair()
    m = ctx.make().estimate(prev, Frame(cur.record, np.full_like(cur.image, 128)))
    expect(not m.valid and m.reason, "a blank frame must give an invalid displacement")


@check("vo")
def check_vo_bad_inputs_name_the_estimator(ctx: Context) -> None:
    prev, cur = _data.track_pair()
    vo = ctx.make()
    with raises(InputError, match=ctx.name):
        vo.estimate(prev, np.zeros((10, 10), np.uint8))
    no_alt = Frame(dataclasses.replace(cur.record, altitude=float("nan")), cur.image)
    with raises(InputError, match=ctx.name):
        vo.estimate(prev, no_alt)


@check("vo")
def check_vo_params_are_json(ctx: Context) -> None:
    json.dumps(ctx.make().get_params())


# -- fusers: initialize / predict / update / estimate -----------------------------------------

START = np.array([500_000.0, 4_600_000.0])


def _disp(d, sd: float = 0.3) -> Measurement:
    return Measurement(np.asarray(d, float), np.eye(2) * sd**2, kind="displacement", source="t")


def _fix(p, sd: float = 2.0) -> Measurement:
    return Measurement(np.asarray(p, float), np.eye(2) * sd**2, confidence=5.0, source="t")


def _track(ctx: Context, seed: int) -> np.ndarray:
    f = ctx.make()
    f.initialize(START, np.eye(2) * 25.0, rng=np.random.default_rng(seed))
    out, truth = [], START.copy()
    for k in range(12):
        truth = truth + np.array([3.0, 0.5])
        f.predict(_disp([3.0, 0.5]))
        f.update(_fix(truth + np.array([1.0, -1.0]) * (k % 3 - 1)))
        out.append(f.estimate().mean)
    return np.array(out)


@check("fusers")
def check_fuser_estimate_is_finite_mean_and_covariance(ctx: Context) -> None:
    f = ctx.make()
    f.initialize(START, np.eye(2) * 25.0, rng=np.random.default_rng(0))
    f.predict(_disp([3.0, 0.0]))
    status = f.update(_fix(START + np.array([3.0, 0.0])))
    est = f.estimate()
    expect(isinstance(status, str) and status, f"update must return a status, got {status!r}")
    expect(est.mean.shape == (2,) and np.all(np.isfinite(est.mean)), "bad mean")
    cov_ok = est.covariance.shape == (2, 2) and np.linalg.eigvalsh(est.covariance).min() >= 0
    expect(cov_ok, "bad covariance")
    err = float(np.linalg.norm(est.mean - (START + np.array([3.0, 0.0]))))
    expect(err < 5.0, f"estimate {err:.1f} m from a 2 m fix")
    json.dumps(f.summary())


@check("fusers")
def check_fuser_tracks_and_the_seed_decides(ctx: Context) -> None:
    a, b = _track(ctx, 4), _track(ctx, 4)
    expect(np.array_equal(a, b), "the same seed gave different estimates")
    err = float(np.linalg.norm(a[-1] - (START + 12 * np.array([3.0, 0.5]))))
    expect(err < 5.0, f"ends {err:.1f} m from a straight track")


@check("fusers")
def check_fuser_takes_invalid_measurements(ctx: Context) -> None:
    f = ctx.make()
    f.initialize(START, None, rng=np.random.default_rng(0))
    f.predict(Measurement.invalid("no texture", kind="displacement", source="t"))
    status = f.update(Measurement.invalid("no match", source="t"))
    expect(status.startswith("no-fix"), f"status {status!r} for an invalid fix")
    expect(np.all(np.isfinite(f.estimate().mean)), "estimate not finite")


@check("fusers")
def check_fuser_misuse_names_the_fuser(ctx: Context) -> None:
    f = ctx.make()
    with raises(InputError, match=ctx.name):
        f.predict(_disp([1.0, 0.0]))  # before initialize
    f.initialize(START, None, rng=np.random.default_rng(0))
    with raises(InputError, match=ctx.name):
        f.update(_disp([1.0, 0.0]))  # a displacement is not a fix
    with raises(InputError, match=ctx.name):
        f.predict(_fix(START))
    with raises(InputError, match=ctx.name):
        f.initialize([np.nan, 0.0], None, rng=np.random.default_rng(0))


@check("fusers")
def check_fuser_params_are_json(ctx: Context) -> None:
    json.dumps(ctx.make().get_params())
