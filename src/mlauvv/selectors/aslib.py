"""Export a performance table (+ features) as an ASlib scenario, and read one back.

ASlib (Bischl et al., the algorithm-selection library) scenario folder:

* ``description.txt`` (YAML): ``scenario_id``, ``performance_measures: [error_m]``,
  ``maximize: [false]``, ``performance_type: [solution_quality]``, cutoffs ``'?'``, the
  algorithms (pipelines) and features, one feature step;
* ``algorithm_runs.arff``: ``instance_id, repetition, algorithm, error_m, runstatus`` -- an
  invalid fix has ``error_m = ?`` (missing) and ``runstatus = crash``;
* ``feature_values.arff``: ``instance_id, repetition, <features>``;
* ``feature_runstatus.arff``: ``instance_id, repetition, <step>`` (all ``ok``);
* ``cv.arff``: ``instance_id, repetition, fold`` (stratified by label, seeded).

Instances are named by frame name (or ``frame<index>`` where the name is empty or repeats).
The reader handles the subset of YAML and ARFF that the writer produces.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mlauvv.errors import ConfigError, DataError
from mlauvv.selectors.targets import SelectionData

RUNSTATUS = ("ok", "timeout", "memout", "not_applicable", "crash", "other")
_SAFE = re.compile(r"^[A-Za-z0-9_.+\-]+$")


def _q(s: str) -> str:
    """ARFF string: quoted unless plainly safe."""
    if _SAFE.match(s):
        return s
    return "'" + s.replace("\\", "\\\\").replace("'", "\\'") + "'"


def _yaml_str(s: str) -> str:
    return s if _SAFE.match(s) else "'" + s.replace("'", "''") + "'"


def instance_ids(data: SelectionData) -> list[str]:
    names = [str(n) for n in data.frame_names]
    counts: dict[str, int] = {}
    for n in names:
        counts[n] = counts.get(n, 0) + 1
    return [
        n if n and counts[n] == 1 else f"frame{int(f)}"
        for n, f in zip(names, data.frames, strict=True)
    ]


def _folds(labels: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    folds = np.empty(labels.size, dtype=np.int64)
    offset = 0
    for lab in sorted(set(labels.tolist())):
        idx = rng.permutation(np.flatnonzero(labels == lab))
        folds[idx] = (np.arange(idx.size) + offset) % k + 1
        offset += idx.size  # continue round-robin so small classes do not all land in fold 1
    return folds


def export_aslib(
    data: SelectionData,
    out_dir: str | Path,
    *,
    scenario_id: str = "mlauvv",
    folds: int = 10,
    seed: int = 0,
) -> Path:
    """Write the ASlib scenario of ``data`` (features must be attached) into ``out_dir``."""
    if data.X is None:
        raise DataError("ASlib export needs features (a feature table) for the frames")
    if len(data) == 0:
        raise DataError("ASlib export: no frames")
    if folds < 2:
        raise ConfigError(f"ASlib export: folds must be >= 2, got {folds}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ids = instance_ids(data)
    feats = list(data.feature_names)
    step = "features"
    lines = [
        f"scenario_id: {_yaml_str(scenario_id)}",
        "performance_measures:",
        "- error_m",
        "maximize:",
        "- false",
        "performance_type:",
        "- solution_quality",
        "algorithm_cutoff_time: '?'",
        "algorithm_cutoff_memory: '?'",
        "features_cutoff_time: '?'",
        "features_cutoff_memory: '?'",
        "algorithms_deterministic:",
        *[f"- {_yaml_str(p)}" for p in data.pipelines],
        "algorithms_stochastic: ''",
        "features_deterministic:",
        *[f"- {_yaml_str(f)}" for f in feats],
        "features_stochastic: ''",
        "number_of_feature_steps: 1",
        "default_steps:",
        f"- {step}",
        "feature_steps:",
        f"  {step}:",
        "    provides:",
        *[f"    - {_yaml_str(f)}" for f in feats],
    ]
    (out / "description.txt").write_text("\n".join(lines) + "\n", encoding="utf-8")

    rows = []
    for i, inst in enumerate(ids):
        for j, p in enumerate(data.pipelines):
            ok = bool(data.valid[i, j])
            val = repr(float(data.error[i, j])) if ok else "?"
            rows.append(f"{_q(inst)},1,{_q(p)},{val},{'ok' if ok else 'crash'}")
    _write_arff(
        out / "algorithm_runs.arff",
        f"ALGORITHM_RUNS_{scenario_id}",
        [("instance_id", "STRING"), ("repetition", "NUMERIC"), ("algorithm", "STRING"),
         ("error_m", "NUMERIC"), ("runstatus", "{" + ",".join(RUNSTATUS) + "}")],
        rows,
    )  # fmt: skip
    _write_arff(
        out / "feature_values.arff",
        f"FEATURE_VALUES_{scenario_id}",
        [("instance_id", "STRING"), ("repetition", "NUMERIC")] + [(f, "NUMERIC") for f in feats],
        [
            ",".join([_q(inst), "1", *(repr(float(v)) for v in data.X[i])])
            for i, inst in enumerate(ids)
        ],
    )
    _write_arff(
        out / "feature_runstatus.arff",
        f"FEATURE_RUNSTATUS_{scenario_id}",
        [
            ("instance_id", "STRING"),
            ("repetition", "NUMERIC"),
            (step, "{" + ",".join(RUNSTATUS) + "}"),
        ],
        [f"{_q(inst)},1,ok" for inst in ids],
    )
    fold = _folds(data.labels, min(folds, len(data)), np.random.default_rng(seed))
    _write_arff(
        out / "cv.arff",
        f"CV_{scenario_id}",
        [("instance_id", "STRING"), ("repetition", "NUMERIC"), ("fold", "NUMERIC")],
        [f"{_q(inst)},1,{int(f)}" for inst, f in zip(ids, fold, strict=True)],
    )
    return out


def _write_arff(
    path: Path, relation: str, attrs: Sequence[tuple[str, str]], rows: Sequence[str]
) -> None:
    head = [f"@RELATION {_q(relation)}", ""] + [f"@ATTRIBUTE {_q(n)} {t}" for n, t in attrs]
    path.write_text("\n".join([*head, "", "@DATA", *rows]) + "\n", encoding="utf-8")


# -- reading -----------------------------------------------------------------------------------
@dataclass
class Arff:
    relation: str
    attributes: list[tuple[str, str]]
    rows: list[list[str | None]]
    """Raw values (unquoted strings; None for ``?``)."""


def _split_arff_line(line: str, where: str) -> list[str | None]:
    out: list[str | None] = []
    i, n = 0, len(line)
    while i <= n:
        while i < n and line[i] == " ":
            i += 1
        if i < n and line[i] in "'\"":
            quote, j, buf = line[i], i + 1, []
            while j < n and line[j] != quote:
                if line[j] == "\\" and j + 1 < n:
                    j += 1
                buf.append(line[j])
                j += 1
            if j >= n:
                raise DataError(f"{where}: unterminated quote")
            out.append("".join(buf))
            j += 1
            while j < n and line[j] == " ":
                j += 1
            if j < n and line[j] != ",":
                raise DataError(f"{where}: text after a quoted value")
            i = j + 1
        else:
            j = line.find(",", i)
            j = n if j < 0 else j
            tok = line[i:j].strip()
            out.append(None if tok == "?" else tok)
            i = j + 1
        if i > n:
            break
    return out


def read_arff(path: str | Path) -> Arff:
    path = Path(path)
    if not path.is_file():
        raise DataError(f"ARFF file {path}: no such file", path=path)
    relation, attrs, rows, in_data = "", [], [], False
    for k, raw in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("%"):
            continue
        where = f"{path}, line {k}"
        if in_data:
            vals = _split_arff_line(line, where)
            if len(vals) != len(attrs):
                raise DataError(f"{where}: {len(vals)} values for {len(attrs)} attributes")
            rows.append(vals)
            continue
        low = line.lower()
        if low.startswith("@relation"):
            relation = (_split_arff_line(line[9:].strip(), where) or [""])[0] or ""
        elif low.startswith("@attribute"):
            rest = line[10:].strip()
            if rest[:1] in "'\"":
                name = _split_arff_line(rest[: rest.index(rest[0], 1) + 1], where)[0]
                typ = rest[rest.index(rest[0], 1) + 1 :].strip()
            else:
                name, _, typ = rest.partition(" ")
            attrs.append((str(name), typ.strip()))
        elif low.startswith("@data"):
            in_data = True
        else:
            raise DataError(f"{where}: unexpected header line {line!r}")
    if not in_data:
        raise DataError(f"ARFF file {path}: no @DATA section", path=path)
    return Arff(relation, attrs, rows)


def read_description(path: str | Path) -> dict[str, object]:
    """The YAML subset written by :func:`export_aslib`: scalars, lists, one nested mapping."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"ASlib description {path}: no such file", path=path)
    out: dict[str, object] = {}
    stack: list[tuple[int, dict | list]] = []
    for k, raw in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        if not raw.strip():
            continue
        indent = len(raw) - len(raw.lstrip(" "))
        line = raw.strip()
        is_item = line.startswith("- ")
        while stack and (indent < stack[-1][0] or (isinstance(stack[-1][1], list) and not is_item)):
            stack.pop()
        parent = stack[-1][1] if stack else out
        if is_item:
            if not isinstance(parent, list):
                raise DataError(f"{path}, line {k}: list item outside a list")
            parent.append(_yaml_scalar(line[2:]))
            continue
        key, _, value = line.partition(":")
        key = key.strip()
        if isinstance(parent, list):
            raise DataError(f"{path}, line {k}: mapping inside a list")
        if value.strip():
            parent[key] = _yaml_scalar(value.strip())
            continue
        # An empty value opens a list (next line "- ...") or a mapping (deeper indent).
        nxt_is_list = _next_nonblank(path, k).lstrip().startswith("- ")
        child: dict | list = [] if nxt_is_list else {}
        parent[key] = child
        stack.append((indent if nxt_is_list else indent + 1, child))
    return out


def _next_nonblank(path: Path, k: int) -> str:
    for line in path.read_text(encoding="utf-8").splitlines()[k:]:
        if line.strip():
            return line
    return ""


def _yaml_scalar(t: str) -> object:
    t = t.strip()
    if len(t) >= 2 and t[0] == t[-1] == "'":
        return t[1:-1].replace("''", "'")
    if t in ("true", "false"):
        return t == "true"
    try:
        return int(t)
    except ValueError:
        pass
    try:
        return float(t)
    except ValueError:
        return t
