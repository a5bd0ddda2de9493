"""Reading mlauvv MCAP runs back (:func:`read_run`) (re-fusing them is :mod:`mlauvv.framework.navigation.replay`).

The file is read record by record with ``mcap``'s stream reader, validating chunk CRCs, so a
run killed midway, or damaged, yields every frame before the damage (with a
:class:`RecordingWarning`), while a file that is not MCAP, or an MCAP that is not an mlauvv
run, raises :class:`~mlauvv.errors.RecordingError` naming the file.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.records import Channel, Footer, Message, Metadata
from mcap.stream_reader import StreamReader

from mlauvv.errors import RecordingError
from mlauvv.framework.core.steps import Choice, Fault, Step
from mlauvv.framework.core.types import Measurement
from mlauvv.framework.runlog import topics as T
from mlauvv.framework.runlog.codec import _unmat, _unnum, _unvec, decode_measurement

MCAP_MAGIC = b"\x89MCAP0\r\n"
START_METADATA = "mlauvv.start"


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
    """Call ``handle(record)`` on every record before the end or the first fault.

    Returns ``(complete, error)``. Records are not kept: a long run's images stream past.
    """
    error, complete = "", False
    with open(path, "rb") as fh:
        try:
            for rec in StreamReader(fh, validate_crcs=True).records:
                handle(rec)
                if isinstance(rec, Footer):
                    complete = True
        # A killed run ends anywhere: inside a record, a chunk (CRC/zstd fails) or the footer.
        # Whatever the reader raised, everything before it is good.
        except Exception as exc:
            error = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    return complete and not error, error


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

    def handle(rec: Any) -> None:
        if isinstance(rec, Metadata):
            if rec.name == T.METADATA_NAME and rec.metadata.get("format") == T.RUN_FORMAT:
                found["run"] = dict(rec.metadata)
            elif rec.name == START_METADATA:
                found["start"] = dict(rec.metadata)
        elif isinstance(rec, Channel):
            topics[rec.id] = rec.topic
        elif isinstance(rec, Message):
            topic = topics.get(rec.channel_id)
            if topic in by_topic:
                by_topic[topic].append(json.loads(rec.data))

    complete, error = _scan(p, handle)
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
    version = int(meta.pop("version", "0"))
    if version > T.RUN_VERSION:
        raise RecordingError(f"{p}: run format version {version} is newer than this mlauvv's "
                             f"({T.RUN_VERSION}); upgrade mlauvv", path=p)  # fmt: skip
    meta.pop("format", None)
    try:
        md = {k: json.loads(v) for k, v in meta.items()}
    except json.JSONDecodeError as exc:
        raise RecordingError(f"{p}: run metadata is not valid JSON: {exc}", path=p) from exc
    run = _assemble(p, md, start_md, by_topic)
    if not complete:
        run.truncated = True
        warnings.warn(
            f"{p}: truncated or damaged MCAP ({error or 'no footer'}); recovered "
            f"{len(run)} complete frames",
            RecordingWarning,
            stacklevel=2,
        )
    return run


def _assemble(p: Path, md: dict, start_md: dict, by_topic: dict[str, list[dict]]) -> RunData:
    def index(topic: str) -> dict[int, dict]:
        return {int(m["seq"]): m for m in by_topic[topic]}

    fr, fus, fix, vo, dec = (index(t.topic) for t in (T.FRAME, T.FUSION, T.FIX, T.VO, T.DECISION))
    n = 0
    while n in fus and n in fr and n in fix and n in dec:
        n += 1
    start = _unvec(json.loads(start_md["start"])) if "start" in start_md else None
    origin = start_md.get("local_origin")
    run = RunData(p, md, start, None if origin is None else _unvec(json.loads(origin)))
    run.frames = [int(fr[i]["frame"]) for i in range(n)]
    run.names = [str(fr[i].get("name", "")) for i in range(n)]
    run.timestamps = np.array([float(fr[i]["timestamp"]) for i in range(n)], dtype=float)
    nan2 = [None, None]
    run.truth = np.array([_unvec(fr[i]["truth"] or nan2) for i in range(n)]).reshape(n, 2)
    run.estimate = np.array([_unvec(fus[i]["mean"]) for i in range(n)]).reshape(n, 2)
    run.covariance = np.array([_unmat(fus[i]["covariance"]) for i in range(n)]).reshape(n, 2, 2)
    run.prediction = np.array(
        [_unvec(fus[i].get("prediction") or fus[i]["mean"]) for i in range(n)]
    ).reshape(n, 2)
    run.ess = np.array([_unnum(fus[i].get("ess")) for i in range(n)], dtype=float)
    run.status = [str(fus[i].get("status", "")) for i in range(n)]
    run.fusion = [fus[i] for i in range(n)]
    run.fixes = [decode_measurement(fix[i]) for i in range(n)]
    run.vo = [decode_measurement(vo[i]) if i in vo else None for i in range(n)]
    run.vo_raw = [
        decode_measurement(vo[i]["raw"]) if vo.get(i, {}).get("raw") else None for i in range(n)
    ]
    run.stage_ms = [dict(fr[i].get("stage_ms") or {}) for i in range(n)]
    for i in range(n):
        d = dec[i]
        names = tuple(d.get("feature_order") or d.get("features") or ())
        feats = d.get("features") or {}
        run.choices.append(
            Choice(
                pipeline=str(d["pipeline"]),
                features=np.array([_unnum(feats[k]) for k in names]) if names else None,
                feature_names=names,
                probabilities={k: _unnum(v) for k, v in (d.get("probabilities") or {}).items()},
                runtime_ms=_unnum(d.get("runtime_ms")),
            )
        )
    run.faults = [
        Fault(int(f["frame"]), str(f["stage"]), str(f.get("plugin", "")), str(f["error"]))
        for f in by_topic[T.FAULT.topic]
        if int(f.get("seq", 0)) < n
    ]
    if run.start is None and n:
        # The navigator's default start is the first frame's truth.
        run.start = run.truth[0].copy() if np.isfinite(run.truth[0]).all() else None
    return run
