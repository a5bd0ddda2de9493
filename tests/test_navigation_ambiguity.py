"""Whole-reference fixes on repetitive texture: a peak that barely beats the next one is
ambiguous (``gating.relative_margin``) and must neither re-seed the filter nor become the
candidate a later frame confirms."""

from __future__ import annotations

import numpy as np
import pytest
from tests.matching_helpers import (
    REF_GSD,
    make_record,
    map_of_pixel,
    render_frame_image,
    textured_reference,
)

from mlauvv.errors import ConfigError
from mlauvv.framework.core.registry import registries
from mlauvv.framework.core.types import Flight, Frame, Measurement, ReferenceMap
from mlauvv.framework.evaluation.pipeline import Pipeline
from mlauvv.framework.navigation.config import NavigatorConfig
from mlauvv.framework.navigation.fixes import confirm, request_fix
from mlauvv.framework.navigation.gating import (
    AMBIGUOUS_PREFIX,
    ambiguity_gate,
    relative_margin,
)
from mlauvv.framework.navigation.loop_helpers import keep_on_reference
from mlauvv.framework.navigation.navigator import FixedChooser, Navigator
from mlauvv.framework.navigation.windows import reference_side_m

TILE_PX = 40  # 20 m: a periodic texture (a field of the same stripes, at the scale of the final
# search around a whole-reference peak), so the 45 x 36 m frame matches at every period


def tiled_reference(seed: int = 3) -> ReferenceMap:
    """The same 40 px tile of blurred noise repeated over 500 x 560 px: every period matches."""
    tile = textured_reference(seed, (TILE_PX, TILE_PX)).gray
    img = np.tile(tile, (13, 14))[:500, :560]
    base = textured_reference(seed)
    return ReferenceMap(img, base.transform, crs=base.crs)


def whole_reference_fix(ref: ReferenceMap, col: float, row: float) -> tuple[Measurement, tuple]:
    truth = map_of_pixel(ref, col, row)
    rec = make_record(0, truth, 0.0)
    frame = Frame(rec, render_frame_image(ref, truth, 0.0))
    pipe = Pipeline.from_spec("gauss+none+gradorient", registries())
    side = reference_side_m(ref)
    fix = request_fix(pipe, frame, ref, None, window_m=side, heading_deg=0.0, heading_sigma_deg=0.0)
    return fix, truth


def _fix(score, margin, valid=True) -> Measurement:
    return Measurement(
        position=np.zeros(2),
        covariance=np.eye(2),
        confidence=5.0,
        valid=valid,
        source="t",
        extras={"score": score, "margin": margin},
    )


def test_relative_margin_is_the_peaks_share_above_the_next():
    assert relative_margin(_fix(0.4, 0.1)) == pytest.approx(0.25)
    # No margin reported, or a score that is not a positive similarity: unknown, not zero.
    assert np.isnan(relative_margin(_fix(0.4, float("nan"))))
    assert np.isnan(relative_margin(_fix(-0.2, 0.1)))
    assert np.isnan(relative_margin(Measurement.invalid("x", source="t")))


def test_ambiguity_gate_refuses_only_a_fix_whose_second_peak_is_close():
    low = ambiguity_gate(_fix(0.4, 0.004), 0.05)
    assert not low.valid and low.reason.startswith(AMBIGUOUS_PREFIX)
    assert ambiguity_gate(_fix(0.4, 0.1), 0.05).valid
    assert ambiguity_gate(_fix(0.4, float("nan")), 0.05).valid  # a matcher without a margin
    assert ambiguity_gate(_fix(0.4, 0.004), 0.0).valid  # turned off


def test_a_repeated_tile_gives_an_ambiguous_whole_reference_fix():
    ref = tiled_reference()
    fix, _ = whole_reference_fix(ref, 260.0, 250.0)
    assert fix.valid  # the matcher finds a peak (one of the copies) ...
    assert relative_margin(fix) < 0.05  # ... that the others equal
    assert not ambiguity_gate(fix, 0.05).valid


def test_a_unique_texture_gives_a_distinct_whole_reference_fix():
    ref = textured_reference(3)
    fix, truth = whole_reference_fix(ref, 260.0, 250.0)
    assert np.linalg.norm(fix.position - np.asarray(truth)) < 4 * REF_GSD
    assert relative_margin(fix) > 0.1
    assert ambiguity_gate(fix, 0.05).valid


def test_an_ambiguous_frame_drops_the_previous_candidate():
    """Frame k's candidate, frame k+1 ambiguous, frame k+2 a false match that VO of k+2 alone
    would link to k: the chain is broken at k+1, so k+2 is only a new candidate."""
    vo = Measurement(
        position=np.array([0.0, 20.0]),
        covariance=np.eye(2),
        confidence=1.0,
        source="orb",
        kind="displacement",
    )

    def reloc(pos):
        return _fix(0.4, 0.1).with_(position=np.asarray(pos, float), status="relocalised")

    _, cand = confirm(reloc([0.0, 0.0]), None, vo)
    assert cand is not None
    ambiguous = ambiguity_gate(_fix(0.4, 0.001), 0.05)
    _, cand = confirm(ambiguous, cand, vo)
    assert cand is None
    fix, cand = confirm(reloc([0.0, 20.0]), cand, vo)
    assert not fix.valid and cand is not None


def _coasted(d, var):
    return Measurement(
        position=np.asarray(d, float),
        covariance=np.eye(2) * var,
        confidence=float("nan"),
        source="orb:coast",
        kind="displacement",
    )


