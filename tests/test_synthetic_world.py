"""The synthetic world: seeded, lazily rendered, labelled by the papers' precedence, and
geometrically consistent (a frame at the true pose matches the reference at the true place)."""

from __future__ import annotations

import math
from collections import Counter

import cv2
import numpy as np
import pytest

from mlauvv.datasets.synthetic import (
    LABEL_CODES,
    CameraEffects,
    FrameRenderer,
    WorldConfig,
    label_from_fractions,
    render_flight,
)
from mlauvv.datasets.synthetic.world import _cached_world
from mlauvv.errors import ConfigError, InputError
from mlauvv.framework.core.geometry import image_to_ground, warp_north_up
from mlauvv.framework.core.types import LAND_COVER_CLASSES, Flight


@pytest.fixture(scope="module")
def small():
    return render_flight(seed=0, preset="small")


@pytest.fixture(scope="module")
def default():
    return render_flight(seed=0)


def fresh(**kw):
    """A small flight over a coarse (cheap) base raster, built from scratch: the per-process
    world cache is emptied first."""
    _cached_world.cache_clear()
    return render_flight(preset="small", gsd=0.5, **kw)


# --- what a synthetic flight is ------------------------------------------------------------


def test_small_flight_is_a_flight_of_papers_sized_frames_and_a_half_metre_reference(small):
    assert isinstance(small, Flight) and len(small) == 48
    frame = small[0]
    assert frame.image.shape == (288, 360) and frame.image.dtype == np.uint8
    assert frame.gsd == pytest.approx(0.12, abs=0.005)
    assert small.reference.gsd == pytest.approx(0.5)
    assert small.reference.is_north_up
    assert small.crs == "EPSG:32617"


def test_default_preset_is_the_papers_flight(default):
    f = default
    assert len(f) == 1443
    t = f.timestamps()
    track = np.sum(np.hypot(*np.diff(f.truth.positions, axis=0).T))
    assert track == pytest.approx(1000, rel=0.03)  # ~1 km ...
    assert track / (t[-1] - t[0]) == pytest.approx(3.0, rel=0.03)  # ... at 3 m/s
    assert np.median(f.truth.altitude) == pytest.approx(60, abs=1)


def test_records_carry_truth_and_noisy_priors(small):
    truth = small.truth
    pos = small.positions()
    assert np.array_equal(pos, truth.positions)
    heading_err = (np.array([r.heading for r in small.records]) - truth.heading + 180) % 360 - 180
    alt_err = np.array([r.altitude for r in small.records]) - truth.altitude
    # Priors are the truth plus white noise of the configured std (1 deg, 0.5 m): not exact.
    assert 0.3 < np.std(heading_err) < 2.5 and np.abs(heading_err).max() < 6
    assert 0.15 < np.std(alt_err) < 1.2
    assert all(r.label in LAND_COVER_CLASSES for r in small.records)
    assert np.all(np.diff(small.timestamps()) > 0)


def test_frames_are_rendered_only_when_read():
    f = fresh(seed=5)
    assert f.world._rasters == {}  # nothing painted yet
    assert f._reference is None
    f[3]
    assert list(f.world._rasters) == [("flight", f.world.config.gsd)]


def test_small_preset_meets_every_class(small):
    counts = Counter(small.labels())
    assert set(counts) == set(LAND_COVER_CLASSES)


# --- determinism --------------------------------------------------------------------------


def test_same_seed_gives_identical_frames_reference_and_records():
    a = fresh(seed=3, n_frames=12)
    frames_a = [a[i].image for i in (0, 5, 11)]
    ref_a = a.reference.image
    b = fresh(seed=3, n_frames=12)
    assert a.world is not b.world
    assert a.records == b.records
    assert np.array_equal(ref_a, b.reference.image)
    for i, img in zip((0, 5, 11), frames_a, strict=True):
        assert np.array_equal(img, b[i].image)


def test_frames_do_not_depend_on_read_order_or_flight_length(small):
    late_first = small[20].image
    assert np.array_equal(small[2].image, render_flight(seed=0, preset="small")[2].image)
    short = render_flight(seed=0, preset="small", n_frames=21)
    assert np.array_equal(short[20].image, late_first)
    assert short.records == small.records[:21]


def test_different_seeds_give_different_worlds_and_frames():
    one, other = fresh(seed=1, n_frames=3), fresh(seed=2, n_frames=3)
    assert not np.array_equal(one[0].image, other[0].image)
    assert not np.array_equal(one.reference.image, other.reference.image)
    assert not np.allclose(one.positions(), other.positions())


