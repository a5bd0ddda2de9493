"""Read any scenario folder of the current aslib-spec into a :class:`Scenario`.

What the field's readers (LLAMA, the ``aslib`` Python package AutoFolio uses) do, done here:

* ``description.txt`` (YAML): the performance column is named by ``performance_measures``;
  ``performance_type`` runtime or solution_quality; ``maximize``; cutoffs may be numbers,
  quoted numbers, ``?``, None or 0 (the last three: not given); values may be lists or scalars;
  ``feature_steps`` map a step to ``provides``/``requires`` (or, in old scenarios, to the list
  of features it provides); the used features are those of ``default_steps`` plus every step
  they transitively require.
* ``algorithm_runs.arff``: repetitions averaged; PAR10 recomputed from ``runstatus``.
* ``feature_values.arff`` (averaged over repetitions), ``feature_runstatus.arff`` (a step that
  says ``presolved`` solves the instance at the cumulative cost up to it), ``feature_costs.arff``
  (``?``: the step was not run, nothing charged), ``cv.arff`` (folds; repetition 1).
* Every instance must be in every file; a missing file, an unknown runstatus or a non-numeric
  value is one :class:`DataError` naming file, line and column.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from mlauvv.errors import DataError
from mlauvv.selectors.aslib_files import (
    ArffTable,
    as_bool,
    as_cutoff,
    as_list,
    key_line,
    number,
    read_arff_table,
    read_description,
)
from mlauvv.selectors.scenario import Scenario

RUNSTATUS = ("ok", "timeout", "memout", "not_applicable", "crash", "other")
FEATURE_STATUS = ("ok", "timeout", "memout", "presolved", "crash", "other", "unknown")


def feature_steps(desc: dict[str, Any], path: Path) -> dict[str, tuple[list[str], list[str]]]:
    """``step -> (provides, requires)`` from the description (both spec generations)."""
    raw = desc.get("feature_steps") or {}
    if not isinstance(raw, dict):
        raise DataError(
            f"{path.name}, line {key_line(path, 'feature_steps')}: feature_steps must be a "
            f"mapping of step -> provides/requires ({path})"
        )
    out = {}
    for step, v in raw.items():
        if isinstance(v, dict):
            out[str(step)] = (
                [str(f) for f in as_list(v.get("provides"))],
                [str(r) for r in as_list(v.get("requires"))],
            )
        else:  # aslib-spec 1.x: step -> [features]
            out[str(step)] = ([str(f) for f in as_list(v)], [])
    return out


def step_closure(steps: list[str], graph: dict[str, tuple[list[str], list[str]]], path: Path):
    """``steps`` plus everything they transitively require, requirements first."""
    order: list[str] = []

    def visit(s: str, chain: tuple[str, ...]) -> None:
        if s in order:
            return
        if s not in graph:
            raise DataError(
                f"{path.name}, line {key_line(path, 'feature_steps')}: step {s!r} (needed by "
                f"{' -> '.join(chain) or 'default_steps'}) is not among feature_steps ({path})"
            )
        if s in chain:
            raise DataError(f"{path.name}: feature steps require each other in a cycle: {chain}")
        for r in graph[s][1]:
            visit(r, (*chain, s))
        order.append(s)

    for s in steps:
        visit(s, ())
    return order


def _instance_rows(t: ArffTable, ids: dict[str, int] | None, need_all: bool = True):
    """Row -> instance index; refuses an instance not in ``ids`` naming its line."""
    ci, cr = t.column("instance_id"), t.find("repetition")
    out = []
    for r, row in enumerate(t.rows):
        inst = str(row[ci])
        if ids is not None and inst not in ids:
            raise DataError(
                f"{t.where(r, ci)}: instance {inst!r} is not in algorithm_runs.arff ({t.path})",
                path=t.path,
            )
        rep = 1.0 if cr is None else number(t, r, cr)
        out.append((inst, rep))
    if need_all and ids is not None:
        missing = sorted(set(ids) - {i for i, _ in out})
        if missing:
            raise DataError(
                f"{t.path.name}: {len(missing)} instance(s) of algorithm_runs.arff are missing, "
                f"e.g. {missing[0]!r} ({t.path})",
                path=t.path,
            )
    return out


def _runs(t: ArffTable, measure: str):
    ci, ca = t.column("instance_id"), t.column("algorithm")
    cp, cs = t.column(measure), t.find("runstatus")
    insts = list(dict.fromkeys(str(r[ci]) for r in t.rows))
    algos = sorted({str(r[ca]) for r in t.rows})
    ids, aj = {s: i for i, s in enumerate(insts)}, {a: j for j, a in enumerate(algos)}
    n, k = len(insts), len(algos)
    total, count, ok = np.zeros((n, k)), np.zeros((n, k)), np.ones((n, k), dtype=bool)
    finite = np.zeros((n, k))
    for r, row in enumerate(t.rows):
        i, j = ids[str(row[ci])], aj[str(row[ca])]
        status = "ok" if cs is None else row[cs]
        if status not in RUNSTATUS:
            raise DataError(
                f"{t.where(r, cs)}: {status!r} is not a runstatus {list(RUNSTATUS)} ({t.path})",
                path=t.path,
            )  # cs is not None here: "ok" is a runstatus
        v = number(t, r, cp)
        ok[i, j] &= status == "ok" and np.isfinite(v)
        total[i, j] += v if np.isfinite(v) else 0.0
        finite[i, j] += np.isfinite(v)
        count[i, j] += 1
    if (count == 0).any():
        i, j = np.argwhere(count == 0)[0]
        raise DataError(
            f"{t.path.name}: no run of algorithm {algos[j]!r} on instance {insts[i]!r} ({t.path})",
            path=t.path,
        )
    with np.errstate(invalid="ignore"):
        perf = np.where(finite > 0, total / np.maximum(finite, 1), np.nan)
    return insts, ids, algos, perf, ok


def _per_instance(t: ArffTable, ids: dict[str, int], cols: list[int]) -> np.ndarray:
    """Numeric columns ``cols`` averaged over repetitions, ``(n, len(cols))``; NaN if missing."""
    keys = _instance_rows(t, ids)
    total, count = np.zeros((len(ids), len(cols))), np.zeros((len(ids), len(cols)))
    for r, (inst, _rep) in enumerate(keys):
        vals = np.array([number(t, r, c) for c in cols])
        fin = np.isfinite(vals)
        total[ids[inst], fin] += vals[fin]
        count[ids[inst], fin] += 1
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / count, np.nan)


def read_scenario(folder: str | Path) -> Scenario:
    """The scenario in ``folder`` (see the module docstring for what is read and how)."""
    root = Path(folder)
    if not root.is_dir():
        raise DataError(f"ASlib scenario {root}: no such folder", path=root)
    dpath = root / "description.txt"
    desc = read_description(dpath)
    ptype = str((as_list(desc.get("performance_type")) or ["runtime"])[0])
    if ptype not in ("runtime", "solution_quality"):
        raise DataError(
            f"{dpath.name}, line {key_line(dpath, 'performance_type')}: performance_type "
            f"{ptype!r} is not runtime or solution_quality ({dpath})",
            path=dpath,
        )
    measures = [str(m) for m in as_list(desc.get("performance_measures"))] or ["runtime"]
    maximize = as_bool(desc.get("maximize", False), dpath, "maximize")
    cutoff = as_cutoff(desc.get("algorithm_cutoff_time"), dpath, "algorithm_cutoff_time")
    notes = []
    runs = read_arff_table(root / "algorithm_runs.arff")
    insts, ids, algos, perf, ok = _runs(runs, measures[0])
    if ptype == "runtime" and cutoff is None:
        cutoff = float(np.nanmax(np.where(ok, perf, np.nan)))
        notes.append(f"no algorithm_cutoff_time: the largest ok runtime {cutoff:g} is the cutoff")
    graph = feature_steps(desc, dpath)
    fv = read_arff_table(root / "feature_values.arff")
    all_feats = [n for n in fv.names if n.lower() not in ("instance_id", "repetition")]
    default = [str(s) for s in as_list(desc.get("default_steps"))] or list(graph)
    used = step_closure(default, graph, dpath) if graph else []
    if graph:
        provided = {f for s in used for f in graph[s][0]}
        feats = [f for f in all_feats if f in provided]
    else:
        feats = all_feats
    X = _per_instance(fv, ids, [fv.column(f) for f in feats])
    fcost = np.zeros(len(insts))
    pre = np.full(len(insts), np.nan)
    cpath = root / "feature_costs.arff"
    costs = None
    if cpath.is_file() and ptype == "runtime":
        ct = read_arff_table(cpath)
        steps_here = [s for s in used if ct.find(s) is not None]
        costs = _per_instance(ct, ids, [ct.column(s) for s in steps_here])
        # '?' in feature_costs: the step was not run for that instance, so nothing was paid.
        costs = np.nan_to_num(costs, nan=0.0)
        fcost = costs.sum(axis=1)
        step_cost = dict(zip(steps_here, costs.T, strict=True))
    spath = root / "feature_runstatus.arff"
    if spath.is_file() and ptype == "runtime":
        st = read_arff_table(spath)
        keys = _instance_rows(st, ids)
        for s in used:
            cs = st.find(s)
            if cs is None:
                continue
            need = step_closure([s], graph, dpath)
            reach = sum(step_cost.get(q, 0.0) for q in need) if costs is not None else 0.0
            for r, (inst, _rep) in enumerate(keys):
                v = st.rows[r][cs]
                if v is not None and v not in FEATURE_STATUS:
                    raise DataError(f"{st.where(r, cs)}: {v!r} is not a feature runstatus")
                if v == "presolved":
                    i = ids[inst]
                    c = reach[i] if isinstance(reach, np.ndarray) else reach
                    pre[i] = c if np.isnan(pre[i]) else min(pre[i], c)
    folds = _folds(root / "cv.arff", ids, notes)
    return Scenario(
        scenario_id=str(desc.get("scenario_id", root.name)), instances=insts, algorithms=algos,
        performance=perf, ok=ok, X=X, feature_names=feats, folds=folds, performance_type=ptype,
        measure=measures[0], maximize=maximize, cutoff=cutoff if ptype == "runtime" else None,
        feature_cost=fcost, presolved_cost=pre, used_steps=used, notes=notes,
    )  # fmt: skip


def _folds(path: Path, ids: dict[str, int], notes: list[str]) -> np.ndarray:
    if not path.is_file():
        # Not every scenario ships cv.arff; 10 seeded folds then, said in the notes.
        notes.append("no cv.arff: 10 folds drawn with seed 0")
        rng = np.random.default_rng(0)
        return (rng.permutation(len(ids)) % 10 + 1).astype(np.int64)
    t = read_arff_table(path)
    cf = t.column("fold")
    folds = np.zeros(len(ids), dtype=np.int64)
    for r, (inst, rep) in enumerate(_instance_rows(t, ids)):
        if rep != 1:
            continue  # repeated CV: repetition 1 only
        f = number(t, r, cf, allow_missing=False)
        if f != int(f) or f < 1:
            raise DataError(f"{t.where(r, cf)}: fold {f!r} is not a positive integer ({path})")
        folds[ids[inst]] = int(f)
    if (folds == 0).any():
        missing = next(s for s, i in ids.items() if folds[i] == 0)
        raise DataError(f"{path.name}: instance {missing!r} has no fold of repetition 1 ({path})")
    return folds