def test_a_coasted_displacement_links_only_distinct_candidates():
    """Over a strip turn VO fails and only a coasted guess links two frames: two distinct
    whole-reference peaks that agree through it confirm each other; peaks whose margin is
    unknown still need a measured displacement."""

    def reloc(pos, margin):
        m = _fix(0.4, margin).with_(position=np.asarray(pos, float), status="relocalised")
        return m

    guess = _coasted([0.0, 35.0], 15.0**2)
    _, cand = confirm(reloc([0.0, 0.0], 0.12), None, None, min_margin=0.05)
    fix, _ = confirm(reloc([5.0, 60.0], 0.2), cand, guess, min_margin=0.05)
    assert fix.valid and fix.status == "relocalised"
    # Too far from where the guess puts it (3 sigma is 64 m; this is 95 m off).
    _, cand = confirm(reloc([0.0, 0.0], 0.12), None, None, min_margin=0.05)
    fix, _ = confirm(reloc([0.0, 130.0], 0.2), cand, guess, min_margin=0.05)
    assert not fix.valid
    # No margin reported: the coasted guess does not link them.
    _, cand = confirm(reloc([0.0, 0.0], float("nan")), None, None, min_margin=0.05)
    fix, _ = confirm(reloc([5.0, 60.0], float("nan")), cand, guess, min_margin=0.05)
    assert not fix.valid


def test_a_displacement_never_carries_the_estimate_off_the_reference():
    ref = textured_reference(0)
    e0, n0, e1, n1 = ref.extent()
    origin = np.array([e1 - 20.0, 0.5 * (n0 + n1)])
    out = keep_on_reference(_coasted([100.0, 10.0], 30.0**2), origin, ref)
    end = origin + out.position
    assert bool(ref.contains(*end))
    # On the nearest point of the reference, a little inside its border (INWARD_M).
    assert e1 - 12.0 < end[0] < e1 - 8.0 and end[1] == pytest.approx(origin[1] + 10.0, abs=1.0)
    np.testing.assert_allclose(out.covariance, np.eye(2) * 30.0**2)  # as uncertain as before
    inside = _coasted([-50.0, 10.0], 1.0)
    assert keep_on_reference(inside, origin, ref) is inside
    # An estimate already off the map (a wrong heading flew it there) is brought back; unless
    # the flight started off the map (it may still be flying towards it).
    off = np.array([e1 + 50.0, n0 - 50.0])
    back = keep_on_reference(inside, off, ref)
    assert bool(ref.contains(*(off + back.position))) and "ended on the reference" in back.reason
    assert keep_on_reference(inside, off, ref, bring_back=False) is inside
    # A reference with a no-data area: the valid part is what counts.
    valid = np.zeros(ref.shape, bool)
    valid[:, : ref.shape[1] // 2] = True
    half = ReferenceMap(ref.image, ref.transform, crs=ref.crs, valid=valid)
    mid = np.array([0.5 * (e0 + e1) - 30.0, origin[1]])
    out = keep_on_reference(_coasted([100.0, 0.0], 1.0), mid, half)
    assert bool(half.contains(*(mid + out.position))) and out.position[0] < 30.0


def test_a_unique_whole_reference_peak_needs_no_second_frame():
    """Lowe's ratio: a peak whose best rival is below 0.8 of it (relative margin 0.2) is taken
    alone; one that is merely distinct waits for the next frame."""

    def reloc(margin):
        return _fix(0.4, margin).with_(position=np.zeros(2), status="relocalised")

    fix, cand = confirm(reloc(0.1), None, None, min_margin=0.05, unique_margin=0.2)
    assert fix.valid and cand is None
    fix, cand = confirm(reloc(0.02), None, None, min_margin=0.05, unique_margin=0.2)
    assert not fix.valid and cand is not None
    fix, cand = confirm(reloc(0.04), None, None, min_margin=0.05, unique_margin=0.2)
    assert not fix.valid and cand is not None


def test_bad_margin_parameters_are_refused():
    for bad in ({"fix_min_margin": -0.1}, {"reloc_min_margin": float("nan")}):
        with pytest.raises(ConfigError, match=next(iter(bad))):
            NavigatorConfig(**bad)
    with pytest.raises(ConfigError, match="reloc_unique_margin"):
        NavigatorConfig(reloc_unique_margin=0.0)
    assert NavigatorConfig(reloc_unique_margin=float("inf")).reloc_unique_margin == float("inf")


def stripes_flight(n: int = 6):
    """Frames flying east over :func:`tiled_reference` at 4 m per frame, the navigator
    started off the reference (lost): every frame is matched over the whole reference, where
    every period holds a copy."""
    ref = tiled_reference()
    e, n0 = map_of_pixel(ref, 200.0, 250.0)
    records = [make_record(i, (e + 4.0 * i, n0), 90.0) for i in range(n)]

    def load(rec):
        return render_frame_image(ref, rec.position, rec.heading)

    e0, _, _, _ = ref.extent()
    return Flight(records, load, ref, name="stripes"), np.array([e0 - 50.0, n0])


def _fly_stripes(**config):
    regs = registries()
    nav = Navigator(
        chooser=FixedChooser("gauss+none+gradorient"),
        vo=regs.vo.create("sift"),
        fuser=regs.fusers.create("nextpf", n_particles=300),
        config=NavigatorConfig(**config),
    )
    flight, start = stripes_flight()
    return list(nav.run(flight, start=start, rng=np.random.default_rng(0)))


def test_on_repetitive_texture_no_false_relocalisation_is_believed():
    steps = _fly_stripes()
    assert all(not s.fix.valid for s in steps), [s.fix.reason for s in steps]
    # Every frame after the first has the previous frame's VO to be confirmed through: what
    # refuses it is the margin, not the wait for a second frame.
    assert all(s.fix.reason.startswith(AMBIGUOUS_PREFIX) for s in steps[1:])
