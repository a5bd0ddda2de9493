"""Run logs: every message against its topic's schema, metadata against types, ranges and its
SHA-256, and recovery that goes on past a damaged chunk (issue #14, items 2 and 3).

The crafted files of the issue are rebuilt here as valid MCAP files (the metadata hash is
recomputed, so only the value checks can catch them) and each must give one RecordingError
naming the file, the record and what was wrong.
"""

from __future__ import annotations

import json
import struct
import warnings
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from mlauvv.cli import main
from mlauvv.errors import RecordingError
from mlauvv.framework.runlog import topics as T
from mlauvv.framework.runlog.reader import METADATA_HASH_KEY, RecordingWarning, read_run
from mlauvv.framework.runlog.writer import metadata_hash
from recording_helpers import fly_and_record, line_flight

N = 8


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("run") / "run.mcap"
    fly_and_record(path, line_flight(N))
    return path


def rewrite(src: Path, dst: Path, *, message=None, metadata=None, rehash: bool = True) -> Path:
    """Copy run ``src`` to ``dst``, passing each JSON message (topic, dict) and the run metadata
    (dict of str) through the given functions; a message function returning None drops it."""
    with open(src, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        metas = [(m.name, dict(m.metadata)) for m in reader.iter_metadata()]
        msgs = [(c.topic, m.log_time, m.data) for _s, c, m in reader.iter_messages()]
    with open(dst, "wb") as out:
        w = Writer(out, compression=CompressionType.ZSTD)
        w.start(profile="", library="mlauvv")
        ids = {}
        for ch in summary.channels.values():
            sc = summary.schemas[ch.schema_id]
            sid = w.register_schema(sc.name, sc.encoding, sc.data)
            ids[ch.topic] = w.register_channel(ch.topic, ch.message_encoding, sid)
        for name, md in metas:
            if name == T.METADATA_NAME and metadata is not None:
                md = metadata(md)
                if rehash:
                    md[METADATA_HASH_KEY] = metadata_hash(md)
            w.add_metadata(name, md)
        for topic, t, data in msgs:
            if message is not None and topic in {j.topic for j in T.JSON_TOPICS}:
                obj = message(topic, json.loads(data))
                if obj is None:
                    continue
                data = json.dumps(obj).encode()
            w.add_message(ids[topic], t, data, t)
        w.finish()
    return dst


def on(topic: str, seq: int, edit):
    def f(t, m):
        if t == topic and m.get("seq") == seq:
            return edit(dict(m))
        return m

    return f


def drop(key):
    def f(m):
        m.pop(key)
        return m

    return f


def setv(key, value):
    def f(m):
        m[key] = value
        return m

    return f


MESSAGE_CASES = [
    (T.DECISION.topic, 2, drop("pipeline"), r"/selector/decision seq 2: 'pipeline' is a required"),
    (T.FIX.topic, 1, drop("position"), r"/measurement/fix seq 1: 'position' is a required"),
    (T.FRAME.topic, 3, setv("seq", "x"), r"/frame message at log time \d+ ns: seq: 'x' is not"),
    (T.FRAME.topic, 3, setv("timestamp", "noon"), r"/frame seq 3: timestamp: 'noon' is not"),
    (T.FUSION.topic, 4, setv("mean", [1.0, 2.0, 3.0]), r"/fusion/state seq 4: mean: .*too long"),
    (T.FUSION.topic, 4, setv("seq", -5), r"/fusion/state seq -5: seq is -5; expected an integer"),
    (T.FIX.topic, 0, setv("covariance", [[1, 0], [0]]), r"/measurement/fix seq 0: covariance"),
    (T.FUSION.topic, 5, setv("seq", 4), r"/fusion/state seq 4 appears twice"),
]


@pytest.mark.parametrize(("topic", "seq", "edit", "match"), MESSAGE_CASES)
def test_a_message_that_breaks_its_schema_is_named(good, tmp_path, topic, seq, edit, match):
    bad = rewrite(good, tmp_path / "bad.mcap", message=on(topic, seq, edit))
    with pytest.raises(RecordingError, match=r"bad\.mcap: " + match):
        read_run(bad)


def nested(depth: int) -> str:
    return "[" * depth + "]" * depth


METADATA_CASES = [
    ("fuser", json.dumps(["nextpf"]), r"run metadata: fuser: \['nextpf'\] is not of type 'object'"),
    ("navigator", json.dumps("fast"), r"run metadata: navigator: 'fast' is not of type 'object'"),
    ("seed", json.dumps("abc"), r"run metadata: seed: 'abc' is not of type 'integer'"),
    ("seed", json.dumps(-1), r"run metadata: seed: -1 is less than the minimum of 0"),
    ("version", "abc", r"run metadata 'version' is 'abc', not a number"),
    ("fuser", json.dumps({"name": "nextpf", "params": {"n_particles": 10**12}}),
     r"run metadata 'fuser.params': n_particles is 1000000000000; expected an integer in \[1, "),
    ("fuser", json.dumps({"name": "nextpf", "params": {"n_particles": 30_000_000}}),
     r"run metadata 'fuser.params': n_particles is 30000000"),
    ("fuser", json.dumps({"name": "nextpf", "params": {"q": 7}}), r"run metadata 'fuser.params': q is 7"),
    ("init_sigma_m", json.dumps(-2.0), r"run metadata: init_sigma_m: -2.0 is less than or equal to the min"),
    ("config", nested(100_000), r"run metadata 'config': JSON nested 100000 deep, more than"),
    ("seed", "1e999", r"run metadata 'seed': 1e999 overflows a double"),
    ("seed", "Infinity", r"run metadata 'seed': Infinity is not a JSON number"),
]  # fmt: skip


@pytest.mark.parametrize(("key", "raw", "match"), METADATA_CASES)
def test_metadata_of_the_wrong_type_or_out_of_range_is_named(good, tmp_path, key, raw, match):
    bad = rewrite(good, tmp_path / "bad.mcap", metadata=lambda md: {**md, key: raw})
    with pytest.raises(RecordingError, match=r"bad\.mcap: " + match):
        read_run(bad)


def test_a_flipped_byte_in_the_metadata_is_caught_by_its_hash(good, tmp_path):
    data = bytearray(good.read_bytes())
    i = data.index(b"init_sigma_m") + len(b"init_sigma_m\x04\x00\x00\x00") + 1
    data[i] ^= 0x01  # a digit of the value changes: still valid JSON, still a number
    bad = tmp_path / "flip.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(RecordingError, match=r"flip\.mcap: .*does not match its SHA-256"):
        read_run(bad)


def test_replay_of_a_crafted_log_is_one_line_and_exit_2(good, tmp_path, capsys):
    bad = rewrite(good, tmp_path / "bad.mcap", message=on(T.FIX.topic, 1, drop("position")))
    assert main(["replay", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "bad.mcap" in err and "seq 1" in err


def test_a_missing_fusion_message_is_reported_not_dropped_silently(good, tmp_path):
    bad = rewrite(good, tmp_path / "gap.mcap", message=on(T.FUSION.topic, 3, lambda m: None))
    with pytest.warns(RecordingWarning, match=r"gap\.mcap: incomplete run; frames missing .*seq 3"):
        run = read_run(bad)
    assert run.seqs == [0, 1, 2, 4, 5, 6, 7]


def chunk_offsets(data: bytes) -> list[tuple[int, int]]:
    out, pos = [], 8
    while pos + 9 <= len(data):
        op, (length,) = data[pos], struct.unpack_from("<Q", data, pos + 1)
        if op == 0x06:
            out.append((pos, length))
        if op == 0x02:
            break
        pos += 9 + length
    return out


def test_recovery_skips_a_damaged_chunk_and_goes_on_with_the_next(good, tmp_path):
    data = good.read_bytes()
    chunks = chunk_offsets(data)
    assert len(chunks) == N  # the writer ends a chunk after every frame
    for k, (pos, length) in enumerate(chunks[:3]):
        b = bytearray(data)
        b[pos + 9 + length // 2] ^= 0xFF  # one flipped byte inside chunk k
        bad = tmp_path / f"flip{k}.mcap"
        bad.write_bytes(bytes(b))
        with pytest.warns(RecordingWarning, match=rf"flip{k}\.mcap.*recovered {N - 1} complete"):
            run = read_run(bad)
        assert run.seqs == [i for i in range(N) if i != k]


def test_a_damaged_length_field_resynchronises_on_the_next_chunk(good, tmp_path):
    data = good.read_bytes()
    pos, _ = chunk_offsets(data)[2]
    b = bytearray(data)
    b[pos + 6] ^= 0x10  # the chunk's record length now points past the end of the file
    bad = tmp_path / "len.mcap"
    bad.write_bytes(bytes(b))
    with pytest.warns(RecordingWarning, match="recovered"):
        run = read_run(bad)
    assert run.seqs == [0, 1, 3, 4, 5, 6, 7]


@pytest.mark.parametrize("fraction", [0.25, 0.5, 0.9])
def test_a_run_cut_early_recovers_the_frames_before_the_cut(good, tmp_path, fraction):
    data = good.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * fraction)])
    complete_chunks = sum(p + 9 + n <= len(data) * fraction for p, n in chunk_offsets(data))
    with warnings.catch_warnings(record=True):
        warnings.simplefilter("always")
        run = read_run(cut)
    assert len(run) == complete_chunks >= 1
