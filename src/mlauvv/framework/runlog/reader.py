"""Reading mlauvv MCAP runs back (:func:`read_run`) (re-fusing them is :mod:`mlauvv.framework.navigation.replay`).

The file is read record by record (:mod:`~mlauvv.framework.runlog.recover`), validating chunk
CRCs and skipping a damaged chunk to go on with the next, so a run killed midway, or damaged,
yields every complete frame that survives (with a :class:`RecordingWarning`), while a file that
is not MCAP, an MCAP that is not an mlauvv run, or a message or metadata that does not match
its schema (:mod:`~mlauvv.framework.runlog.checks`; the metadata also carries a SHA-256) raises
:class:`~mlauvv.errors.RecordingError` naming the file and the record.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.records import Channel, Message, Metadata

from mlauvv.errors import MlauvvError, RecordingError
from mlauvv.framework.core.steps import Choice, Fault, Step
from mlauvv.framework.core.types import Measurement
from mlauvv.framework.runlog import checks
from mlauvv.framework.runlog import topics as T
from mlauvv.framework.runlog.codec import _unmat, _unnum, _unvec, decode_measurement

MCAP_MAGIC = b"\x89MCAP0\r\n"
START_METADATA = "mlauvv.start"
CHANNELS_METADATA = "mlauvv.channels"
"""Topic -> channel id, outside any chunk (channel records live in the first chunk)."""
METADATA_HASH_KEY = checks.METADATA_HASH_KEY


class RecordingWarning(UserWarning):
    """A run file was read only in part (truncated or corrupt after some frames)."""


@dataclass
class RunData:
    """A run read back: metadata and per-frame arrays/measurements in flying order."""

    path: Path
    metadata: dict[str, Any]
    start: np.ndarray | None
    local_origin: np.ndarray | None
    frames: list[int] = field(default_factory=list)
    names: list[str] = field(default_factory=list)
    timestamps: np.ndarray = field(default_factory=lambda: np.zeros(0))
    truth: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    estimate: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    covariance: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 2)))
    prediction: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    ess: np.ndarray = field(default_factory=lambda: np.zeros(0))
    status: list[str] = field(default_factory=list)
    fixes: list[Measurement] = field(default_factory=list)
    vo: list[Measurement | None] = field(default_factory=list)
    vo_raw: list[Measurement | None] = field(default_factory=list)
    choices: list[Choice] = field(default_factory=list)
    faults: list[Fault] = field(default_factory=list)
    stage_ms: list[dict[str, float]] = field(default_factory=list)
    fusion: list[dict[str, Any]] = field(default_factory=list)
    truncated: bool = False
    seqs: list[int] = field(default_factory=list)
    """The ``seq`` of each frame recovered (0, 1, ... unless frames were lost to damage)."""

    def __len__(self) -> int:
        return len(self.frames)

    @property
    def seed(self) -> int:
        return int(self.metadata.get("seed", 0))

    @property
    def fuser_name(self) -> str:
        return str((self.metadata.get("fuser") or {}).get("name", "nextpf"))

    @property
    def fuser_params(self) -> dict[str, Any]:
        return dict((self.metadata.get("fuser") or {}).get("params") or {})

    @property
    def init_sigma_m(self) -> float:
        return float(self.metadata.get("init_sigma_m", 5.0))

    @property
    def gate_chi2(self) -> float | None:
        """The navigator's innovation gate when it flew (None: no gate)."""
        g = (self.metadata.get("navigator") or {}).get("gate_chi2")
        return None if g is None else float(g)

    def steps(self):
        """The run as navigator :class:`Step` objects (no images)."""
        faults: dict[int, list[Fault]] = {}
        for f in self.faults:
            faults.setdefault(f.frame, []).append(f)
        for i in range(len(self)):
            yield Step(
                frame=self.frames[i],
                name=self.names[i],
                timestamp=float(self.timestamps[i]),
                truth=None if not np.isfinite(self.truth[i]).all() else self.truth[i].copy(),
                choice=self.choices[i],
                fix=self.fixes[i],
                vo=self.vo[i],
                prediction=self.prediction[i].copy(),
                estimate=self.estimate[i].copy(),
                covariance=self.covariance[i].copy(),
                ess=float(self.ess[i]),
                fusion_status=self.status[i],
                stage_ms=dict(self.stage_ms[i]),
                faults=faults.get(self.frames[i], []),
                vo_raw=self.vo_raw[i],
            )


def _scan(path: Path, handle) -> tuple[bool, str]:
    """Call ``handle(record)`` on every record that can be read, skipping damaged chunks.

    Returns ``(complete, error)``. Records are not kept: a long run's images stream past.
    """
    from mlauvv.framework.runlog.recover import scan

    res = scan(path, handle)
    error = res.error
    if len(res.damaged) > 1:
        error = f"{error}; {len(res.damaged)} damaged stretches skipped"
    return res.complete, error


