"""Visual odometry: known synthetic motions, the paper's fundamental-matrix model, real pairs."""

from __future__ import annotations

import csv
import dataclasses
import math

import cv2
import numpy as np
import pytest

from mlauvv.errors import ConfigError, InputError, UnknownPluginError
from mlauvv.framework.core.geometry import image_to_ground
from mlauvv.framework.core.imageio import read_image
from mlauvv.framework.core.registry import registries
from mlauvv.framework.core.types import CameraIntrinsics, Frame, FrameRecord
from mlauvv.plugins.vo import motion_from_fundamental

CAM = CameraIntrinsics(fx=600, fy=600, cx=179.5, cy=143.5, width=360, height=288)
ALT = 60.0  # -> 0.1 m/px
MAP_GSD = 0.1


@pytest.fixture(scope="module")
def ground():
    """A multi-scale random texture, 140 x 140 m at 0.1 m/px, north up."""
    rng = np.random.default_rng(0)
    acc = np.zeros((1400, 1400), np.float32)
    for s in (1.0, 3.0, 9.0):
        noise = rng.standard_normal(acc.shape).astype(np.float32)
        acc += cv2.GaussianBlur(noise, (0, 0), s) * s
    acc = (acc - acc.mean()) / acc.std()
    return np.clip(128 + 40 * acc, 0, 255).astype(np.uint8)


def render(ground, e, n, heading, index=0, alt=ALT, with_heading=True):
    """The frame a nadir camera at map offset ``(e, n)`` m from the map centre would see."""
    gsd = CAM.gsd(alt)
    cols = [image_to_ground(du, dv, heading, gsd) for du, dv in ((1, 0), (0, 1))]
    a = np.array([[c[0] / MAP_GSD, -c[1] / MAP_GSD] for c in cols]).T
    centre = np.array(
        [(ground.shape[1] - 1) / 2 + e / MAP_GSD, (ground.shape[0] - 1) / 2 - n / MAP_GSD]
    )
    m = np.hstack([a, (centre - a @ [CAM.cx, CAM.cy])[:, None]])
    img = cv2.warpAffine(
        ground, m, (CAM.width, CAM.height), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
    )
    rec = FrameRecord(
        index=index,
        timestamp=float(index),
        camera=CAM,
        altitude=alt,
        heading=heading if with_heading else None,
        position=(e, n),
    )
    return Frame(rec, img)


MOTIONS = [  # (e, n, heading) of the second frame; the first is at (0, 0) heading 30
    (12.0, 5.0, 30.0),
    (-8.0, 10.0, 38.0),
    (3.0, -14.0, 22.0),
]


@pytest.mark.parametrize("name", ["orb", "sift", "klt"])
@pytest.mark.parametrize("model", ["affine", "homography"])
@pytest.mark.parametrize("motion", MOTIONS)
def test_known_shift_and_rotation_are_recovered(ground, name, model, motion):
    e, n, heading = motion
    prev, cur = render(ground, 0, 0, 30.0), render(ground, e, n, heading, index=1)
    m = registries().vo.create(name, model=model).estimate(prev, cur)
    assert m.valid, m.reason
    assert m.kind == "displacement"
    np.testing.assert_allclose(m.position, [e, n], atol=0.3)
    assert m.extras["dheading_deg"] == pytest.approx(heading - 30.0, abs=0.5)
    assert m.extras["scale"] == pytest.approx(1.0, abs=0.01)
    sd = np.sqrt(np.linalg.eigvalsh(m.covariance))
    assert np.all(sd > 0) and np.all(sd < 2.0)
    assert m.runtime_ms > 0


def test_klt_without_heading_priors_searches_rotations(ground):
    prev = render(ground, 0, 0, 30.0, with_heading=False)
    cur = render(ground, 6.0, 8.0, 48.0, index=1, with_heading=False)
    m = registries().vo.create("klt").estimate(prev, cur)
    assert m.valid, m.reason
    # No heading prior: the displacement is in the prev image's axes (heading taken as 0).
    assert m.extras["heading_prior"] is False
    expected = image_to_ground(*_image_offset(6.0, 8.0, 30.0), 0.0, 1.0)
    np.testing.assert_allclose(m.position, expected, atol=0.3)
    assert m.extras["dheading_deg"] == pytest.approx(18.0, abs=0.5)


def _image_offset(e, n, heading):
    from mlauvv.framework.core.geometry import ground_to_image

    return ground_to_image(e, n, heading, 1.0)


def test_altitude_change_shows_as_scale(ground):
    prev, cur = render(ground, 0, 0, 30.0), render(ground, 5.0, 0.0, 30.0, index=1, alt=54.0)
    m = registries().vo.create("sift").estimate(prev, cur)
    assert m.valid
    assert m.extras["scale"] == pytest.approx(60.0 / 54.0, abs=0.01)
    np.testing.assert_allclose(m.position, [5.0, 0.0], atol=0.3)


