"""Flights rendered over an orthophoto (``datasets.overmap``) and the perspective camera.

Geometry is checked against independent sampling of the world image: the principal point of a
level frame sees the truth position, a tilted frame's pixels see what the pinhole homography
predicts (and that homography agrees with the closed-form footprint of a pitched or rolled
camera). Priors carry the errors asked for; truth stays the point below the camera.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from mlauvv.datasets.flightsource import OvermapFlightSource, parse_flight_source
from mlauvv.datasets.overmap import as_world_raster, crop_reference, overlap, render_overmap
from mlauvv.datasets.synthetic import FrameRenderer, World, WorldConfig, frame_to_raster_matrix
from mlauvv.datasets.synthetic.camera import CameraEffects
from mlauvv.datasets.synthetic.projection import (
    frame_to_ground_homography,
    ground_to_raster,
    principal_ground_point,
)
from mlauvv.errors import ConfigError, GeoreferenceError
from mlauvv.framework.core.types import CameraIntrinsics, ReferenceMap

WEST, NORTH = 500000.0, 4000000.0
CLEAN = dict(
    noise_std=0.0,
    blur_sigma=(0.0, 0.0),
    vignetting=0.0,
    motion_blur_px=(0.0, 0.0),
    exposure_jitter=0.0,
)


def texture(seed: int, size: tuple[int, int] = (480, 640), sigma: float = 3.0) -> np.ndarray:
    """Smooth random gray texture (smooth so that bilinear sampling is nearly exact)."""
    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur(rng.standard_normal(size).astype(np.float32), (0, 0), sigma)
    img = (img - img.min()) / (img.max() - img.min()) * 230 + 10
    return img.astype(np.uint8)


def ortho(img: np.ndarray, gsd: float = 1.0, west: float = WEST, north: float = NORTH):
    return ReferenceMap(img, (gsd, 0.0, 0.0, -gsd, west + gsd / 2, north - gsd / 2), "EPSG:32614")


def sample(ref: ReferenceMap, e: float, n: float) -> float:
    col, row = ref.map_to_pixel(e, n)
    patch = cv2.getRectSubPix(ref.image.astype(np.float32), (1, 1), (float(col), float(row)))
    return float(patch[0, 0])


@pytest.fixture(scope="module")
def world() -> ReferenceMap:
    return ortho(texture(1))


def small(**kw):
    """Options of a small, fast flight: odd frame size so the principal point is a pixel."""
    base = dict(
        altitude=80.0, width=61, height=49, focal_px=80.0, n_frames=12, speed=10.0, margin_m=5
    )
    return {**base, **kw}


def test_level_frames_see_the_truth_position_at_their_principal_point(world):
    fl = render_overmap(
        world, world, seed=3, **small(pitch_jitter_deg=0, roll_jitter_deg=0, **CLEAN)
    )
    cam = fl.records[0].camera
    assert (cam.cx, cam.cy) == (30.0, 24.0)
    for frame in fl:
        e, n = frame.position
        assert float(frame.image[24, 30]) == pytest.approx(sample(world, e, n), abs=1.5)
    # and the frame is the world around it: a pixel 10 px right of the centre of a frame
    # heading north lies 10 * gsd metres east.
    head = fl.truth.heading
    i = int(np.argmin(np.abs((head + 180) % 360 - 180)))  # the frame closest to north-up
    img = fl[i].image
    gsd = fl.truth.altitude[i] / cam.fx
    psi = math.radians(head[i])
    e, n = fl.truth.positions[i]
    de, dn = 10 * gsd * math.cos(psi), -10 * gsd * math.sin(psi)
    assert float(img[24, 40]) == pytest.approx(sample(world, e + de, n + dn), abs=2.0)


def test_nadir_homography_is_the_affine_map_of_the_nadir_renderer():
    cam = CameraIntrinsics(300.0, 300.0, 179.5, 143.5, 360, 288)
    h = ground_to_raster(0.5, 1000.0, 9000.0) @ frame_to_ground_homography(
        (1200.0, 8800.0), 37.0, 120.0, cam
    )
    a = frame_to_raster_matrix((1200.0, 8800.0), 37.0, 120.0 / 300.0, cam, 0.5, 1000.0, 9000.0)
    assert np.allclose(h / h[2, 2], np.vstack([a, [0, 0, 1]]), atol=1e-9)


@pytest.mark.parametrize("heading", [0.0, 90.0, 215.0])
def test_pitch_moves_the_footprint_ahead_and_roll_to_the_left(heading):
    cam = CameraIntrinsics(400.0, 400.0, 199.5, 149.5, 400, 300)
    h, pos = 150.0, (0.0, 0.0)
    psi = math.radians(heading)
    fwd = np.array([math.sin(psi), math.cos(psi)])
    left = np.array([-math.cos(psi), math.sin(psi)])
    for pitch, roll in ((6.0, 0.0), (0.0, 6.0), (-4.0, 3.0)):
        got = np.array(principal_ground_point(pos, heading, h, cam, pitch=pitch, roll=roll))
        # The principal ray: forward tan(pitch) and, after the roll about that tilted forward
        # axis, left tan(roll) / cos(pitch) per metre of height.
        t = math.radians(pitch)
        r = math.radians(roll)
        want = h * (math.tan(t) * fwd + math.tan(r) / math.cos(t) * left)
        assert np.allclose(got, want, atol=1e-6), (pitch, roll)
    # The image top row of a pitched camera sees the ground at h * tan(pitch + half-angle):
    # a trapezoid, wider at the far edge.
    top = frame_to_ground_homography(pos, heading, h, cam, pitch=10.0) @ [cam.cx, 0.0, 1.0]
    far = h * math.tan(math.radians(10.0) + math.atan(cam.cy / cam.fy))
    assert np.allclose(top[:2] / top[2], far * fwd, atol=1e-6)
    corners = [(0, 0), (cam.width - 1, 0), (0, cam.height - 1), (cam.width - 1, cam.height - 1)]
    g = frame_to_ground_homography(pos, heading, h, cam, pitch=10.0)
    pts = [(g @ [u, v, 1.0])[:2] / (g @ [u, v, 1.0])[2] for u, v in corners]
    width_far, width_near = np.hypot(*(pts[1] - pts[0])), np.hypot(*(pts[3] - pts[2]))
    assert width_far > 1.1 * width_near


def test_tilted_frames_show_what_the_homography_predicts(world):
    fl = render_overmap(
        world, world, seed=5, **small(pitch_jitter_deg=8, roll_jitter_deg=8, **CLEAN)
    )
    cam = fl.records[0].camera
    assert np.abs(fl.truth.pitch).max() > 3 and np.abs(fl.truth.roll).max() > 3
    moved = []
    for i, frame in enumerate(fl):
        pitch, roll = fl.truth.attitude(i)
        pos, head, alt = fl.truth.positions[i], fl.truth.heading[i], fl.truth.altitude[i]
        g = frame_to_ground_homography(pos, head, alt, cam, pitch=pitch, roll=roll)
        for u, v in ((30, 24), (5, 5), (55, 8), (10, 44), (50, 40)):
            p = g @ [u, v, 1.0]
            assert float(frame.image[v, u]) == pytest.approx(
                sample(world, p[0] / p[2], p[1] / p[2]), abs=1.5
            )
        c = principal_ground_point(pos, head, alt, cam, pitch=pitch, roll=roll)
        moved.append(math.hypot(c[0] - pos[0], c[1] - pos[1]))
    # The truth in the records stays the point below the camera, not the one seen at the centre.
    assert np.allclose(fl.positions(), fl.truth.positions)
    assert max(moved) > alt * math.tan(math.radians(3))


def test_a_tilted_synthetic_frame_centre_equals_a_level_frame_over_the_seen_point():
    w = World.generate(0, WorldConfig(width_m=200.0, height_m=200.0))
    cam = CameraIntrinsics(500.0, 500.0, 180.0, 144.0, 361, 289)
    plain = CameraEffects(noise_std=0.0, blur_sigma=(0.0, 0.0), vignetting=0.0, detail=False)
    r = FrameRenderer(w.raster("flight"), cam, plain)
    e0, n0 = w.config.origin
    pos, head, alt = (e0 + 100.0, n0 + 100.0), 30.0, 50.0
    tilted = r.render(pos, head, alt, pitch=7.0, roll=-5.0, rng=np.random.default_rng(0))
    seen = principal_ground_point(pos, head, alt, cam, pitch=7.0, roll=-5.0)
    level = r.render(seen, head, alt, rng=np.random.default_rng(0))
    below = r.render(pos, head, alt, rng=np.random.default_rng(0))
    assert abs(int(tilted[144, 180]) - int(level[144, 180])) <= 1
    assert not np.array_equal(tilted, below)


def test_motion_blur_smears_along_the_direction_of_travel():
    cam = CameraIntrinsics(100.0, 100.0, 49.5, 39.5, 100, 80)
    pos, alt = (WEST + 50.0, NORTH - 50.0), 50.0  # 0.5 m/px, as the world
    x = np.arange(200, dtype=float)
    wave = (128 + 100 * np.sin(2 * math.pi * x / 7)).astype(np.uint8)
    across = ortho(np.tile(wave, (200, 1)), gsd=0.5)  # varies along image x (east, heading 0)
    along = ortho(np.tile(wave[:, None], (1, 200)), gsd=0.5)  # varies along image y

    def contrast(ref: ReferenceMap, blur: float) -> float:
        fx = CameraEffects(0.0, (0.0, 0.0), 0.0, False, False, (blur, blur))
        r = FrameRenderer(as_world_raster(ref, False), cam, fx)
        f = r.render(pos, 0.0, alt, motion_angle_deg=90.0, rng=np.random.default_rng(0))
        return float(f.astype(float)[10:-10, 10:-10].std())

    # Moving to the image right: stripes across the motion wash out, stripes along it stay.
    assert contrast(across, 7.0) < 0.2 * contrast(across, 0.0)
    assert contrast(along, 7.0) == pytest.approx(contrast(along, 0.0), rel=0.02)


def test_heading_priors_carry_the_error_asked_for_and_altitude_priors_the_bias(world):
    opts = small(n_frames=400, speed=0.5, heading_prior_std_deg=7.0)
    fl = render_overmap(world, world, seed=2, **opts, altitude_prior_bias_m=-6.0)
    prior = np.array([r.heading for r in fl.records])
    err = (prior - fl.truth.heading + 180) % 360 - 180
    assert err.std() == pytest.approx(7.0, rel=0.12)
    assert abs(err.mean()) < 1.5
    alt = np.array([r.altitude for r in fl.records]) - fl.truth.altitude
    assert alt.mean() == pytest.approx(-6.0, abs=0.5)
    assert alt.std() == pytest.approx(2.0, rel=0.15)  # the default altitude noise
    none = render_overmap(world, world, seed=2, **opts, heading_prior=False)
    assert all(r.heading is None for r in none.records)
    # Same seed, same truth and altitude priors, whatever the heading option.
    assert np.array_equal(none.truth.positions, fl.truth.positions)
    assert [r.altitude for r in none.records] == pytest.approx(
        [r.altitude + 6.0 + 5.0 for r in fl.records]  # its bias: the default 5 m
    )


def test_seeds_fly_different_paths_inside_the_overlap(world):
    ref = ortho(texture(9, (300, 400)), west=WEST + 100.0, north=NORTH - 50.0)
    box = overlap(world, ref)
    assert box == (WEST + 100.0, NORTH - 350.0, WEST + 500.0, NORTH - 50.0)
    paths = []
    for traj in ("lawnmower", "straight", "loop", "wander"):
        for seed in (1, 2):
            fl = render_overmap(world, ref, seed=seed, **small(trajectory=traj, n_frames=30))
            p = fl.positions()
            half = 0.5 * math.hypot(61, 49) * 80.0 / 80.0
            assert np.all(p[:, 0] - half > box[0]) and np.all(p[:, 0] + half < box[2])
            assert np.all(p[:, 1] - half > box[1]) and np.all(p[:, 1] + half < box[3])
            paths.append(p)
            e0, n0, e1, n1 = fl.reference.extent()
            assert (e0, n0, e1, n1) == pytest.approx(box)
    assert not np.allclose(paths[0], paths[1])


def test_the_reference_crop_keeps_its_georeference(world):
    ref = ortho(texture(4, (300, 400)), gsd=2.0, west=WEST - 200.0, north=NORTH + 100.0)
    box = overlap(world, ref)
    crop = crop_reference(ref, box)
    for e, n in ((box[0] + 3, box[1] + 3), (box[2] - 7, box[3] - 5)):
        assert sample(crop, e, n) == pytest.approx(sample(ref, e, n), abs=1e-3)
    assert crop.extent()[0] <= box[0] and crop.extent()[2] >= box[2]


def test_bad_geometry_is_one_clear_error(world):
    far = ortho(texture(4, (100, 100)), west=WEST + 5000.0)
    with pytest.raises(GeoreferenceError, match="do not overlap"):
        render_overmap(world, far, **small())
    with pytest.raises(ConfigError, match="footprint .* does not fit"):
        render_overmap(world, world, **small(altitude=800.0))
    with pytest.raises(ConfigError, match="at most .* fit"):
        render_overmap(world, world, **small(trajectory="straight", n_frames=200, speed=20.0))
    other = ReferenceMap(world.image, world.transform, "EPSG:32615")
    with pytest.raises(GeoreferenceError, match="EPSG:32615"):
        render_overmap(world, other, **small())


def test_the_overmap_flight_source_form(tmp_path, world):
    w, r = tmp_path / "w.png", tmp_path / "r.png"
    for p, ref in ((w, world), (r, ortho(texture(7)))):
        cv2.imwrite(str(p), ref.image)
        p.with_suffix(".pgw").write_text("\n".join(repr(v) for v in ref.transform))
    src = parse_flight_source(f"overmap:{w}:{r}:seed=4:altitude=80:frames=3:width=61:height=49")
    assert src == OvermapFlightSource(
        str(w), str(r), 4, (("altitude", 80.0), ("n_frames", 3), ("width", 61), ("height", 49))
    )
    fl = src.open()
    assert len(fl) == 3 and fl[0].image.shape == (49, 61) and fl.seed == 4
    assert src.key.startswith("overmap:")
    for bad, msg in (
        (f"overmap:{w}", "expected overmap:WORLD:REFERENCE"),
        (f"overmap:{w}:{r}:altitude", "not NAME=VALUE"),
        (f"overmap:{w}:{r}:altitude=high", "is not a float"),
        (f"overmap:{w}:{r}:colour=1", "unknown option 'colour'"),
        (f"overmap:{w}:{r}:seed=x", "seed must be an integer"),
    ):
        with pytest.raises(ConfigError, match=msg):
            parse_flight_source(bad)
