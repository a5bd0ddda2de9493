"""MCAP runs: what the writer logs reads back exactly, in mlauvv and in the plain mcap reader."""

from __future__ import annotations

import dataclasses
import json
import math

import cv2
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer
from mcap_protobuf.decoder import DecoderFactory

from mlauvv.errors import DataError, RecordingError
from mlauvv.framework.core.geo import utm_to_latlon
from mlauvv.framework.core.types import Measurement
from mlauvv.framework.navigation.navigator import Choice, Fault, NavigatorConfig
from mlauvv.framework.navigation.replay import refuse_run
from mlauvv.framework.runlog import topics as T
from mlauvv.framework.runlog.writer import (
    RecordingWarning,
    RunWriter,
    decode_measurement,
    encode_measurement,
    read_run,
)
from recording_helpers import fly_and_record, line_flight


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    """An 8-frame run recorded with small chunks (so that a cut file keeps some frames)."""
    path = tmp_path_factory.mktemp("run") / "run.mcap"
    cfg = NavigatorConfig(keep_images=True)
    steps = fly_and_record(path, line_flight(8), config=cfg, chunk_size=2048, max_particles=10)
    return path, steps


def _same_measurement(a: Measurement | None, b: Measurement | None) -> None:
    if a is None or b is None:
        assert a is b
        return
    np.testing.assert_array_equal(a.position, b.position)  # NaN == NaN here
    if a.covariance is None:
        assert b.covariance is None
    else:
        np.testing.assert_array_equal(a.covariance, b.covariance)
    for k in ("valid", "reason", "source", "kind"):
        assert getattr(a, k) == getattr(b, k)
    for k in ("confidence", "runtime_ms"):
        x, y = getattr(a, k), getattr(b, k)
        assert (math.isnan(x) and math.isnan(y)) or x == y


def test_run_reads_back_exactly(flown):
    path, steps = flown
    run = read_run(path)
    assert len(run) == len(steps) == 8 and not run.truncated
    np.testing.assert_array_equal(run.estimate, [s.estimate for s in steps])
    np.testing.assert_array_equal(run.covariance, [s.covariance for s in steps])
    np.testing.assert_array_equal(run.prediction, [s.prediction for s in steps])
    np.testing.assert_array_equal(run.truth, [s.truth for s in steps])
    np.testing.assert_array_equal(run.ess, [s.ess for s in steps])
    assert run.status == [s.fusion_status for s in steps]
    assert run.frames == [s.frame for s in steps]
    assert [c.pipeline for c in run.choices] == [s.choice.pipeline for s in steps]
    assert run.vo[0] is None  # no displacement into the first frame
    for s, fix, vo in zip(steps, run.fixes, run.vo, strict=True):
        _same_measurement(s.fix, fix)
        _same_measurement(s.vo, vo)
    np.testing.assert_array_equal(run.start, steps[0].truth)
    assert run.fuser_name == "nextpf" and run.fuser_params["n_particles"] == 200
    assert run.seed == 3 and run.init_sigma_m == 5.0
    assert run.metadata["flight"]["crs"] == "EPSG:32617"
    assert set(run.metadata["versions"]) >= {"mlauvv", "numpy", "mcap"}
    assert len(run.fusion[-1]["particles"]) == 10


def test_replay_with_logged_parameters_reproduces_estimates_bit_for_bit(flown):
    path, steps = flown
    run = read_run(path)
    np.testing.assert_array_equal(refuse_run(run), [s.estimate for s in steps])
    other = refuse_run(run, params={"q": 0.5})
    assert not np.array_equal(other, run.estimate)
    assert not np.array_equal(refuse_run(run, seed=4), run.estimate)


def test_gated_fixes_are_logged_invalid_and_replay_exactly(tmp_path):
    path = tmp_path / "gated.mcap"
    steps = fly_and_record(path, line_flight(5), config=NavigatorConfig(min_confidence=1e9))
    run = read_run(path)
    assert all(not f.valid and f.reason.startswith("gated") for f in run.fixes)
    # The gated fix keeps its position: the log says where it was, the fuser did not use it.
    assert np.isfinite(run.fixes[0].position).all()
    np.testing.assert_array_equal(refuse_run(run), [s.estimate for s in steps])