# --- labels -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("fractions", "label"),
    [
        ({"building": 0.03, "crossroad": 0.2, "road": 0.5}, "building"),
        ({"building": 0.01, "crossroad": 0.02, "road": 0.5}, "crossroad"),
        ({"building": 0.01, "crossroad": 0.01, "road": 0.02}, "road"),
        ({"building": 0.019, "road": 0.019, "smooth": 0.962}, "smooth"),
        ({}, "smooth"),
    ],
)
def test_precedence_rule_building_crossroad_road_smooth(fractions, label):
    assert label_from_fractions(fractions, 0.02) == label


def test_label_map_puts_each_feature_in_its_class(small):
    world = small.world
    for b in world.scene.buildings[:5]:
        assert world.label_at(*(b.polygon.mean(0) + world.config.origin)) == "building"
    for p, _ in world.scene.crossings:
        assert world.label_at(*(p + world.config.origin)) == "crossroad"
    # A road point far from every crossing is road; a point far from all features is smooth.
    road = world.scene.roads[0].points
    size = np.array([world.config.width_m, world.config.height_m])
    road = road[np.all((road > 5) & (road < size - 5), axis=1)]
    crossings = np.array([p for p, _ in world.scene.crossings])
    far = road[
        np.argmax(np.min(np.hypot(*(road[:, None] - crossings[None]).transpose(2, 0, 1)), 1))
    ]
    assert world.label_at(*(far + world.config.origin)) == "road"
    lab = world.label_map()
    assert set(np.unique(lab)) <= set(LABEL_CODES.values())


def test_frame_labels_follow_the_true_footprint(small):
    """Recompute each label from the label map at pixels mapped by framework.geometry."""
    world, truth = small.world, small.truth
    cam = small.records[0].camera
    v, u = np.mgrid[1.5 : cam.height : 4, 1.5 : cam.width : 4]
    lab, g = world.label_map(), world.config.gsd
    agree = 0
    for i in range(len(small)):
        gsd = cam.gsd(truth.altitude[i])
        de, dn = image_to_ground(u.ravel() - cam.cx, v.ravel() - cam.cy, truth.heading[i], gsd)
        col = np.floor((truth.positions[i, 0] + de - world.west) / g).astype(int)
        row = np.floor((world.north - truth.positions[i, 1] - dn) / g).astype(int)
        codes = np.bincount(lab[row, col], minlength=len(LAND_COVER_CLASSES)) / col.size
        fractions = {name: codes[LABEL_CODES[name]] for name in LAND_COVER_CLASSES}
        agree += label_from_fractions(fractions, 0.02) == small.records[i].label
    assert agree >= len(small) - 2  # pixel-rounding at a class boundary may flip one or two


def test_default_world_has_every_class_reasonably_represented(default):
    world = default.world
    assert world.config == WorldConfig()
    lab = world.label_map()
    share = np.bincount(lab.ravel(), minlength=4) / lab.size
    for name, code in LABEL_CODES.items():
        assert share[code] > 0.001, name
    flight = default
    counts = Counter(flight.labels())
    for name in LAND_COVER_CLASSES:
        assert counts[name] >= 0.03 * len(flight), (name, counts)


# --- geometry -----------------------------------------------------------------------------


def locate_in_reference(image, heading, frame_gsd, reference, around, radius_m=20.0):
    """Map point of the frame centre found by NCC of its north-up warp in a window of the
    reference around ``around``: the axis-aligned square inscribed in the rotated frame."""
    warped, _ = warp_north_up(image, heading, frame_gsd, reference.gsd)
    h, w = warped.shape
    side = int(min(image.shape) * frame_gsd / reference.gsd / math.sqrt(2)) - 2
    cy, cx = (h - 1) / 2, (w - 1) / 2
    y0, x0 = round(cy - side / 2), round(cx - side / 2)
    tpl = warped[y0 : y0 + side, x0 : x0 + side]
    pc, pr = reference.map_to_pixel(*around)
    r = round(radius_m / reference.gsd)
    c0, r0 = round(float(pc) - r - side / 2), round(float(pr) - r - side / 2)
    win = reference.gray[r0 : r0 + side + 2 * r, c0 : c0 + side + 2 * r]
    score = cv2.matchTemplate(win, tpl, cv2.TM_CCOEFF_NORMED)
    _, best, _, (lc, lr) = cv2.minMaxLoc(score)
    col = c0 + lc + (side - 1) / 2 - (x0 + (side - 1) / 2 - cx)
    row = r0 + lr + (side - 1) / 2 - (y0 + (side - 1) / 2 - cy)
    e, n = reference.pixel_to_map(col, row)
    return np.array([float(e), float(n)]), best


