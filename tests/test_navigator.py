"""The per-frame navigation loop: fusion of VO and fixes, fault containment, streaming, replay."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from tests.matching_helpers import _load, make_record, map_of_pixel, textured_reference

from mlauvv.errors import ConfigError, DataError
from mlauvv.framework.core.registry import registries
from mlauvv.framework.core.types import Flight, Measurement
from mlauvv.framework.navigation.fly import FlyConfig, refuse, run_fly
from mlauvv.framework.navigation.navigator import (
    FixedChooser,
    Navigator,
    NavigatorConfig,
    SelectorChooser,
)

PIPELINE = "gauss+canny+ncc"
VO = "sift"  # the blurred-noise test texture has too few ORB/FAST corners


def track_flight(n: int = 12, step_m: float = 3.0, seed: int = 0) -> Flight:
    """A straight eastward track over a textured reference, one frame every ``step_m``."""
    ref = textured_reference(seed)
    e0, n0 = map_of_pixel(ref, 180, 250)
    records = [make_record(i, (e0 + i * step_m, n0 + 0.2 * i), 90.0) for i in range(n)]
    return Flight(records, functools.partial(_load, ref), ref, name=f"track-seed{seed}")


def make_nav(**config) -> Navigator:
    regs = registries()
    return Navigator(
        chooser=FixedChooser(PIPELINE),
        vo=regs.vo.create(VO),
        fuser=regs.fusers.create("nextpf", n_particles=500),
        config=NavigatorConfig(**config),
    )


class RaisingVO:
    name = "raising-vo"

    def estimate(self, prev, frame):
        raise RuntimeError("sensor glitch")


class InvalidPipelineChooser(FixedChooser):
    """Chooses a pipeline name, but the chooser itself fails on every third frame."""

    def choose(self, frame):
        if frame.index % 3 == 2:
            raise ValueError("selector exploded")
        return super().choose(frame)


def errors(steps) -> np.ndarray:
    return np.array([np.linalg.norm(s.estimate - s.truth) for s in steps])


def test_the_fused_estimate_follows_a_textured_track_within_metres():
    steps = list(make_nav().run(track_flight(), rng=np.random.default_rng(0)))
    assert len(steps) == 12
    assert all(s.fix.valid for s in steps)
    assert all(s.vo is not None and s.vo.valid for s in steps[1:])
    assert np.median(errors(steps)) < 2.0
    assert all(np.all(np.linalg.eigvalsh(s.covariance) > 0) for s in steps)


def test_a_raising_vo_plugin_is_contained_and_logged():
    regs = registries()
    nav = Navigator(
        chooser=FixedChooser(PIPELINE),
        vo=RaisingVO(),
        fuser=regs.fusers.create("nextpf", n_particles=300),
    )
    steps = list(nav.run(track_flight(6), rng=np.random.default_rng(0)))
    assert len(steps) == 6
    faults = [f for s in steps for f in s.faults]
    assert len(faults) == 5 and all(f.stage == "vo" and "sensor glitch" in f.error for f in faults)
    assert all(not s.vo.valid and "raised" in s.vo.reason for s in steps[1:])
    # The fixes still carry the estimate.
    assert np.median(errors(steps)) < 3.0


def test_a_raising_selector_falls_back_to_a_candidate_and_is_logged():
    regs = registries()
    nav = Navigator(
        chooser=InvalidPipelineChooser(PIPELINE),
        vo=regs.vo.create(VO),
        fuser=regs.fusers.create("nextpf", n_particles=300),
    )
    steps = list(nav.run(track_flight(6), rng=np.random.default_rng(0)))
    failed = [s for s in steps if s.frame % 3 == 2]
    assert failed and all(s.faults[0].stage == "select" for s in failed)
    assert all("fell back to" in s.faults[0].error for s in failed)
    assert all(s.choice.pipeline == PIPELINE for s in steps)


def test_a_fix_below_the_confidence_gate_is_logged_invalid_and_not_fused():
    steps = list(make_nav(min_confidence=1e9).run(track_flight(5), rng=np.random.default_rng(0)))
    assert all(not s.fix.valid and s.fix.reason.startswith("gated") for s in steps)
    assert all(s.fusion_status.startswith("no-fix") for s in steps)


def test_vo_failure_coasts_on_the_last_displacement_for_a_bounded_number_of_frames():
    class FailingAfter:
        name = "fails-after-3"

        def __init__(self):
            self.inner = registries().vo.create(VO)

        def estimate(self, prev, frame):
            if frame.index >= 4:
                return Measurement.invalid("blank frame", source=self.name, kind="displacement")
            return self.inner.estimate(prev, frame)

    nav = Navigator(
        chooser=FixedChooser(PIPELINE),
        vo=FailingAfter(),
        fuser=registries().fusers.create("nextpf", n_particles=300),
        config=NavigatorConfig(coast_frames=2),
    )
    steps = list(nav.run(track_flight(8), rng=np.random.default_rng(0)))
    coasted = [s for s in steps if s.vo_raw is not None]
    assert [s.frame for s in coasted] == [4, 5]
    for k, s in enumerate(coasted, start=1):
        assert s.vo.valid and s.vo.source.endswith(":coast")
        # The same displacement (equal frame intervals), turned by the heading state's change
        # since frame 3, which the constant priors, VO and the fixes keep within a few degrees.
        d, d3 = s.vo.position, steps[3].vo.position
        assert np.linalg.norm(d) == pytest.approx(np.linalg.norm(d3))
        turn = np.degrees(np.arccos(d @ d3 / (np.linalg.norm(d) * np.linalg.norm(d3))))
        assert turn < 3.0
        assert s.vo.covariance[0, 0] > steps[3].vo.covariance[0, 0] * k
        assert s.vo_raw.reason == "blank frame"
    assert not steps[6].vo.valid and steps[6].vo_raw is None


def test_frames_stream_through_the_loop_one_at_a_time():
    flight = track_flight(6)
    pulled = []

    def frames():
        for f in flight:
            pulled.append(f.index)
            yield f

    it = make_nav().run(frames(), reference=flight.reference, rng=np.random.default_rng(0))
    first = next(it)
    assert first.frame == 0 and pulled == [0]
    second = next(it)
    assert second.frame == 1 and pulled == [0, 1]


def test_an_empty_flight_and_a_flight_without_reference_are_refused():
    flight = track_flight(3)
    empty = Flight([], flight._loader, flight.reference, name="empty")
    with pytest.raises(DataError, match="no frames"):
        list(make_nav().run(empty))
    no_ref = Flight(flight.records, flight._loader, None, name="noref")
    with pytest.raises(DataError, match="no reference"):
        list(make_nav().run(no_ref))


def test_a_single_frame_flight_gives_one_estimate_from_its_fix():
    steps = list(make_nav().run(track_flight(1), rng=np.random.default_rng(0)))
    assert len(steps) == 1 and steps[0].vo is None
    assert np.linalg.norm(steps[0].estimate - steps[0].truth) < 3.0


def test_a_non_finite_start_and_bad_loop_parameters_are_refused():
    with pytest.raises(DataError, match="not finite"):
        list(make_nav().run(track_flight(2), start=np.array([np.nan, 0.0])))
    with pytest.raises(ConfigError, match="window_m"):
        NavigatorConfig(window_m=-1)
    with pytest.raises(ConfigError, match="coast_frames"):
        NavigatorConfig(coast_frames=-1)


def test_an_unknown_pipeline_fails_before_the_first_frame():
    regs = registries()
    with pytest.raises(Exception, match="nosuchfilter"):
        Navigator(
            chooser=FixedChooser("nosuchfilter+canny+ncc"),
            vo=regs.vo.create(VO),
            fuser=regs.fusers.create("nextpf"),
        )


def test_refusing_the_logged_measurements_with_the_same_seed_reproduces_the_flown_estimates():
    cfg = FlyConfig(vo=VO, particles=400, seed=7, compare_q=None)
    result = run_fly(track_flight(8), FixedChooser(PIPELINE), cfg)
    again = refuse(
        result.log,
        fuser="nextpf",
        params=cfg.fuser_params(),
        seed=7,
        init_sigma_m=cfg.navigator.init_sigma_m,
    )
    np.testing.assert_array_equal(again, np.asarray(result.log.estimate))
    other = refuse(result.log, fuser="nextpf", params=cfg.fuser_params(), seed=8, init_sigma_m=5.0)
    assert not np.array_equal(other, again)


def test_run_fly_reports_table3_rows_and_a_per_stage_breakdown():
    result = run_fly(track_flight(8), FixedChooser(PIPELINE), FlyConfig(vo=VO, particles=300))
    methods = [r.method for r in result.rows]
    assert methods == ["VO alone", "CV alone", "nextpf q=1 (re-fused)", "nextpf q=2.57"]
    assert {"vo", "fix", "predict", "update"} <= set(result.stage_ms_per_frame)
    assert result.frame_rate_hz == pytest.approx(1.0)
    assert all(r.stats.count == 8 for r in result.rows)


def test_a_selector_chooser_reports_features_and_probabilities():
    from sklearn.tree import DecisionTreeClassifier

    from mlauvv.plugins.features import make_features

    feats = make_features("stats8")
    flight = track_flight(4)
    x = np.vstack([feats.extract(f.gray) for f in flight])
    clf = DecisionTreeClassifier(random_state=0).fit(x, [PIPELINE, "none+sobel+ncc"] * 2)
    chooser = SelectorChooser(clf, feats)
    choice = chooser.choose(flight[0])
    assert choice.pipeline in chooser.candidates
    assert choice.features.shape == (8,) and len(choice.feature_names) == 8
    assert sum(choice.probabilities.values()) == pytest.approx(1.0)


def test_the_innovation_gate_rejects_a_confident_fix_far_from_the_prediction_and_can_be_undone():
    from mlauvv.framework.navigation.navigator import innovation_gate, ungate

    cov = np.eye(2) * 4.0
    near = Measurement(np.array([3.0, 0.0]), np.eye(2), confidence=9.0, source="p")
    far = Measurement(np.array([40.0, 0.0]), np.eye(2), confidence=9.0, source="p")
    assert innovation_gate(near, np.zeros(2), cov, 13.8) is near
    gated = innovation_gate(far, np.zeros(2), cov, 13.8)
    assert not gated.valid and gated.status == "gated"
    assert gated.reason.startswith("gated: innovation")
    np.testing.assert_array_equal(gated.position, far.position)
    assert ungate(gated).valid and ungate(gated).status == "ok" and ungate(gated).reason == ""
    # Control follows the status, not the text: an invalid fix whose reason merely reads
    # like a gate is not restored.
    lookalike = Measurement.invalid("gated: innovation (a plugin's own words)", source="p")
    assert ungate(lookalike) is lookalike
    assert innovation_gate(far, np.zeros(2), cov, None) is far
    with pytest.raises(ConfigError, match="gate_chi2"):
        NavigatorConfig(gate_chi2=0.0)


def test_a_lost_filter_relocalises_by_a_whole_reference_search_and_replay_agrees():
    flight = track_flight(8)
    start = np.asarray(flight.records[0].position) + np.array([60.0, -45.0])
    # A 20 m window cannot hold the 36x45 m footprint, so no windowed fix is valid; 3 sigma
    # (15 m) exceeds half the window: lost once two frames in a row lack a fix.
    cfg = NavigatorConfig(relocalize_after=2, window_m=20.0)
    regs = registries()
    nav = Navigator(
        chooser=FixedChooser(PIPELINE),
        vo=regs.vo.create(VO),
        fuser=regs.fusers.create("nextpf", n_particles=400),
        config=cfg,
    )
    steps = list(nav.run(flight, start=start, rng=np.random.default_rng(3)))
    reloc = [s for s in steps if s.fusion_status == "relocalised"]
    assert reloc and reloc[0].fix.status == "relocalised"
    assert reloc[0].fix.reason.startswith("relocalisation")
    assert np.linalg.norm(steps[-1].estimate - steps[-1].truth) < 3.0
    from mlauvv.framework.navigation.fly import refuse_measurements

    again = refuse_measurements(
        start,
        [s.vo for s in steps],
        [s.fix for s in steps],
        fuser="nextpf",
        params={"n_particles": 400},
        seed=3,
        init_sigma_m=cfg.init_sigma_m,
    )
    np.testing.assert_array_equal(again, np.array([s.estimate for s in steps]))
