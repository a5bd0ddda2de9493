"""Strip turns: coasting over a VO gap along the turn's chord, whole-reference fixes confirmed
only through a measured VO displacement seen in the heading they found, and the real Seneca
flight kept on its reference."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from tests.matching_helpers import (
    CAMERA,
    make_record,
    map_of_pixel,
    render_frame_image,
    textured_reference,
)

from mlauvv.framework.core.registry import registries
from mlauvv.framework.core.types import Flight, Measurement
from mlauvv.framework.navigation.fixes import confirm, turn_vector
from mlauvv.framework.navigation.gating import CHI2_2DOF_999
from mlauvv.framework.navigation.navigator import FixedChooser, Navigator, NavigatorConfig


def make_nav(**config) -> Navigator:
    regs = registries()
    return Navigator(
        chooser=FixedChooser("gauss+canny+ncc"),
        vo=regs.vo.create("sift"),  # the blurred-noise texture has too few ORB corners
        fuser=regs.fusers.create("nextpf", n_particles=400),
        config=NavigatorConfig(**config),
    )


def u_turn_flight(speed=4.0, gap_s=5.0):
    """East at ``speed`` m/s for six frames 1 s apart, then a U-turn to the left (through
    north) seen only by two frames ``gap_s`` apart (the first blank: no fix, no VO), then west.
    Headings priors are the true headings."""
    ref = textured_reference(2, (500, 560))
    e, n = map_of_pixel(ref, 200.0, 330.0)
    radius = speed * gap_s / (math.pi / 2)  # a quarter circle per gap interval
    poses: list[tuple[float, tuple[float, float], float]] = []  # (t, position, heading)
    for i in range(6):
        poses.append((float(i), (e + speed * i, n), 90.0))
    e5 = e + speed * 5
    poses.append((5 + gap_s, (e5 + radius, n + radius), 0.0))
    poses.append((5 + 2 * gap_s, (e5, n + 2 * radius), 270.0))
    for k in range(1, 7):
        poses.append((5 + 2 * gap_s + k, (e5 - speed * k, n + 2 * radius), 270.0))
    records = []
    for i, (t, pos, heading) in enumerate(poses):
        records.append(dataclasses.replace(make_record(i, pos, heading), timestamp=t))
    blank = {6}

    def load(rec):
        if rec.index in blank:
            return np.full((CAMERA.height, CAMERA.width), 128, np.uint8)
        return render_frame_image(ref, rec.position, rec.heading)

    return Flight(records, load, ref, name="u-turn")


def test_coasting_through_a_u_turn_keeps_the_truth_in_the_gate_and_the_next_fix_lands():
    steps = list(make_nav().run(u_turn_flight(), rng=np.random.default_rng(0)))
    for s in steps[6:8]:  # the two frames of the turn: VO invalid, the filter coasts
        assert s.vo is not None and s.vo.source.endswith(":coast")
        # The prediction (before the frame's fix) must hold the truth: else the first fix
        # after the turn is gated out as an outlier and the filter drifts on.
        fused = next(x for x in steps if x.frame == s.frame - 1)
        cov = fused.covariance + s.vo.covariance
        r = s.truth - (fused.estimate + s.vo.position)
        assert float(r @ np.linalg.solve(cov, r)) < CHI2_2DOF_999, s.frame
    assert steps[7].fix.valid, steps[7].fix.reason  # the first frame with texture again
    err = [float(np.linalg.norm(s.estimate - s.truth)) for s in steps[7:]]
    assert max(err) < 3.0, err


def test_the_coasted_chord_of_a_quarter_turn_points_at_the_mean_heading():
    nav = make_nav()
    last = (
        Measurement(
            position=np.array([4.0, 0.0]), covariance=np.eye(2) * 0.01, kind="displacement"
        ),
        90.0,
        1.0,
    )
    from mlauvv.framework.navigation.coasting import coast_displacement
    from mlauvv.framework.navigation.heading import HeadingState

    h = HeadingState(mean=0.0, var=10.0**2)
    cfg = nav.config
    m = coast_displacement(
        last,
        90.0,
        h,
        5.0,
        1,
        "blank",
        sigma_mps=cfg.coast_sigma_mps,
        wind_ratio=cfg.coast_wind_ratio,
    )
    radius = 20.0 / (math.pi / 2)
    np.testing.assert_allclose(m.position, [radius, radius], atol=1e-6)  # NE chord, 18 m
    # Wider across the chord (heading sigma) and along it (the wind after a 90 deg turn).
    u = m.position / np.linalg.norm(m.position)
    assert u @ m.covariance @ u > (0.5 * 18.0 * 2 * math.sin(math.pi / 4)) ** 2 * 0.99


def _reloc(position, heading=None) -> Measurement:
    extras = {} if heading is None else {"heading_deg": heading, "heading_measured": True}
    return Measurement(
        position=np.asarray(position, float),
        covariance=np.eye(2),
        confidence=0.9,
        status="relocalised",
        extras=extras,
    )


def _vo(d, *, coasted=False, var=1.0):
    return Measurement(
        position=np.asarray(d, float),
        covariance=np.eye(2) * var,
        kind="displacement",
        source="sift:coast" if coasted else "sift",
    )


START = np.array([100.0, 100.0])


def test_two_fixes_agree_in_the_heading_they_found_not_in_a_drifted_state_heading():
    # The drone flies 30 m north-east (bearing 45); the state believes heading 345 when the
    # true one is 45, so VO's displacement comes out turned 60 deg wrong (bearing 345).
    true_move = turn_vector(np.array([0.0, 30.0]), 45.0)
    vo = _vo(turn_vector(np.array([0.0, 30.0]), 345.0))
    first, cand = confirm(_reloc([100.0, 100.0], heading=45.0), None, vo, 345.0)
    assert not first.valid and cand is not None
    second, left = confirm(_reloc(START + true_move, heading=45.0), cand, vo, 345.0)
    assert second.valid and left is None
    # Without a heading from the first fix the drifted state's is all there is: no agreement.
    _, cand = confirm(_reloc([100.0, 100.0]), None, vo, 345.0)
    third, _ = confirm(_reloc(START + true_move), cand, vo, 345.0)
    assert not third.valid


def test_a_coasted_displacement_never_confirms_a_whole_reference_fix():
    # Two false matches 40 m apart: a coasted guess with a wide covariance would let them agree.
    _, cand = confirm(_reloc([0.0, 0.0]), None, None)
    fix, _ = confirm(_reloc([0.0, 40.0]), cand, _vo([0.0, 35.0], coasted=True, var=30.0**2))
    assert not fix.valid and "unconfirmed" in fix.reason
    fix, _ = confirm(_reloc([0.0, 40.0]), cand, _vo([0.0, 35.0], var=30.0**2))
    assert fix.valid  # the same wide displacement, measured: it links them


@pytest.mark.slow
def test_seneca_default_flight_stays_on_its_reference(data_dir, tmp_path):
    from mlauvv.cli import main

    seneca = data_dir / "seneca"
    if not (seneca / "frames_gps.csv").exists():
        pytest.skip(f"Seneca data not found under {seneca}")
    from mlauvv.cli.fly_cmd import make_chooser
    from mlauvv.datasets.flightsource import parse_flight_source
    from mlauvv.framework.navigation.fly import FlyConfig, run_fly

    manifest = tmp_path / "S" / "flight.toml"
    assert main(["flight", "import", str(seneca), "--out", str(manifest)]) == 0
    flight = parse_flight_source(str(manifest)).open()
    result = run_fly(flight, make_chooser(None), FlyConfig())
    est = np.asarray(result.log.estimate, float)
    ref = flight.reference
    inside = np.array([bool(ref.contains(e, n)) for e, n in est])
    assert inside.all(), f"{(~inside).sum()} of {len(est)} estimates off the reference"