def test_innovation_gate_and_coasting_replay_exactly(tmp_path):
    """A tight innovation gate rejects fixes and VO failures are coasted over: both logged."""
    path = tmp_path / "gate.mcap"
    cfg = NavigatorConfig(gate_chi2=0.05, coast_frames=5)
    steps = fly_and_record(path, line_flight(8), config=cfg)
    run = read_run(path)
    gated = [f for f in run.fixes if f.reason.startswith("gated: innovation")]
    assert gated, "the tight gate should reject some fixes"
    assert run.gate_chi2 == 0.05
    coasted = [i for i, r in enumerate(run.vo_raw) if r is not None]
    assert coasted, "the ORB failures of this flight should be coasted over"
    for i in coasted:
        assert not run.vo_raw[i].valid and run.vo[i].reason.startswith("coasting")
        _same_measurement(steps[i].vo_raw, run.vo_raw[i])
    np.testing.assert_array_equal(refuse_run(run), [s.estimate for s in steps])
    # Without the gate every fix the pipelines made is fused: another trajectory.
    assert not np.array_equal(refuse_run(run, gate_chi2=None), run.estimate)


def test_single_frame_run_replays(tmp_path):
    path = tmp_path / "one.mcap"
    steps = fly_and_record(path, line_flight(1))
    run = read_run(path)
    assert len(run) == 1 and run.vo == [None]
    np.testing.assert_array_equal(refuse_run(run), [steps[0].estimate])


def test_empty_run_has_no_frames_and_refuses_replay(tmp_path):
    path = tmp_path / "empty.mcap"
    with RunWriter(path, metadata={"seed": 0}):
        pass
    run = read_run(path)
    assert len(run) == 0 and run.estimate.shape == (0, 2)
    with pytest.raises(DataError, match="no complete frame"):
        refuse_run(run)


def test_plain_mcap_reader_decodes_foxglove_topics(flown):
    path, steps = flown
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        counts = reader.get_summary().statistics.channel_message_counts
        channels = reader.get_summary().channels
        by_topic = {channels[c].topic: n for c, n in counts.items()}
        decoded = {}
        for _, channel, message, proto in reader.iter_decoded_messages(
            topics=[T.TRUTH_FIX.topic, T.IMAGE.topic, T.ESTIMATE_POSE.topic]
        ):
            decoded.setdefault(channel.topic, []).append((message, proto))
    for topic in (T.FRAME.topic, T.FUSION.topic, T.FIX.topic, T.IMAGE.topic, T.TRUTH_POSE.topic):
        assert by_topic[topic] == 8
    assert by_topic[T.VO.topic] == 7
    message, fix = decoded[T.TRUTH_FIX.topic][2]
    assert message.log_time == round(steps[2].timestamp * 1e9)  # log time is frame time
    lat, lon = utm_to_latlon(*steps[2].truth, zone=17, north=True)
    # pyproj and the in-house series agree to a few 1e-15 degrees (well under a millimetre).
    assert (fix.latitude, fix.longitude) == pytest.approx((float(lat), float(lon)), abs=1e-11)
    _, image = decoded[T.IMAGE.topic][0]
    assert image.format == "jpeg"
    img = cv2.imdecode(np.frombuffer(image.data, np.uint8), cv2.IMREAD_UNCHANGED)
    assert img.shape == (288, 360)
    _, pose = decoded[T.ESTIMATE_POSE.topic][3]
    origin = np.round(steps[0].truth)
    assert pose.pose.position.x == pytest.approx(steps[3].estimate[0] - origin[0])


def test_a_nad83_flight_gets_wgs84_location_topics(tmp_path):
    """Any CRS PROJ knows gives location fixes, not only WGS84 / UTM (here NAD83 / UTM 14N)."""
    import pyproj

    path = tmp_path / "nad83.mcap"
    steps = fly_and_record(path, line_flight(3, crs="EPSG:26914"), max_particles=10)
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        fixes = [p for _, _, _, p in reader.iter_decoded_messages(topics=[T.TRUTH_FIX.topic])]
    assert len(fixes) == 3
    to_ll = pyproj.Transformer.from_crs("EPSG:26914", "EPSG:4326", always_xy=True)
    lon, lat = to_ll.transform(*steps[1].truth)
    assert (fixes[1].latitude, fixes[1].longitude) == pytest.approx((lat, lon), abs=1e-9)
    assert 35 < lat < 50 and -105 < lon < -93  # UTM 14N: the US Great Plains