@pytest.mark.parametrize("heading", [0.0, 37.0, 211.5])
def test_frame_at_a_known_pose_matches_the_reference_at_the_truth(small, heading):
    world, ref = small.world, small.reference
    shift = np.array(small.metadata["reference_misregistration_m"])
    cam = small.records[0].camera
    # Beside the road crossing nearest the world centre (distinct in both dates; roofs are
    # not: the reference's sun lights the other side of each gable).
    centre = np.array([world.config.width_m, world.config.height_m]) / 2
    cross = np.array([p for p, _ in world.scene.crossings])
    spot = cross[np.argmin(np.hypot(*(cross - centre).T))]
    truth = spot + world.config.origin + np.array([7.0, -5.0])
    renderer = FrameRenderer(world.raster("flight"), cam, CameraEffects(), detail_seed=1)
    img = renderer.render(tuple(truth), heading, 58.0, rng=np.random.default_rng(0))
    found, score = locate_in_reference(
        img, heading, cam.gsd(58.0), ref, truth + np.array([5.0, 5.0])
    )
    # The reference shows the world displaced by its (known) misregistration.
    assert np.hypot(*(found - truth - shift)) < 1.0, (found - truth, shift)
    assert score > 0.6


def test_flight_frames_match_the_reference_around_their_ground_truth(small):
    shift = np.array(small.metadata["reference_misregistration_m"])
    errors = []
    for i in range(0, len(small), 4):
        frame, t = small[i], small.truth
        gsd = frame.camera.gsd(t.altitude[i])
        found, _ = locate_in_reference(
            frame.image, t.heading[i], gsd, small.reference, t.positions[i]
        )
        errors.append(np.hypot(*(found - t.positions[i] - shift)))
    # Frames along a bare road slide along it (aperture problem): judge the typical frame.
    assert np.median(errors) < 1.0, np.round(errors, 2)


# --- bad options --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"preset": "nowhere"}, "unknown preset 'nowhere'; valid: default, lawnmower, small"),
        ({"n_frames": 0}, "n_frames must be >= 1, got 0"),
        ({"n_frames": -5}, "n_frames must be >= 1, got -5"),
        ({"seed": -1}, "seed must be a non-negative integer"),
        ({"seed": 1.5}, "seed must be a non-negative integer"),
        ({"n_frames": 5000, "preset": "small"}, "(at most"),
        ({"wingspan": 3}, "unknown option 'wingspan'"),
    ],
)
def test_bad_options_are_named(kw, message):
    with pytest.raises(ConfigError, match=message.replace("(", r"\(")):
        render_flight(**kw)


def test_reading_past_the_last_frame_is_an_error(small):
    with pytest.raises(IndexError):
        small[48]
    with pytest.raises(InputError, match="no frame 99"):
        small.true_label(99)


# --- camera effects -----------------------------------------------------------------------


def test_camera_effects_vignetting_noise_and_exposure(small):
    world, cam = small.world, small.records[0].camera
    pose = (tuple(small.truth.positions[10]), float(small.truth.heading[10]), 60.0)
    plain = CameraEffects(noise_std=0.0, blur_sigma=(0.0, 0.0), vignetting=0.0, detail=False)
    base = FrameRenderer(world.raster("flight"), cam, plain)
    clean = base.render(*pose, rng=np.random.default_rng(0)).astype(float)
    vig = FrameRenderer(
        world.raster("flight"),
        cam,
        CameraEffects(noise_std=0.0, blur_sigma=(0.0, 0.0), vignetting=0.25, detail=False),
    )
    ratio = (vig.render(*pose, rng=np.random.default_rng(0)) + 0.5) / (clean + 0.5)
    assert np.median(ratio[:8, :8]) == pytest.approx(0.75, abs=0.03)  # corners darkened ...
    assert np.median(ratio[140:148, 176:184]) == pytest.approx(1.0, abs=0.02)  # ... not the centre
    brighter = base.render(*pose, exposure=1.2, rng=np.random.default_rng(0)).astype(float)
    assert np.median(brighter[clean > 20] / clean[clean > 20]) == pytest.approx(1.2, abs=0.02)
    noisy = FrameRenderer(
        world.raster("flight"),
        cam,
        CameraEffects(noise_std=4.0, blur_sigma=(0.0, 0.0), vignetting=0.0, detail=False),
    )
    a, b = (noisy.render(*pose, rng=np.random.default_rng(s)).astype(float) for s in (1, 2))
    assert np.std(a - b) == pytest.approx(4.0 * math.sqrt(2), rel=0.15)
    # Exposure and yaw wander along the flight: frames are not all equally bright.
    assert np.ptp(small.truth.exposure) > 0.02
