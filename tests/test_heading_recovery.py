"""Heading recovery: from priors off by a constant bias or by white noise, and from none.

The heading filter alone (priors' turns when VO fails, the priors' running mean putting a wrong
state in doubt, the search a turn nothing measured asks for), the position-consistent heading
search of a fix, and short flights of the navigator over a textured reference and over the
synthetic world's street grid (where a frame turned by 90 deg matches elsewhere about as well).
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from tests.matching_helpers import ALTITUDE, CAMERA, make_record, map_of_pixel, render_frame_image
from tests.matching_helpers import textured_reference as noise_reference

from mlauvv.datasets.synthetic import render_flight
from mlauvv.framework.core.geometry import ground_to_image
from mlauvv.framework.core.registry import registries
from mlauvv.framework.core.types import Flight, Frame, ReferenceMap
from mlauvv.framework.evaluation.localize import locate
from mlauvv.framework.evaluation.pipeline import Pipeline
from mlauvv.framework.navigation.fixes import consistent_search
from mlauvv.framework.navigation.heading import SEARCH_ABOVE_DEG, HeadingState, wrap180
from mlauvv.framework.navigation.navigator import FixedChooser, Navigator, NavigatorConfig

ROBUST = "gauss+none+gradorient"


# --- the heading filter ----------------------------------------------------------------------


def _jittery(h: HeadingState, seed: int = 0) -> HeadingState:
    """``h`` after ten frame pairs whose priors changed by 30 deg-noise while VO saw no turn."""
    for d in 42.0 * np.random.default_rng(seed).standard_normal(10):
        h.prior_jitter(float(d), 0.0)
    return h


def test_priors_are_taken_for_noise_only_when_their_changes_disagree_with_vo():
    sensor = HeadingState(90.0, 1.0)
    for d in np.random.default_rng(1).normal(0.0, 1.4, 20):  # a 1 deg compass
        sensor.prior_jitter(2.0 + float(d), 2.0)
    assert not sensor.recovering and sensor.sensor  # the plain rules, as before
    assert _jittery(HeadingState(90.0, 1.0)).recovering  # on by default
    assert not _jittery(HeadingState(90.0, 1.0, recover_with_priors=False)).recovering
    assert HeadingState.start(None, 30.0).recovering  # no priors at all


def test_a_smooth_track_prior_is_no_noise_though_vo_sees_the_airframe_yaw():
    # A GPS-track prior (Seneca): the track barely changes between frames while VO sees the
    # airframe yaw +-15 deg, alternating, and at a few strip turns the two disagree by
    # 60-150 deg (track lag, a false VO rotation). By RMS that is as noisy as 30 deg white
    # priors (42 deg); by its median (15 deg) it is not.
    h = HeadingState(90.0, 1.0)
    rng = np.random.default_rng(2)
    for k in range(100):
        vo = 15.0 * (-1) ** k + rng.normal(0.0, 3.0)
        track = rng.normal(0.0, 2.0) + (rng.choice([-1, 1]) * 150.0 if k % 10 == 9 else 0.0)
        h.prior_jitter(track, vo)
        assert not h.recovering, k
    d = np.array(h.jitter_abs)
    assert np.sqrt(np.mean(d**2)) > 42.0  # an RMS test would call it noise


def test_priors_not_yet_judged_are_weighed_by_their_configured_noise():
    # Synthetic seed 45: VO failed on 7 of the first 12 frames, before the priors' changes
    # could be judged against VO's turns; taken as turns, 30 deg-noise priors turned the
    # state by -39, +26, +49 deg. Weighed by the configured 30 deg, they barely move it.
    h = HeadingState.start(90.0, 30.0)
    assert not h.recovering and not h.sensor
    turn, _, unseen = h.prior_turn(-39.0, 0.0, 0.5**2, 0.23, 0.3**2)
    assert abs(turn) < 2.0 and unseen > 0.9 * 0.5**2
    legacy = HeadingState.start(90.0, 30.0, recover_with_priors=False)
    assert legacy.prior_turn(-39.0, 0.0, 0.5**2, 0.23, 0.3**2)[0] == pytest.approx(-39.0)


def test_noisy_priors_barely_turn_the_state_when_vo_fails_and_a_precise_compass_does():
    # A 0.25 s gap with the motion model's 0.5 deg; the priors changed by 40 deg over it.
    model = 0.5**2
    noisy = _jittery(
        HeadingState(90.0, 1.0, prior_var=900.0, prior_max_var=900.0, recover_with_priors=True)
    )
    turn, var, unseen = noisy.prior_turn(40.0, 0.0, model, 0.25, 0.3**2)
    assert abs(turn) < 1.5 and var > 0.9 * model and unseen > 0.9 * model  # nothing saw it
    compass = HeadingState(90.0, 1.0, prior_var=1.0, prior_max_var=30.0**2)
    turn, var, unseen = compass.prior_turn(40.0, 0.0, model, 0.25, 0.3**2)
    assert turn == pytest.approx(40.0, abs=2.0) and unseen < 0.1 * model  # the compass did
    assert var == pytest.approx(0.3**2, rel=0.2)  # the plain rule's growth
    assert noisy.prior_turn(None, 3.0, 49.0, 0.25) == (3.0, 49.0, 49.0)  # no priors: the model


def test_a_turn_vo_saw_goes_on_through_a_gap_and_straight_flight_stays_straight():
    h = HeadingState(90.0, 1.0)
    h.turned(-20.0, 0.25, 0.04)  # VO: a sharp turn, 80 deg/s
    turn, var = h.turn_model(0.25, 2.0)
    assert -20.0 < turn < -12.0 and np.sqrt(var) > 3 * 3.0  # the next fix will search
    h.coast(turn, var, 0.25)
    assert abs(h.turn_model(0.25, 2.0)[0]) < abs(turn)  # the turn rate decays
    straight = HeadingState(90.0, 1.0)
    straight.turned(0.1, 0.25, 0.04)
    turn, var = straight.turn_model(0.25, 2.0)
    assert abs(turn) < 0.2 and np.sqrt(var) < 1.0


def test_a_turn_nothing_measured_makes_the_next_fix_search_until_one_measures_the_heading():
    h = HeadingState(90.0, 1.0)
    h.predict(0.3, 0.2**2)  # VO measured the turn
    assert not h.needs_search
    h.coast(0.0, 7.0**2)  # VO failed at a sharp turn: 3 sigma is still under 30 deg
    assert 3.0 * h.sigma < SEARCH_ABOVE_DEG and h.needs_search
    h.measured()
    assert not h.needs_search


def test_while_recovering_a_heading_uncertain_beyond_5_degrees_is_searched():
    # Synthetic seed 45: a state 9 deg off with a sigma of 9.3 deg (3 sigma short of the
    # 30 deg at which any fix searches) flew 200 frames on false fixes without searching.
    noisy = _jittery(HeadingState(90.0, 9.3**2))
    assert noisy.recovering and noisy.needs_search
    compass = HeadingState(90.0, 9.3**2)
    for d in np.random.default_rng(1).normal(0.0, 1.4, 20):
        compass.prior_jitter(float(d), 0.0)
    assert not compass.needs_search  # a heading sensor: the plain rule (3 sigma > 30 deg)
    assert not _jittery(HeadingState(90.0, 4.0**2)).needs_search


def test_refused_searches_reset_the_state_only_where_vo_measured_the_frame():
    from mlauvv.framework.core.types import Measurement
    from mlauvv.framework.navigation.loop_helpers import correct_heading
    from mlauvv.framework.navigation.track import TrackHeading

    def searched(found: float) -> Measurement:
        return Measurement(
            position=np.zeros(2), covariance=np.eye(2), confidence=5.0, valid=True,
            extras={"heading_deg": found, "heading_sigma_deg": 3.0, "heading_measured": True},
        )  # fmt: skip

    for vo_measured, reset in ((True, True), (False, False)):
        h = _jittery(HeadingState(90.0, 2.0**2))
        for found in (125.0, 127.0):  # two searches 35-37 deg off, each refused by the gate
            correct_heading(h, TrackHeading(1e9), searched(found), vo_measured)
        assert (abs(wrap180(h.mean - 127.0)) < 1.0) is reset, (vo_measured, h.mean)
        assert (abs(wrap180(h.mean - 90.0)) < 1.0) is not reset


def _white_priors(truth_deg: float, n: int, seed: int) -> np.ndarray:
    return (truth_deg + 30.0 * np.random.default_rng(seed).standard_normal(n)) % 360.0


def _take(h: HeadingState, priors) -> None:
    """The priors one frame at a time, VO seeing straight flight between them."""
    last = None
    for prior in priors:
        if last is not None:
            h.prior_jitter(wrap180(float(prior) - last), 0.0)
        h.update_prior(float(prior))
        last = float(prior)
        yield h


def test_white_30_degree_priors_put_a_state_25_degrees_off_in_doubt():
    # The state is confident (sigma 1 deg) and 25 deg off; each prior is off by 30 deg
    # (1 sigma) of white noise, their mean over 40 frames by 5 deg.
    for seed in range(5):
        h = HeadingState(115.0, 1.0, prior_var=900.0, prior_max_var=900.0, recover_with_priors=True)
        for _ in _take(h, _white_priors(90.0, 80, seed)):
            if h.doubted:
                break
        assert h.doubted, seed
        # Widened for a fix to search (3 sigma beyond 30 deg), not moved to the priors.
        assert 3.0 * h.sigma > SEARCH_ABOVE_DEG and abs(wrap180(h.mean - 115.0)) < 3.0, seed


def test_white_30_degree_priors_seldom_doubt_a_right_state():
    # A right state held to 1 deg by VO and fixes: a doubt costs a heading search, nothing
    # more, but it must stay rare (3-sigma test on a mean of about 40 frames).
    doubts = 0
    for seed in range(5):
        h = HeadingState(90.0, 1.0, prior_var=900.0, prior_max_var=900.0, recover_with_priors=True)
        for _ in _take(h, _white_priors(90.0, 600, 100 + seed)):
            h.var = 1.0  # the fixes and VO keep it there
        doubts += h.doubted
    assert doubts <= 2, doubts


# --- the position-consistent heading search --------------------------------------------------


def _decoy_reference(seed: int, frame_pos, heading: float, decoy_offset_m: float):
    """Blurred noise where the ground under ``frame_pos`` has changed since the frame (noise
    added), and where, ``decoy_offset_m`` east of it, the frame's view lies turned by 90 deg,
    unchanged: turned by 90 deg, the frame matches the decoy better than where it was taken."""
    ref = noise_reference(seed, (500, 700))
    view = render_frame_image(ref, frame_pos, heading)
    img = ref.gray.astype(float)
    rows, cols = np.mgrid[0 : img.shape[0], 0 : img.shape[1]]
    e, n = ref.pixel_to_map(cols, rows)
    gsd = CAMERA.gsd(ALTITUDE)
    du, dv = ground_to_image(e - frame_pos[0], n - frame_pos[1], heading, gsd)
    under = (np.abs(du) <= CAMERA.width / 2) & (np.abs(dv) <= CAMERA.height / 2)
    noise = cv2.GaussianBlur(np.random.default_rng(seed + 1).normal(0, 60, img.shape), (0, 0), 1.5)
    img[under] += noise[under]
    du, dv = ground_to_image(e - frame_pos[0] - decoy_offset_m, n - frame_pos[1], heading + 90, gsd)
    u, v = du + CAMERA.cx, dv + CAMERA.cy
    inside = (u >= 0) & (u <= CAMERA.width - 1) & (v >= 0) & (v <= CAMERA.height - 1)
    img[inside] = view[np.round(v[inside]).astype(int), np.round(u[inside]).astype(int)]
    out = np.clip(img, 0, 255).astype(np.uint8)
    return ReferenceMap(out, ref.transform, crs=ref.crs), view


def test_the_heading_search_keeps_to_where_the_position_state_allows():
    base = noise_reference(3, (500, 700))
    pos = map_of_pixel(base, 250, 250)
    ref, view = _decoy_reference(3, pos, 90.0, 60.0)
    frame = Frame(make_record(0, pos, None), view)
    pipe = Pipeline.from_spec(ROBUST, registries())
    prior = np.asarray(pos)
    # locate's own search, over five footprints, finds the decoy: 90 deg off and 60 m away.
    plain = locate(
        pipe, frame, ref, prior, window_m=250.0, heading_deg=90.0, heading_sigma_deg=180.0
    )
    assert plain.valid and abs(wrap180(plain.extras["heading_deg"] - 180.0)) < 10.0
    assert np.linalg.norm(plain.position - prior) > 40.0
    # Within 15 m of the prediction (3 sigma of a start known to 5 m) only the truth fits.
    fix = consistent_search(
        pipe, frame, ref, prior, heading_deg=0.0, heading_sigma_deg=180.0, reach_m=15.0,
        window_m=250.0,
    )  # fmt: skip
    assert fix.valid and fix.extras["heading_measured"]
    assert abs(wrap180(fix.extras["heading_deg"] - 90.0)) < 3.0
    assert np.linalg.norm(fix.position - prior) < 2.0


# --- flights ---------------------------------------------------------------------------------


def _nav(pipeline: str, vo: str = "sift", **config) -> Navigator:
    regs = registries()
    return Navigator(
        chooser=FixedChooser(pipeline),
        vo=regs.vo.create(vo),
        fuser=regs.fusers.create("nextpf", n_particles=400),
        config=NavigatorConfig(**config),
    )


def _turning(n, prior):
    ref = noise_reference(0, (500, 560))
    e0, n0 = map_of_pixel(ref, 0.3 * 560, 0.5 * 500)
    truth = [90.0 + 2.5 * i for i in range(n)]
    pos, records = [e0, n0], []
    for i in range(n):
        if i:
            psi = np.deg2rad(truth[i])
            pos = [pos[0] + 4.0 * np.sin(psi), pos[1] + 4.0 * np.cos(psi)]
        records.append(make_record(i, tuple(pos), prior(i, truth[i])))

    def load(rec):
        return render_frame_image(ref, rec.position, truth[rec.index])

    return Flight(records, load, ref, name="turning"), np.array(truth)


@pytest.mark.parametrize("bias", [30.0, 60.0])
def test_a_constant_prior_bias_of_30_to_60_degrees_is_recovered(bias):
    flight, truth = _turning(14, lambda i, h: (h + bias) % 360.0)
    steps = list(_nav("gauss+canny+ncc").run(flight, rng=np.random.default_rng(0)))
    he = np.array([abs(wrap180(s.heading_deg - truth[s.frame])) for s in steps])
    pe = np.array([np.linalg.norm(s.estimate - s.truth) for s in steps])
    assert np.all(he[-6:] < 5.0), he
    assert np.all(pe[-6:] < 4.0), pe


def test_white_30_degree_prior_noise_is_recovered_by_default():
    noise = 30.0 * np.random.default_rng(7).standard_normal(14)
    flight, truth = _turning(14, lambda i, h: (h + noise[i]) % 360.0)
    steps = list(_nav("gauss+canny+ncc").run(flight, rng=np.random.default_rng(0)))
    he = np.array([abs(wrap180(s.heading_deg - truth[s.frame])) for s in steps])
    pe = np.array([np.linalg.norm(s.estimate - s.truth) for s in steps])
    assert np.all(he[-6:] < 5.0), he
    assert np.all(pe[-6:] < 4.0), pe


@pytest.fixture(scope="module")
def street_grid():
    """The first frames of synthetic seed 42, whose start is ambiguous: turned by 90 deg the
    first frame matches 44 m away better than it matches where it was taken."""
    return {
        "noisy": render_flight(seed=42, n_frames=24, heading_prior_std_deg=30.0),
        "none": render_flight(seed=42, n_frames=12, heading_prior=False),
    }


@pytest.mark.parametrize("priors", ["noisy", "none"])
def test_on_the_street_grid_the_start_heading_is_found_with_bad_priors_or_none(street_grid, priors):
    flight = street_grid[priors]
    truth = flight.truth.heading
    nav = _nav(ROBUST, vo="orb")
    steps = list(nav.run(flight, rng=np.random.default_rng(0)))
    assert steps[0].fix.extras["heading_measured"]
    he = np.array([abs(wrap180(s.heading_deg - truth[s.frame])) for s in steps])
    pe = np.array([np.linalg.norm(s.estimate - s.truth) for s in steps])
    # The first fix searches all round (no priors) or +-90 deg (30 deg priors, not yet known
    # for noise), in either case within reach of the start: turned by 90 deg, the street grid
    # matches better 44 m away.
    assert np.all(he < 5.0), he
    assert np.all(pe < 5.0), pe