def test_truncated_run_reads_up_to_its_last_chunk_with_a_warning(flown, tmp_path):
    path, steps = flown
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    with pytest.warns(RecordingWarning, match=r"cut\.mcap.*recovered \d+ complete frames"):
        run = read_run(cut)
    assert run.truncated and 0 < len(run) < 8
    n = len(run)
    np.testing.assert_array_equal(run.estimate, [s.estimate for s in steps[:n]])
    np.testing.assert_array_equal(refuse_run(run), run.estimate)  # a prefix replays too


def test_corrupt_chunk_reads_the_frames_before_it(flown, tmp_path):
    path, _ = flown
    data = bytearray(path.read_bytes())
    mid = len(data) // 2
    data[mid : mid + 64] = bytes(64)  # zeros over part of a compressed chunk
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    with pytest.warns(RecordingWarning, match="bad.mcap"):
        run = read_run(bad)
    assert len(run) < 8


def test_cut_before_metadata_is_refused(flown, tmp_path):
    path, _ = flown
    cut = tmp_path / "stub.mcap"
    cut.write_bytes(path.read_bytes()[:40])
    with pytest.raises(RecordingError, match=r"stub\.mcap.*truncated or corrupt"):
        read_run(cut)


def test_non_mcap_file_is_refused(tmp_path):
    p = tmp_path / "notes.mcap"
    p.write_text("frame,e,n\n0,1,2\n")
    with pytest.raises(RecordingError, match=r"notes\.mcap: not an MCAP file"):
        read_run(p)
    with pytest.raises(RecordingError, match="cannot read"):
        read_run(tmp_path / "missing.mcap")


def test_foreign_mcap_is_not_an_mlauvv_run(tmp_path):
    p = tmp_path / "ros.mcap"
    with open(p, "wb") as fh:
        w = Writer(fh)
        w.start()
        sid = w.register_schema("x", "jsonschema", b"{}")
        ch = w.register_channel("/imu", "json", sid)
        w.add_message(ch, 0, json.dumps({"a": 1}).encode(), 0)
        w.add_metadata("other", {"format": "something"})
        w.finish()
    with pytest.raises(RecordingError, match=r"ros\.mcap: an MCAP file but not an mlauvv run"):
        read_run(p)


def test_non_finite_numbers_round_trip():
    m = Measurement(
        position=[1.0, 2.0], confidence=math.inf, runtime_ms=math.nan, source="x", extras={"a": 1}
    )
    d = json.loads(json.dumps(encode_measurement(m, 4, 0), allow_nan=False))
    back = decode_measurement(d)
    assert back.confidence == math.inf and math.isnan(back.runtime_ms)
    assert back.extras == {"a": 1}
    inv = Measurement.invalid("lost", kind="displacement", source="orb")
    _same_measurement(inv, decode_measurement(encode_measurement(inv, 0, 0)))


def test_selector_decision_and_faults_round_trip(flown, tmp_path):
    _, steps = flown
    choice = Choice("gauss+canny+ncc", np.array([1.5, math.nan]), ("edges", "texture"),
                    {"gauss+canny+ncc": 0.7, "none+sobel+ncc": 0.3}, 1.25)  # fmt: skip
    fault = Fault(steps[1].frame, "vo", "orb", "RuntimeError: boom")
    mod = [steps[0], dataclasses.replace(steps[1], choice=choice, faults=[fault])]
    path = tmp_path / "sel.mcap"
    with RunWriter(path, metadata={"seed": 3}) as w:
        for i, s in enumerate(mod):
            w.write_step(i, None, s)
    run = read_run(path)
    got = run.choices[1]
    assert got.pipeline == choice.pipeline and got.feature_names == choice.feature_names
    np.testing.assert_array_equal(got.features, choice.features)
    assert got.probabilities == choice.probabilities and got.runtime_ms == 1.25
    assert run.choices[0].features is None
    assert run.faults == [fault]
    assert list(run.steps())[1].faults == [fault]


def test_writer_refuses_out_of_order_steps_and_negative_time(flown, tmp_path):
    _, steps = flown
    with RunWriter(tmp_path / "w.mcap", metadata={}) as w:
        with pytest.raises(RecordingError, match="out of order"):
            w.write_step(1, None, steps[1])
        with pytest.raises(RecordingError, match="timestamp -1"):
            w.write_step(0, None, dataclasses.replace(steps[0], timestamp=-1.0))
    with pytest.raises(RecordingError, match="outside"):
        RunWriter(tmp_path / "x.mcap", metadata={}).write_step(0, None, steps[0])
