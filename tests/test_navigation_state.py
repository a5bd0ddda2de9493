"""Navigation from the state: search windows, heading as estimated state, relocalisation, bad input."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from tests.matching_helpers import (
    CAMERA,
    make_record,
    map_of_pixel,
    render_frame_image,
    textured_reference,
)

from mlauvv.errors import ConfigError, DataError
from mlauvv.framework.core.registry import registries
from mlauvv.framework.core.types import Flight, ReferenceMap
from mlauvv.framework.navigation.heading import HeadingState, wrap180
from mlauvv.framework.navigation.navigator import FixedChooser, Navigator, NavigatorConfig
from mlauvv.framework.navigation.windows import (
    footprint_side_m,
    lost_reason,
    rotated_box_side_m,
    window_side_m,
)

PIPELINE = "gauss+canny+ncc"
VO = "sift"  # the blurred-noise texture has too few ORB corners


def make_nav(**config) -> Navigator:
    regs = registries()
    return Navigator(
        chooser=FixedChooser(PIPELINE),
        vo=regs.vo.create(VO),
        fuser=regs.fusers.create("nextpf", n_particles=400),
        config=NavigatorConfig(**config),
    )


def turning_flight(n=16, *, prior=lambda i, h: h, blank=(), seed=0, size=(500, 560)):
    """A track curving from east to south-east over a textured reference; frames are rendered
    from the TRUE heading, the records hold ``prior(i, true_heading)``; frames in ``blank``
    show nothing (no fix, no VO)."""
    ref = textured_reference(seed, size)
    e0, n0 = map_of_pixel(ref, 0.3 * size[1], 0.5 * size[0])
    truth = [90.0 + 2.5 * i for i in range(n)]
    pos = [e0, n0]
    records = []
    for i in range(n):
        if i:
            psi = np.deg2rad(truth[i])
            pos = [pos[0] + 4.0 * np.sin(psi), pos[1] + 4.0 * np.cos(psi)]
        records.append(make_record(i, tuple(pos), prior(i, truth[i])))
    heading_of = {r.index: truth[r.index] for r in records}

    def load(rec):
        if rec.index in blank:
            return np.full((CAMERA.height, CAMERA.width), 128, np.uint8)
        return render_frame_image(ref, rec.position, heading_of[rec.index])

    return Flight(records, load, ref, name="turning"), np.array(truth)


def pos_errors(steps):
    return np.array([np.linalg.norm(s.estimate - s.truth) for s in steps])


def head_errors(steps, truth):
    return np.array([abs(wrap180(s.heading_deg - truth[s.frame])) for s in steps])


# --- the window rule -------------------------------------------------------------------------


def test_the_window_grows_with_altitude_and_sigma_and_is_clipped_to_the_reference():
    ref = textured_reference(0, (2000, 2000))  # 1,000 m square
    side = [footprint_side_m(CAMERA, alt, 0.0, 0.0) for alt in (30.0, 60.0, 600.0, 1000.0)]
    assert side == sorted(side) and side[0] == pytest.approx(360 * 30 / 480)
    assert side[2] == pytest.approx(10 * side[1])  # the footprint scales with altitude
    w1, c1 = window_side_m(side[1], 1.0, ref, margin=0.0)
    w2, c2 = window_side_m(side[1], 10.0, ref, margin=0.0)
    assert w1 == pytest.approx(side[1] + 6.0) and w2 == pytest.approx(side[1] + 60.0)
    assert not c1 and not c2
    # At 1,000 m the footprint with its margin is larger than the reference: clipped to it.
    w3, c3 = window_side_m(side[3], 1.0, ref, margin=1.0)
    assert c3 and w3 == pytest.approx(1000.0)


def test_the_window_holds_the_footprint_over_every_heading_the_uncertainty_allows():
    w, h = 45.0, 36.0
    assert rotated_box_side_m(w, h, 0.0, 0.0) == pytest.approx(45.0)
    assert rotated_box_side_m(w, h, 90.0, 0.0) == pytest.approx(45.0)
    turned = rotated_box_side_m(w, h, 20.0, 0.0)
    assert turned > 45.0
    assert rotated_box_side_m(w, h, 0.0, 30.0) >= turned  # 0 +- 30 includes 20
    assert rotated_box_side_m(w, h, 0.0, 90.0) == pytest.approx(np.hypot(w, h))
    assert footprint_side_m(CAMERA, 60.0, 0.0, 0.0, scale_sigma=0.1) == pytest.approx(45 * 1.3)


def test_lost_when_the_prediction_leaves_the_reference_or_its_uncertainty_outgrows_it():
    ref = textured_reference(0)  # 280 x 250 m
    inside = np.array(map_of_pixel(ref, 250, 250))
    kw = {"misses": 0, "relocalize_after": 10, "window_m": 150.0}
    assert lost_reason(inside, 2.0, ref, **kw) is None
    outside = inside + np.array([500.0, 0.0])
    assert "left the reference" in lost_reason(outside, 2.0, ref, **kw)
    assert "outgrew the reference" in lost_reason(inside, 60.0, ref, **kw)
    assert lost_reason(inside, 30.0, ref, **{**kw, "misses": 10}).startswith("10 frames")
    assert lost_reason(outside, 2.0, ref, **{**kw, "relocalize_after": None}) is None


# --- heading as state ------------------------------------------------------------------------


def test_the_heading_filter_wraps_gates_and_starts_unknown_without_a_prior():
    assert wrap180(359.0 - 1.0) == pytest.approx(-2.0)
    h = HeadingState.start(358.0, 30.0)
    assert h.known and h.sigma == pytest.approx(30.0)
    assert h.update(2.0, 30.0) and h.mean == pytest.approx(0.0)  # across north, not via 180
    h = HeadingState(10.0, 1.0)
    assert not h.update(100.0, 2.0) and h.mean == 10.0  # 40 sigma away: refused
    unknown = HeadingState.start(None, 30.0)
    assert not unknown.known and HeadingState.start(float("nan"), 30.0).sigma == 180.0
    assert unknown.update(123.0, 5.0) and unknown.mean == pytest.approx(123.0, abs=0.1)


def test_a_30_degree_wrong_heading_prior_converges_to_the_true_heading():
    flight, truth = turning_flight(16, prior=lambda i, h: (h + 30.0) % 360)
    steps = list(make_nav().run(flight, rng=np.random.default_rng(0)))
    he = head_errors(steps, truth)
    assert abs(wrap180(flight.records[0].heading - truth[0])) == pytest.approx(30.0)
    assert he[0] < 10.0  # the first fix already searched +-90 deg around the prior
    assert np.all(he[-4:] < 5.0), he
    assert np.all(pos_errors(steps)[-4:] < 4.0)


def test_a_flight_without_heading_column_flies_and_finds_its_heading():
    flight, truth = turning_flight(14, prior=lambda i, h: None)
    steps = list(make_nav().run(flight, rng=np.random.default_rng(0)))
    # The first fix searched all headings and measured one (a gated fix does not count).
    assert steps[0].fix.extras["heading_measured"]
    assert min(s.heading_sigma_deg for s in steps[:3]) < 10.0
    assert np.all(head_errors(steps, truth)[-4:] < 5.0)
    assert np.all(pos_errors(steps)[-4:] < 4.0)


def test_a_heading_column_with_nan_holes_flies():
    flight, truth = turning_flight(12, prior=lambda i, h: float("nan") if i % 3 == 1 else h)
    steps = list(make_nav().run(flight, rng=np.random.default_rng(0)))
    assert len(steps) == 12 and np.all(np.isfinite([s.heading_deg for s in steps]))
    assert np.median(pos_errors(steps)) < 2.0 and np.all(head_errors(steps, truth) < 5.0)


def test_vo_without_overlap_is_invalid_and_coasting_widens_the_heading():
    class Teleport:
        name = "teleport"

        def __init__(self):
            self.inner = registries().vo.create(VO)

        def estimate(self, prev, cur):
            m = self.inner.estimate(prev, cur)
            return m.with_(position=m.position + 500.0) if cur.index == 5 else m

    regs = registries()
    nav = Navigator(
        chooser=FixedChooser(PIPELINE),
        vo=Teleport(),
        fuser=regs.fusers.create("nextpf", n_particles=300),
    )
    steps = list(nav.run(turning_flight(8)[0], rng=np.random.default_rng(0)))
    assert steps[5].vo_raw is not None and "no overlap" in steps[5].vo_raw.reason
    assert steps[5].vo.source.endswith(":coast")


# --- relocalisation --------------------------------------------------------------------------


def test_after_a_gap_without_fix_or_vo_the_filter_relocalises_and_recovers():
    # Frames 3..24 are blank: neither fix nor VO; the filter coasts (then drifts) and its
    # uncertainty outgrows the reference; once the texture returns, a confirmed
    # whole-reference fix re-seeds it.
    blank = set(range(3, 25))
    flight, _ = turning_flight(32, blank=blank, size=(400, 400))
    steps = list(
        make_nav(coast_frames=3, coast_sigma_mps=8.0).run(flight, rng=np.random.default_rng(1))
    )
    assert all(not s.fix.valid for s in steps if s.frame in blank)
    reloc = [s.frame for s in steps if s.fix.status == "relocalised"]
    assert reloc and reloc[0] >= 25, reloc
    assert np.all(pos_errors(steps)[reloc[0] :] < 4.0)


# --- bad input -------------------------------------------------------------------------------


def test_a_frame_whose_footprint_exceeds_the_whole_reference_is_one_clear_error():
    flight, _ = turning_flight(3, size=(60, 60))  # a 30 m reference, a 45 x 36 m footprint
    with pytest.raises(
        DataError, match=r"covers 45 x 36 m from 60 m, more than the whole 30 x 30 m"
    ):
        list(make_nav().run(flight))


def test_a_reference_with_no_texture_is_one_clear_error():
    flight, _ = turning_flight(3)
    ref = flight.reference
    flat = ReferenceMap(np.full(ref.shape, 90, np.uint8), ref.transform, source="flat.tif")
    with pytest.raises(DataError, match=r"reference flat.tif has no texture \(gray std 0.00\)"):
        list(make_nav().run(flight, reference=flat))


def test_a_reference_smaller_than_the_search_window_flies_with_the_window_clipped():
    flight, _ = turning_flight(6, size=(160, 160))  # an 80 m reference
    for cfg in ({"window_m": 5000.0}, {}):
        steps = list(make_nav(**cfg).run(flight, rng=np.random.default_rng(0)))
        assert all(s.fix.valid for s in steps)
        assert np.median(pos_errors(steps)) < 2.0
    assert all(s.window_m == pytest.approx(80.0) for s in steps)  # the default, clipped


def test_bad_window_parameters_are_refused():
    for bad in ({"window_k_sigma": 0.0}, {"window_margin": -1.0}, {"heading_prior_sigma_deg": 0}):
        with pytest.raises(ConfigError, match=next(iter(bad))):
            NavigatorConfig(**bad)
    with pytest.raises(ConfigError, match="relocalize_after"):
        NavigatorConfig(relocalize_after=0)


def test_priors_replaced_by_the_state_do_not_touch_the_flight_records():
    flight, _ = turning_flight(4, prior=lambda i, h: (h + 30.0) % 360)
    before = [dataclasses.replace(r) for r in flight.records]
    list(make_nav().run(flight, rng=np.random.default_rng(0)))
    assert flight.records == before


# --- through the command line ----------------------------------------------------------------


def _folder_without(tmp_path, which):
    from mlauvv.datasets.folder import write_flight_folder
    from mlauvv.datasets.synthetic import render_flight

    fl = render_flight(seed=3, preset="small", n_frames=8)
    if which == "column":
        records = [dataclasses.replace(r, heading=None) for r in fl.records]
    else:  # holes: every third heading empty
        records = [
            dataclasses.replace(r, heading=None) if r.index % 3 == 1 else r for r in fl.records
        ]
    write_flight_folder(fl.with_records(records), tmp_path / which)
    return tmp_path / which


@pytest.mark.parametrize("which", ["column", "holes"])
def test_fly_takes_a_flight_without_heading_column_or_with_holes_in_it(tmp_path, capsys, which):
    from mlauvv.cli import main

    folder = _folder_without(tmp_path, which)
    header = (folder / "poses.csv").read_text().splitlines()[0]
    assert ("heading" in header) == (which == "holes")
    run = tmp_path / "run.mcap"
    assert main(["fly", str(folder), "--particles", "300", "--out", str(run)]) == 0
    assert "nextpf q=2.57" in capsys.readouterr().out


def test_fly_refuses_a_reference_without_texture_in_one_line(tmp_path, capsys):
    import cv2

    from mlauvv.cli import main
    from mlauvv.datasets.folder import write_flight_folder
    from mlauvv.datasets.synthetic import render_flight

    fl = render_flight(seed=3, preset="small", n_frames=3)
    write_flight_folder(fl, tmp_path / "f")
    ref = tmp_path / "f" / "reference" / "reference.png"
    img = cv2.imread(str(ref), cv2.IMREAD_UNCHANGED)
    cv2.imwrite(str(ref), np.full_like(img, 100))
    assert main(["fly", str(tmp_path / "f"), "--out", str(tmp_path / "r.mcap")]) == 2
    err = capsys.readouterr().err.strip()
    assert "has no texture" in err and len(err.splitlines()) == 1


def test_priors_that_keep_contradicting_the_heading_state_reset_it():
    h = HeadingState.start(10.0, 30.0)
    h.var = 4.0  # confident, and (say) turned half-way round by a false fix
    h.mean = 190.0
    for _ in range(4):
        h.update_prior(10.0)
        assert abs(wrap180(h.mean - 190.0)) < 1.0  # a few contradicting priors are outvoted
    h.update_prior(10.0)
    assert h.mean == pytest.approx(10.0) and h.sigma == pytest.approx(30.0)
    # A 30 deg-off prior never contradicts beyond 3 sigma of its own noise: no reset.
    g = HeadingState(40.0, 4.0, prior_var=900.0, prior_max_var=900.0)
    for _ in range(20):
        g.update_prior(10.0)
    assert g.mean == pytest.approx(40.0, abs=1.0)
