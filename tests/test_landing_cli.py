"""``mlauvv land``: per-frame and summary errors printed, everything logged to MCAP."""

from __future__ import annotations

import contextlib
import io
import json

import pytest
from mcap.reader import make_reader

from mlauvv.cli import main
from mlauvv.framework.runlog.landing_topics import METADATA_NAME, RUN_FORMAT

SPEC = "synthetic:seed=0,frames=4,end=3,width=320,cell=0.04"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """One run for all the checks: ``(mcap path, printed text)``."""
    out = tmp_path_factory.mktemp("land") / "run.mcap"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["land", SPEC, "--out", str(out)]) == 0
    return out, buf.getvalue()


def _messages(path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        msgs = [
            (ch.topic, m.log_time, json.loads(m.data))
            for _, ch, m in reader.iter_messages()
            if ch.message_encoding == "json"
        ]
        meta = {r.name: r.metadata for r in reader.iter_metadata()}
    return msgs, meta


def test_land_logs_distance_track_and_safe_areas_to_mcap(run):
    msgs, meta = _messages(run[0])
    dist = [m for t, _, m in msgs if t == "/landing/distance"]
    track = [m for t, _, m in msgs if t == "/landing/track"]
    safe = [m for t, _, m in msgs if t == "/landing/safe_areas"]
    assert [d["frame"] for d in dist] == [0, 1, 2, 3] and len(track) == 4 and len(safe) == 1
    # Log time is the frame's time (10 frames/s), never the wall clock.
    times = sorted(lt for t, lt, _ in msgs if t == "/landing/distance")
    assert times == [0, 100_000_000, 200_000_000, 300_000_000]
    for d in dist:
        assert d["valid"] and abs(d["range_error_m"]) < 0.03 * d["truth_range_m"]
        assert d["displacement_error_m"] < 0.05
    assert all(t["success"] for t in track)
    info = meta[METADATA_NAME]
    assert info["format"] == RUN_FORMAT
    summary = json.loads(info["summary"])
    assert summary["frames"] == 4 and summary["valid"] == 4
    assert summary["tracking_success"] == 1.0
    assert json.loads(info["config"])["estimator"] == "zncc"


def test_land_log_opens_in_foxglove_with_left_image_box_and_safe_area(run):
    """Read with mcap's own reader and protobuf decoder, as Foxglove would see it."""
    from mcap_protobuf.decoder import DecoderFactory

    with open(run[0], "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        names = [s.name for s in summary.schemas.values()]
        images, anns = [], []
        for schema, ch, m, msg in reader.iter_decoded_messages(
            topics=["/landing/left/image", "/landing/left/annotations"]
        ):
            (images if ch.topic.endswith("image") else anns).append((m.log_time, schema.name, msg))
    assert len(names) == len(set(names))  # each schema once
    assert [s for _, s, _ in images] == ["foxglove.CompressedImage"] * 4
    assert [s for _, s, _ in anns] == ["foxglove.ImageAnnotations"] * 4
    assert (
        [t for t, _, _ in images]
        == [t for t, _, _ in anns]
        == [0, 100_000_000, 200_000_000, 300_000_000]
    )
    import cv2
    import numpy as np

    first = cv2.imdecode(np.frombuffer(images[0][2].data, np.uint8), cv2.IMREAD_UNCHANGED)
    assert first.shape[1] == 320 and images[0][2].format == "jpeg"
    # Frame 0: safe-area candidates, the chosen box, the truth box and the tracked box, each a
    # closed 4-point loop inside the image; later frames: truth and tracked box with the range.
    a0 = anns[0][2]
    assert len(a0.points) >= 3 and all(len(p.points) == 4 for p in a0.points)
    for p in a0.points:
        assert all(0 <= q.x <= first.shape[1] and 0 <= q.y <= first.shape[0] for q in p.points)
    assert len(anns[1][2].points) == 2 and anns[1][2].texts[0].text.startswith("range ")


def test_land_prints_per_frame_rows_and_the_summary(run):
    out = run[1]
    assert "tracking success" in out and "mean |range error|" in out
    assert out.count(" ok ") >= 4  # four frames, each tracked


@pytest.mark.parametrize(
    "argv, message",
    [
        (["land", "synthetic:seed=x"], "seed must be int"),
        (["land", "synthetic:colour=red"], "bad item 'colour=red'"),
        (["land", "/no/such/folder"], "no such folder"),
        (["land", SPEC, "--estimator-params", "[1]"], "must be a JSON object"),
        (["land", SPEC, "--estimator", "nope"], "nope"),
        (["land", SPEC, "--box", "anywhere"], "box must be one of"),
    ],
)
def test_bad_arguments_give_one_line_and_exit_code_2(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err.replace("\n", " ")


def test_land_can_track_the_best_safe_area_or_measure_the_centre_untracked(tmp_path):
    from mlauvv.framework.landing.run import LandingConfig, land
    from mlauvv.framework.landing.sequence import open_sequence

    seq = open_sequence("synthetic:seed=2,frames=2,end=5,width=240,cell=0.04")
    out = tmp_path / "safe.mcap"
    run = land(seq, LandingConfig(box="safe"), out=out)
    msgs, _ = _messages(out)
    (safe,) = [m for t, _, m in msgs if t == "/landing/safe_areas"]
    assert safe["candidates"] and safe["chosen"] == safe["candidates"][0]["box"]
    assert run.rows[0]["distance"]["box"] == safe["chosen"]
    assert sum(c["truly_safe"] for c in safe["candidates"]) >= len(safe["candidates"]) - 1
    untracked = land(seq, LandingConfig(box="centre", track=False))
    assert all(r["track"] is None for r in untracked.rows)
    assert untracked.rows[0]["distance"]["box"] == [80, 60, 80, 60]
    assert untracked.summary["tracking_success"] is None
