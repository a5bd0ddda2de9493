"""Export a performance table (+ features) as an ASlib scenario of the current aslib-spec.

Files (read back by :func:`mlauvv.selectors.aslib_read.read_scenario`, by liac-arff, and by the
field's readers):

* ``description.txt`` (YAML, written by PyYAML so every string is quoted where YAML would
  read it as something else: an id ``yes`` stays the string ``'yes'``): ``scenario_id``,
  ``performance_measures: [error_m, runtime_ms]``, ``maximize: [false, false]``,
  ``performance_type: [solution_quality, solution_quality]``, cutoffs ``'?'``,
  ``metainfo_algorithms`` (each pipeline, deterministic), ``features_deterministic``, one
  feature step ``features`` (the default step) providing every feature;
* ``algorithm_runs.arff``: ``instance_id, repetition, algorithm, error_m, runtime_ms,
  runstatus``; no ``?`` (the spec forbids it there): an invalid fix has ``runstatus = crash``
  and the error charged to it (the criteria's ``invalid_error_m``), so the table reads back
  with the same costs;
* ``feature_values.arff``, ``feature_runstatus.arff`` (all ``ok``), ``feature_costs.arff``
  (feature times are not in a performance table; written as 0, which quality scenarios do not
  charge anyway), ``cv.arff`` (stratified by label, seeded) and ``readme.txt``.

Instances are named by frame name (or ``frame<index>`` where the name is empty or repeats).
"""

from __future__ import annotations

from pathlib import Path

import arff
import numpy as np
import yaml  # type: ignore[import-untyped]

from mlauvv.errors import ConfigError, DataError
from mlauvv.selectors.targets import SelectionData

RUNSTATUS = ["ok", "timeout", "memout", "not_applicable", "crash", "other"]
FEATURE_STATUS = ["ok", "timeout", "memout", "presolved", "crash", "other", "unknown"]
STEP = "features"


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


def _dump(path: Path, relation: str, attributes: list, data: list) -> None:
    text = arff.dumps({"relation": relation, "attributes": attributes, "data": data})
    path.write_text(text + "\n", encoding="utf-8")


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
    feats = [str(f) for f in data.feature_names]
    pipes = [str(p) for p in data.pipelines]
    desc = {
        "scenario_id": str(scenario_id),
        "performance_measures": ["error_m", "runtime_ms"],
        "maximize": [False, False],
        "performance_type": ["solution_quality", "solution_quality"],
        "algorithm_cutoff_time": "?",
        "algorithm_cutoff_memory": "?",
        "features_cutoff_time": "?",
        "features_cutoff_memory": "?",
        "metainfo_algorithms": {p: {"configuration": "", "deterministic": True} for p in pipes},
        "features_deterministic": feats,
        "features_stochastic": None,
        "number_of_feature_steps": 1,
        "default_steps": [STEP],
        "feature_steps": {STEP: {"provides": feats}},
    }
    text = yaml.safe_dump(desc, sort_keys=False, default_flow_style=False, allow_unicode=True)
    (out / "description.txt").write_text(text, encoding="utf-8")
    runtime = np.nan_to_num(np.asarray(data.runtime, dtype=np.float64), nan=0.0)
    runs = [
        [inst, 1, p, float(data.error_filled[i, j]), float(runtime[i, j]),
         "ok" if data.valid[i, j] else "crash"]
        for i, inst in enumerate(ids)
        for j, p in enumerate(pipes)
    ]  # fmt: skip
    _dump(
        out / "algorithm_runs.arff",
        f"ALGORITHM_RUNS_{scenario_id}",
        [("instance_id", "STRING"), ("repetition", "NUMERIC"), ("algorithm", "STRING"),
         ("error_m", "NUMERIC"), ("runtime_ms", "NUMERIC"), ("runstatus", RUNSTATUS)],
        runs,
    )  # fmt: skip
    head = [("instance_id", "STRING"), ("repetition", "NUMERIC")]
    _dump(
        out / "feature_values.arff",
        f"FEATURE_VALUES_{scenario_id}",
        head + [(f, "NUMERIC") for f in feats],
        [[inst, 1, *(float(v) for v in data.X[i])] for i, inst in enumerate(ids)],
    )
    _dump(
        out / "feature_runstatus.arff",
        f"FEATURE_RUNSTATUS_{scenario_id}",
        [*head, (STEP, FEATURE_STATUS)],
        [[inst, 1, "ok"] for inst in ids],
    )
    _dump(
        out / "feature_costs.arff",
        f"FEATURE_COSTS_{scenario_id}",
        [*head, (STEP, "NUMERIC")],
        [[inst, 1, 0.0] for inst in ids],
    )
    fold = _folds(data.labels, min(folds, len(data)), np.random.default_rng(seed))
    _dump(
        out / "cv.arff",
        f"CV_{scenario_id}",
        [*head, ("fold", "NUMERIC")],
        [[inst, 1, int(f)] for inst, f in zip(ids, fold, strict=True)],
    )
    (out / "readme.txt").write_text(
        f"ASlib scenario {scenario_id!r} exported by mlauvv: {len(ids)} frames (instances) x "
        f"{len(pipes)} localisation pipelines (algorithms).\n"
        "error_m: localisation error in metres (an invalid fix: runstatus crash, charged "
        f"{data.criteria.invalid_error_m:g} m); runtime_ms: time per frame.\n"
        "Feature computation times were not recorded: feature_costs.arff holds 0.\n",
        encoding="utf-8",
    )
    return out