def _check_hash(p: Path, meta: dict[str, str]) -> None:
    want = meta.pop(METADATA_HASH_KEY, None)
    if want is not None and want != checks.metadata_hash(meta):
        raise RecordingError(
            f"{p}: the '{T.METADATA_NAME}' run metadata does not match its SHA-256 (damaged or "
            "edited); refusing to replay it",
            path=p,
        )


def read_run(path: str | Path) -> RunData:
    """Read an mlauvv run file (see :class:`RunWriter`).

    A truncated or partly corrupt file yields the frames before the damage with a
    :class:`RecordingWarning` naming the file and the count; a file that is not MCAP, or an
    MCAP without the ``mlauvv`` metadata record, raises :class:`RecordingError`.
    """
    p = Path(path)
    try:
        with open(p, "rb") as fh:
            head = fh.read(len(MCAP_MAGIC))
    except OSError as exc:
        raise RecordingError(f"replay: cannot read {p}: {exc}", path=p) from exc
    if head != MCAP_MAGIC:
        raise RecordingError(f"{p}: not an MCAP file (bad magic bytes)", path=p)
    found: dict[str, dict[str, str]] = {}
    topics: dict[int, str] = {}
    by_topic: dict[str, list[dict]] = {t.topic: [] for t in T.JSON_TOPICS}
    pending: list[Message] = []  # messages read before their channel (its chunk was damaged)

    def handle(rec: Any) -> None:
        if isinstance(rec, Metadata):
            if rec.name == T.METADATA_NAME and rec.metadata.get("format") == T.RUN_FORMAT:
                found.setdefault("run", dict(rec.metadata))
            elif rec.name == START_METADATA:
                found.setdefault("start", dict(rec.metadata))
            elif rec.name == CHANNELS_METADATA:
                for topic, cid in rec.metadata.items():
                    if cid.isdigit() and topic in T.ALL_TOPICS:
                        topics.setdefault(int(cid), topic)
        elif isinstance(rec, Channel):
            topics[rec.id] = rec.topic
        elif isinstance(rec, Message):
            found_topic = topics.get(rec.channel_id)
            if found_topic is None:
                pending.append(rec)
            elif found_topic in by_topic:
                by_topic[found_topic].append(checks.message(p, found_topic, rec.data, rec.log_time))

    complete, error = _scan(p, handle)
    for rec in pending:
        topic = topics.get(rec.channel_id)
        if topic in by_topic:
            by_topic[topic].append(checks.message(p, topic, rec.data, rec.log_time))
    meta, start_md = found.get("run"), found.get("start", {})
    if meta is None and error:
        raise RecordingError(
            f"{p}: truncated or corrupt before its '{T.METADATA_NAME}' run metadata ({error}); "
            "nothing can be recovered",
            path=p,
        )
    if meta is None:
        raise RecordingError(
            f"{p}: an MCAP file but not an mlauvv run (no '{T.METADATA_NAME}' metadata record "
            f"with format {T.RUN_FORMAT!r})",
            path=p,
        )
    _check_hash(p, meta)
    raw_version = meta.pop("version", "0")
    if not raw_version.isdigit() or len(raw_version) > 6:
        raise RecordingError(f"{p}: run metadata 'version' is {raw_version!r}, not a number",
                             path=p)  # fmt: skip
    version = int(raw_version)
    if version > T.RUN_VERSION:
        raise RecordingError(f"{p}: run format version {version} is newer than this mlauvv's "
                             f"({T.RUN_VERSION}); upgrade mlauvv", path=p)  # fmt: skip
    meta.pop("format", None)
    md = {k: checks.metadata_value(p, k, v) for k, v in meta.items()}
    checks.check_metadata(p, md)
    run = _assemble(p, md, start_md, by_topic)
    missing = _missing(run, md)
    if not complete or missing:
        run.truncated = True
        what = (
            "incomplete run" if complete else f"truncated or damaged MCAP ({error or 'no footer'})"
        )
        gap = f"; frames missing or incomplete: {missing}" if missing else ""
        warnings.warn(
            f"{p}: {what}{gap}; recovered {len(run)} complete frames",
            RecordingWarning,
            stacklevel=2,
        )
    return run


def _missing(run: RunData, md: dict) -> str:
    """Sequence numbers absent below the last one recovered (or below the flight's length)."""
    total = (md.get("flight") or {}).get("n_frames")
    seqs = run.seqs
    top = max(seqs[-1] + 1 if seqs else 0, 0)
    gone = sorted(set(range(top)) - set(seqs))
    if not gone:
        return ""
    shown = ", ".join(map(str, gone[:8])) + (", ..." if len(gone) > 8 else "")
    of = f" of {total}" if isinstance(total, int) else ""
    return f"{len(gone)}{of} (seq {shown})"


def _index(p: Path, topic: str, messages: list[dict]) -> dict[int, dict]:
    out: dict[int, dict] = {}
    for m in messages:
        seq = int(m["seq"])
        if seq in out:
            raise RecordingError(f"{p}: {topic} seq {seq} appears twice", path=p)
        out[seq] = m
    return out


