"""Train a cost-sensitive selector on two flights over cheap + robust candidates, fly a third.

End to end: performance tables of two small synthetic flights (a cheap NCC chain and the
appearance-robust gradient-orientation matcher), ``stats8+lock`` features of the same frames,
one leave-nothing-out fit of ``regression-rf`` on both flights with a time weight in the
criteria, the model written to JSON, then ``mlauvv fly`` on a third flight with
``--selector model.json``: every decision in the run log names one of the candidates, and the
features logged with it are the model's.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from mcap.reader import make_reader

from mlauvv.cli import main
from mlauvv.datasets.flightsource import parse_flight_source
from mlauvv.errors import ConfigError
from mlauvv.framework.core.types import Frame
from mlauvv.framework.evaluation.evaluate import evaluate_flight
from mlauvv.framework.evaluation.prematch import PrematchFeatures
from mlauvv.selectors.costsensitive import RegressionRFSelector
from mlauvv.selectors.featuretable import compute_feature_table
from mlauvv.selectors.persistence import SelectorModel, load_model, save_model
from mlauvv.selectors.scenario import flights_scenario
from mlauvv.selectors.targets import Criteria, SelectionData

CANDIDATES = ["none+canny+ncc", "gauss+none+gradorient"]
SPEC = "stats8+lock"


def _data(source: str, criteria: Criteria) -> SelectionData:
    fl = parse_flight_source(source).open()
    table = evaluate_flight(fl, CANDIDATES, n_workers=1)
    feats = compute_feature_table(fl, spec=SPEC)
    return SelectionData.from_table(table, criteria).with_features(feats)


@pytest.fixture(scope="module")
def model_file(tmp_path_factory):
    crit = Criteria.parse("error=1,time_ms=0.5")
    datas = [_data(f"synthetic:{s}:small:8", crit) for s in (1, 2)]
    scen = flights_scenario(datas, ["seed1", "seed2"])
    assert len(scen) == 16 and scen.algorithms == sorted(CANDIDATES)
    cost = np.asarray(scen.performance, dtype=float)
    best = np.asarray(scen.algorithms)[cost.argmin(1)]
    sel = RegressionRFSelector(tune=False, random_state=0).fit(
        scen.X, best, costs=cost, candidates=list(scen.algorithms)
    )
    model = SelectorModel(
        selector_name="regression-rf", selector=sel, pipelines=list(scen.algorithms),
        feature_spec=SPEC, feature_names=list(scen.feature_names), target="frame",
        criteria=crit.to_dict(),
    )  # fmt: skip
    path = save_model(model, tmp_path_factory.mktemp("model") / "m.json")
    return path


def test_model_over_robust_candidates_round_trips(model_file):
    m = load_model(model_file)
    assert sorted(m.pipelines) == sorted(CANDIDATES)
    assert m.feature_names[-2:] == ["selfmatch_x", "selfmatch_y"]


def test_fly_a_third_flight_with_the_model(model_file, tmp_path, capsys):
    run = tmp_path / "run.mcap"
    rc = main(["fly", "synthetic:3:small:8", "--selector", str(model_file), "--particles", "200",
               "--out", str(run)])  # fmt: skip
    assert rc == 0, capsys.readouterr().err
    with open(run, "rb") as fh:
        reader = make_reader(fh)
        decisions = [
            json.loads(m.data) for _s, _c, m in reader.iter_messages(topics=["/selector/decision"])
        ]
    assert len(decisions) == 8
    assert {d["pipeline"] for d in decisions} <= set(CANDIDATES)
    names = load_model(model_file).feature_names
    assert all(list(d["features"]) == names for d in decisions)


def test_prematch_context_is_finite_and_neutral_on_a_constant_frame():
    fl = parse_flight_source("synthetic:3:small:4").open()
    ctx = PrematchFeatures()
    peaks = []
    for frame in fl:
        truth = np.asarray(frame.position, dtype=float)
        good = ctx.extract_frame(frame, fl.reference, truth)
        assert good.shape == (len(ctx.feature_names),) and np.isfinite(good).all()
        assert good[3] == pytest.approx(frame.camera.gsd(frame.altitude))
        assert 0.0 < good[4] < 1.0  # the footprint fits the default window
        peaks.append(good[1])
    assert max(peaks) > 0.3  # the coarse match finds the frame's place at the true prior
    # A constant frame has no peak: the neutral values, never NaN.
    f0 = fl[0]
    flat = Frame(f0.record, np.full_like(f0.gray, 128))
    v = ctx.extract_frame(flat, fl.reference, np.asarray(f0.position, dtype=float))
    assert v[0] == 0.0 and v[1] == 0.0 and v[2] == 1.0
    assert v.shape == (5,)
    w = PrematchFeatures(cross_date=True).extract_frame(flat, fl.reference, f0.position)
    assert w.shape == (7,) and w[5] == 0.0 and w[6] == 0.0  # no orientation, no energy


def test_prematch_orientation_cue_compares_edge_directions():
    from mlauvv.framework.evaluation.prematch import _correlation, _orientation_histogram

    ramp = (np.arange(64) // 4 % 2 * 200 + 20).astype(np.float32)
    vertical = np.tile(ramp, (64, 1))  # edges along y: gradients along x
    diag = np.add.outer(np.arange(64), np.arange(64)) // 6 % 2 * 200.0 + 20.0
    h_v, e_v = _orientation_histogram(vertical, None)
    h_h, _ = _orientation_histogram(np.ascontiguousarray(vertical.T), None)
    h_d, _ = _orientation_histogram(diag.astype(np.float32), None)
    assert _correlation(h_v, h_v) == pytest.approx(1.0)
    assert _correlation(h_v, h_h) < 0.0 and _correlation(h_v, h_d) < 0.5
    assert e_v > 0.0
    flat, e0 = _orientation_histogram(np.full((16, 16), 9.0, np.float32), None)
    assert e0 == 0.0 and _correlation(flat, h_v) == 0.0  # no direction: no agreement claimed
    # A mask keeps only the footprint's inside (one ring less than the mask).
    mask = np.zeros((64, 64), bool)
    mask[:, :32] = True
    h_m, _ = _orientation_histogram(vertical, mask)
    assert h_m.sum() < h_v.sum() and _correlation(h_m, h_v) == pytest.approx(1.0, abs=1e-6)


def test_prematch_bad_params_are_config_errors():
    fl = parse_flight_source("synthetic:3:small:1").open()
    with pytest.raises(ConfigError, match="factor"):
        PrematchFeatures(factor=0).extract_frame(fl[0], fl.reference, fl[0].position)
    with pytest.raises(ConfigError, match="cross_date"):
        PrematchFeatures(cross_date="yes").extract_frame(fl[0], fl.reference, fl[0].position)
