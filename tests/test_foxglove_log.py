"""Run logs as Foxglove opens them: real time, heading in LocationFix, each schema once."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from mlauvv.framework.core.types import Flight
from mlauvv.framework.runlog import topics as T
from mlauvv.framework.runlog.geo import time_origin_ns
from mlauvv.framework.runlog.writer import read_run
from recording_helpers import fly_and_record, line_flight

ORIGIN_NS = 1_371_041_653_250_000_000  # 2013-06-12T12:54:13.25Z

DOCS = Path(__file__).resolve().parents[1] / "docs"


def _dated(flight: Flight) -> Flight:
    return Flight(flight.records, flight._loader, flight.reference, name=flight.name,
                  crs=flight.crs, metadata={"time_origin": "2013-06-12T12:54:13.25Z"})  # fmt: skip


@pytest.fixture(scope="module")
def dated_run(tmp_path_factory):
    path = tmp_path_factory.mktemp("fox") / "dated.mcap"
    steps = fly_and_record(path, _dated(line_flight(5)))
    return path, steps


def _decoded(path, topics):
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        out = [
            (ch.topic, m.log_time, msg)
            for _, ch, m, msg in reader.iter_decoded_messages(topics=topics)
        ]
    return summary, out


def test_time_origin_parses_iso_and_ns_and_refuses_junk():
    assert time_origin_ns({"time_origin": "2013-06-12T12:54:13.25Z"}) == ORIGIN_NS
    assert time_origin_ns({"time_origin": "2013-06-12T12:54:13.25"}) == ORIGIN_NS  # naive = UTC
    assert time_origin_ns({"time_origin": "2013-06-12T14:54:13.25+02:00"}) == ORIGIN_NS
    assert time_origin_ns({"time_origin_ns": 5, "time_origin": "2013-06-12"}) == 5
    assert time_origin_ns({"time_origin": "yesterday"}) is None
    assert time_origin_ns({}) is None and time_origin_ns(None) is None


def test_log_time_is_the_flights_real_time_and_frame_times_stay(dated_run):
    path, steps = dated_run
    summary, msgs = _decoded(path, [T.ESTIMATE_FIX.topic, T.TRUTH_POSE.topic])
    frames = [(t, m) for topic, t, m in msgs if topic == T.TRUTH_POSE.topic]
    assert [t for t, _ in frames] == [ORIGIN_NS + round(s.timestamp * 1e9) for s in steps]
    assert summary.statistics.message_start_time >= ORIGIN_NS  # Foxglove opens on 2013-06-12
    run = read_run(path)
    assert run.metadata["flight"]["time_origin_ns"] == ORIGIN_NS
    np.testing.assert_array_equal(run.timestamps, [s.timestamp for s in steps])


def test_synthetic_like_flights_without_a_date_keep_zero_based_times(tmp_path):
    path = tmp_path / "undated.mcap"
    steps = fly_and_record(path, line_flight(3))
    _, msgs = _decoded(path, [T.TRUTH_POSE.topic])
    assert [t for _, t, _ in msgs] == [round(s.timestamp * 1e9) for s in steps]


def test_location_fix_carries_heading_in_radians_clockwise_from_north(dated_run):
    path, steps = dated_run
    flight = line_flight(5)
    _, msgs = _decoded(path, [T.TRUTH_FIX.topic, T.ESTIMATE_FIX.topic])
    truth = [m for topic, _, m in msgs if topic == T.TRUTH_FIX.topic]
    est = [
        (m, s)
        for (topic, _, m), s in zip(
            [x for x in msgs if x[0] == T.ESTIMATE_FIX.topic], steps, strict=True
        )
    ]
    assert len(truth) == 5
    for m, rec in zip(truth, flight.records, strict=True):
        assert m.HasField("heading")
        assert m.heading == pytest.approx(math.radians(rec.heading % 360.0))
    for m, step in est:
        h = step.fix.extras.get("heading_deg") if step.fix.valid else None
        want = h if isinstance(h, (int, float)) else flight.records[step.frame].heading
        assert m.HasField("heading") and m.heading == pytest.approx(math.radians(want % 360.0))
        assert m.position_covariance_type == m.PositionCovarianceType.KNOWN


def test_each_schema_is_written_once(dated_run):
    path, _ = dated_run
    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    names = [s.name for s in summary.schemas.values()]
    assert len(names) == len(set(names))
    by_schema = {}
    for ch in summary.channels.values():
        by_schema.setdefault(summary.schemas[ch.schema_id].name, []).append(ch.topic)
    # Two channels share each of these schemas, through one schema record.
    assert sorted(by_schema["mlauvv.Measurement"]) == [T.FIX.topic, T.VO.topic]
    assert (
        len(by_schema["foxglove.LocationFix"]) == 2 and len(by_schema["foxglove.PoseInFrame"]) == 2
    )


def _leaves(node):
    if isinstance(node, str):
        return [node]
    return _leaves(node["first"]) + _leaves(node["second"])


def _message_paths(layout):
    paths = []
    for cfg in layout["configById"].values():
        paths += [p["value"] for p in cfg.get("paths", [])]
        if "topicPath" in cfg:
            paths.append(cfg["topicPath"])
    return paths


def test_foxglove_navigation_layout_has_map_image_plots_on_topics_the_run_has(dated_run):
    layout = json.loads((DOCS / "foxglove-navigation-layout.json").read_text())
    panels = layout["configById"]
    assert {"Map", "Image", "Plot"} <= {k.split("!")[0] for k in panels}
    assert set(_leaves(layout["layout"])) == set(panels)  # every panel placed and configured
    assert panels["Image!mlauvv-camera"]["imageMode"]["imageTopic"] == T.IMAGE.topic
    assert panels["Map!mlauvv-map"]["followTopic"] == T.ESTIMATE_FIX.topic
    # Every plotted field exists in the messages of a real run.
    path, _ = dated_run
    with open(path, "rb") as fh:
        first = {}
        for _, ch, m in make_reader(fh).iter_messages():
            if ch.message_encoding == "json":
                first.setdefault(ch.topic, json.loads(m.data))
    paths = _message_paths(layout)
    assert len(paths) >= 5
    for p in paths:
        topic, field = p.split(".", 1)
        assert field in first[topic], p


def test_foxglove_landing_layout_uses_the_landing_topics():
    from mlauvv.framework.runlog import landing_topics as L

    layout = json.loads((DOCS / "foxglove-landing-layout.json").read_text())
    panels = layout["configById"]
    assert set(_leaves(layout["layout"])) == set(panels)
    assert panels["Image!mlauvv-left"]["imageMode"]["imageTopic"] == L.LEFT_IMAGE.topic
    props = {t.topic: t.schema["properties"] for t in L.LANDING_TOPICS}
    for p in _message_paths(layout):
        topic, field = p.split(".", 1)
        assert field in props[topic], p


def test_a_crs_pyproj_does_not_know_costs_only_the_map_topics(tmp_path):
    from mlauvv.framework.runlog.writer import RecordingWarning

    fl = line_flight(2)
    odd = Flight(fl.records, fl._loader, fl.reference, name="odd", crs="EPSG:99999999")
    path = tmp_path / "odd.mcap"
    with pytest.warns(RecordingWarning, match="no LocationFix topics"):
        fly_and_record(path, odd)
    _, msgs = _decoded(path, [T.ESTIMATE_FIX.topic, T.ESTIMATE_POSE.topic])
    assert {t for t, _, _ in msgs} == {T.ESTIMATE_POSE.topic} and len(read_run(path)) == 2