def _assemble(p: Path, md: dict, start_md: dict, by_topic: dict[str, list[dict]]) -> RunData:
    fr, fus, fix, vo, dec = (
        _index(p, t.topic, by_topic[t.topic]) for t in (T.FRAME, T.FUSION, T.FIX, T.VO, T.DECISION)
    )
    # A frame is complete when its four required messages survived (a damaged chunk can take
    # some frames out of the middle; the later ones are still used, and the gap is reported).
    seqs = sorted(set(fus) & set(fr) & set(fix) & set(dec))
    start = _start_value(p, start_md, "start")
    origin = _start_value(p, start_md, "local_origin")
    run = RunData(p, md, start, origin)
    run.seqs = seqs
    try:
        _fill(run, seqs, fr, fus, fix, vo, dec, by_topic[T.FAULT.topic])
    except (MlauvvError, ValueError, TypeError, KeyError) as exc:
        # The schemas let through only what these conversions read; this names a case they
        # missed instead of showing a traceback.
        raise RecordingError(f"{p}: a frame's messages do not fit together: {exc}", path=p) from exc
    _check_order(run, seqs)
    return run


def _check_order(run: RunData, seqs: list[int]) -> None:
    """Refuse a log whose frames repeat or go back in time (edited or spliced, not damaged).

    Damage removes frames; it does not make two sequence numbers name one frame, nor time run
    backwards. Re-fusing such a log would silently drop or double measurements.
    """
    seen: dict[int, int] = {}
    for i, (seq, frame) in enumerate(zip(seqs, run.frames, strict=True)):
        if frame in seen:
            raise RecordingError(
                f"{run.path}: /frame seq {seq}: frame {frame} was already logged as seq "
                f"{seen[frame]}",
                path=run.path,
            )
        seen[frame] = seq
        if i and not run.timestamps[i] > run.timestamps[i - 1]:
            raise RecordingError(
                f"{run.path}: /frame seq {seq}: timestamp {run.timestamps[i]:g} s does not come "
                f"after seq {seqs[i - 1]}'s {run.timestamps[i - 1]:g} s",
                path=run.path,
            )


def _start_value(p: Path, start_md: dict, key: str) -> np.ndarray | None:
    if key not in start_md:
        return None
    v = checks.metadata_value(p, f"{START_METADATA}.{key}", start_md[key])
    from mlauvv.framework.core.validate import check_schema

    check_schema(v, checks.START_SCHEMA, where=f"{p}: {START_METADATA} {key!r}",
                 error=RecordingError)  # fmt: skip
    return _unvec(v)


def _fill(run: RunData, seqs, fr, fus, fix, vo, dec, fault_msgs) -> None:
    n = len(seqs)
    run.frames = [int(fr[i]["frame"]) for i in seqs]
    run.names = [str(fr[i].get("name", "")) for i in seqs]
    run.timestamps = np.array([float(fr[i]["timestamp"]) for i in seqs], dtype=float)
    nan2 = [None, None]
    run.truth = np.array([_unvec(fr[i]["truth"] or nan2) for i in seqs]).reshape(n, 2)
    run.estimate = np.array([_unvec(fus[i]["mean"]) for i in seqs]).reshape(n, 2)
    run.covariance = np.array([_unmat(fus[i]["covariance"] or [nan2, nan2]) for i in seqs]).reshape(
        n, 2, 2
    )
    run.prediction = np.array(
        [_unvec(fus[i].get("prediction") or fus[i]["mean"]) for i in seqs]
    ).reshape(n, 2)
    run.ess = np.array([_unnum(fus[i].get("ess")) for i in seqs], dtype=float)
    run.status = [str(fus[i].get("status", "")) for i in seqs]
    run.fusion = [fus[i] for i in seqs]
    run.fixes = [decode_measurement(fix[i]) for i in seqs]
    run.vo = [decode_measurement(vo[i]) if i in vo else None for i in seqs]
    run.vo_raw = [
        decode_measurement(vo[i]["raw"]) if vo.get(i, {}).get("raw") else None for i in seqs
    ]
    run.stage_ms = [dict(fr[i].get("stage_ms") or {}) for i in seqs]
    for i in seqs:
        d = dec[i]
        names = tuple(d.get("feature_order") or d.get("features") or ())
        feats = d.get("features") or {}
        run.choices.append(
            Choice(
                pipeline=str(d["pipeline"]),
                features=np.array([_unnum(feats.get(k)) for k in names]) if names else None,
                feature_names=names,
                probabilities={k: _unnum(v) for k, v in (d.get("probabilities") or {}).items()},
                runtime_ms=_unnum(d.get("runtime_ms")),
            )
        )
    kept = set(seqs)
    run.faults = [
        Fault(int(f["frame"]), str(f["stage"]), str(f.get("plugin", "")), str(f["error"]))
        for f in fault_msgs
        if int(f.get("seq", 0)) in kept
    ]
    if run.start is None and n:
        # The navigator's default start is the first frame's truth.
        run.start = run.truth[0].copy() if np.isfinite(run.truth[0]).all() else None