def test_eight_point_fundamental_recovers_motion_of_a_3d_scene():
    """Eqs. 1-2 on a non-planar scene (flat ground is degenerate for F)."""
    rng = np.random.default_rng(1)
    k = CAM.K
    pts = np.column_stack(
        [rng.uniform(-25, 25, 300), rng.uniform(-20, 20, 300), rng.uniform(40, 60, 300)]
    )
    yaw = math.radians(8.0)
    r = np.array([[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]])
    centre = np.array([4.0, -3.0, 0.0])  # camera 2 centre in camera 1 coordinates (m)
    t = -r @ centre

    def project(x):
        q = x @ k.T
        return (q[:, :2] / q[:, 2:3]).astype(np.float32)

    p0, p1 = project(pts), project(pts @ r.T + t)
    p1 += rng.normal(0, 0.2, p1.shape).astype(np.float32)
    fit = motion_from_fundamental(p0, p1, k, k, float(np.median(pts[:, 2])), 1.0)
    np.testing.assert_allclose(fit.cam_px, centre[:2], atol=0.3)
    assert fit.rotation_deg == pytest.approx(8.0, abs=0.3)
    assert fit.inliers.sum() > 250


@pytest.mark.parametrize("name", ["orb", "sift", "klt"])
def test_fundamental_model_runs_and_reports(ground, name):
    prev, cur = render(ground, 0, 0, 30.0), render(ground, 12.0, 5.0, 40.0, index=1)
    m = registries().vo.create(name, model="fundamental").estimate(prev, cur)
    # Planar scene: F is degenerate, so only the rotation (from R) is asked to be right.
    if m.valid:
        assert m.extras["model"] == "fundamental"
        assert m.extras["dheading_deg"] == pytest.approx(10.0, abs=3.0)
    else:
        assert "fundamental" in m.reason or "RANSAC" in m.reason


@pytest.mark.parametrize("name", ["orb", "sift", "klt"])
def test_blank_frame_is_invalid_with_reason(ground, name):
    prev = render(ground, 0, 0, 30.0)
    blank = Frame(prev.record, np.full((CAM.height, CAM.width), 128, np.uint8))
    m = registries().vo.create(name).estimate(prev, blank)
    assert not m.valid and "blank" in m.reason
    assert m.kind == "displacement"


@pytest.mark.parametrize("name", ["orb", "sift", "klt"])
def test_blurred_frame_is_invalid_with_reason(ground, name):
    prev, cur = render(ground, 0, 0, 30.0), render(ground, 12.0, 5.0, 30.0, index=1)
    blurred = Frame(cur.record, cv2.GaussianBlur(cur.image, (0, 0), 25))
    m = registries().vo.create(name).estimate(prev, blurred)
    assert not m.valid
    # SIFT finds 8 blobs in the blur, and RANSAC may collapse onto them: refused, not raised.
    assert any(w in m.reason for w in ("too few", "blank", "degenerate similarity"))


def test_unrelated_frames_are_invalid(ground):
    prev = render(ground, -50, -50, 0.0)
    other = render(ground, 50, 50, 0.0, index=1)
    m = registries().vo.create("orb").estimate(prev, other)
    assert not m.valid and "too few" in m.reason


def test_bad_inputs_are_refused(ground):
    prev = render(ground, 0, 0, 30.0)
    vo = registries().vo.create("orb")
    with pytest.raises(InputError, match="Frame"):
        vo.estimate(prev, prev.image)
    with pytest.raises(UnknownPluginError, match="affine"):
        registries().vo.create("orb", model="essential").estimate(prev, prev)
    with pytest.raises(ConfigError, match="ratio"):
        registries().vo.create("sift", ratio=1.5).estimate(prev, render(ground, 1, 1, 30.0))
    zero_alt = Frame(FrameRecord(index=3, timestamp=0, camera=CAM, altitude=0.0), prev.image)
    with pytest.raises(InputError, match="altitude"):
        vo.estimate(prev, zero_alt)


# ---------------------------------------------------------------- real data


def _real_pairs(data_dir, ds, folder, pairs):
    path = data_dir / ds / "frames_gps.csv"
    if not path.is_file():
        pytest.skip(f"{path} not found")
    rows = list(csv.DictReader(path.open()))
    out = []
    for i in pairs:
        frames = []
        for j in (i, i + 1):
            row = rows[j]
            img = read_image(data_dir / ds / folder / row["file"], gray=True)
            h, w = img.shape
            cam = CameraIntrinsics.from_focal_mm(*_CAMERAS[ds], 6.17 * h / w, w, h)
            alt = 0.099 * cam.fx if ds == "seneca" else float(row["rel_alt_m"])
            rec = FrameRecord(
                index=j,
                timestamp=float(j),
                camera=cam,
                altitude=alt,
                heading=45.0 if ds == "brighton" else None,
                position=(float(row["utm_e"]), float(row["utm_n"])),
                name=row["file"],
            )
            frames.append(Frame(rec, img))
        out.append(frames)
    return out


# focal mm, sensor width mm (notes.txt); Seneca altitude from its measured 0.099 m/px GSD.
_CAMERAS = {"seneca": (4.3, 6.17), "brighton": (3.61, 6.17)}


@pytest.mark.realdata
def test_brighton_consecutive_pairs_against_gps(data_dir):
    # The image top points NE in all three strips: the logged yaw flips to -135 in the middle
    # strip but the content does not turn (SIFT finds ~4 deg between DJI_0023 and DJI_0024).
    pairs = _real_pairs(data_dir, "brighton", "frames_2000", [2, 3, 13, 14])
    vo = registries().vo.create("sift")
    errors = []
    for prev, cur in pairs:
        m = vo.estimate(prev, cur)
        assert m.valid, m.reason
        errors.append(np.linalg.norm(m.position - np.subtract(cur.position, prev.position)))
    print(f"brighton sift: error vs GPS displacement (m) {np.round(errors, 2)}")
    # Loose sanity bound: steps are ~13.5 m; consumer GPS and nominal intrinsics.
    assert np.median(errors) < 3.0


@pytest.mark.realdata
def test_seneca_consecutive_pairs_magnitude_against_gps(data_dir):
    # Seneca has no heading: compare step lengths (the direction needs the mount angle).
    pairs = _real_pairs(data_dir, "seneca", "frames_900", [0, 5, 18, 28])
    vo = registries().vo.create("orb")
    errors = []
    for prev, cur in pairs:
        m = vo.estimate(prev, cur)
        assert m.valid, m.reason
        gps = np.linalg.norm(np.subtract(cur.position, prev.position))
        errors.append(abs(np.linalg.norm(m.position) - gps))
        assert m.extras["heading_prior"] is False
    print(f"seneca orb: |step| error vs GPS (m) {np.round(errors, 2)}")
    # Loose sanity bound: ~25 m steps, altitude only known to ~10 %, GPS 2-5 m.
    assert np.median(errors) < 8.0


def test_sift_contrast_threshold_finds_keypoints_on_low_contrast_ground(ground):
    """OpenCV's default SIFT threshold (0.04) leaves too few keypoints on smooth fields."""
    faint = (100 + (ground.astype(np.int16) - 128) // 8).astype(np.uint8)  # gray std ~5
    prev, cur = render(faint, 0, 0, 30.0), render(faint, 3.0, 2.0, 32.0, index=1)
    default = registries().vo.create("sift", contrast_threshold=0.04).estimate(prev, cur)
    tuned = registries().vo.create("sift").estimate(prev, cur)
    assert not default.valid and "too few" in default.reason
    assert tuned.valid, tuned.reason
    np.testing.assert_allclose(tuned.position, [3.0, 2.0], atol=0.3)
    with pytest.raises(ConfigError, match="contrast_threshold"):
        registries().vo.create("sift", contrast_threshold=0).estimate(prev, cur)


@pytest.mark.parametrize("name", ["orb", "sift"])
def test_reusing_the_previous_detection_changes_nothing(ground, name):
    a = render(ground, 0, 0, 30.0)
    b = render(ground, 4.0, 1.0, 31.0, index=1)
    c = render(ground, 8.0, 2.0, 32.0, index=2)
    vo = registries().vo.create(name)
    vo.estimate(a, b)
    chained = vo.estimate(b, c)  # b's keypoints come from the first call
    fresh = registries().vo.create(name).estimate(b, c)
    np.testing.assert_array_equal(chained.position, fresh.position)
    unchained = vo.estimate(a, c)  # a is not the last cur: detected again
    np.testing.assert_array_equal(
        unchained.position, registries().vo.create(name).estimate(a, c).position
    )


@pytest.mark.parametrize("name", ["orb", "sift", "klt"])
def test_scale_far_from_the_altitude_priors_is_refused(ground, name):
    prev, cur = render(ground, 0, 0, 30.0), render(ground, 3.0, 1.0, 30.0, index=1, alt=54.0)
    vo = registries().vo.create(name)
    assert vo.estimate(prev, cur).valid  # true scale 60/54 agrees with the priors
    # The same pixels with an altitude prior claiming the camera doubled its height.
    lying = Frame(dataclasses.replace(cur.record, altitude=120.0), cur.image)
    m = vo.estimate(prev, lying)
    assert not m.valid and "implausible scale" in m.reason
    with pytest.raises(ConfigError, match="max_scale_change"):
        registries().vo.create(name, max_scale_change=1.0).estimate(prev, cur)
