"""Selector model files: one versioned JSON document, no pickle, validated on load.

Layout (``format: "mlauvv-selector"``, ``version: 1``)::

    {"format": "mlauvv-selector", "version": 1,
     "selector": "mlp",                       # registry name in space 'selectors'
     "params": {...},                         # the estimator's get_params(), JSON scalars only
     "pipelines": ["average+mlp+ncc", ...],   # the candidates it chooses among
     "features": {"spec": "stats8", "names": [...]},
     "target": "class", "class_map": {"building": "..."} | null,
     "criteria": {"error": 1.0, "time_ms": 0.0, "invalid_error_m": 42.0},
     "schedule": [{"algorithm": "QuBE", "budget": 9.1}, ...] | null,  # optional, see below
     "backup": 278.0 | null,                  # optional: the runner-up's slot, seconds
     "state": {...}}                          # learned arrays as nested lists (see each selector)

A model trained on an ASlib scenario has ``features.spec`` ``"aslib:<scenario_id>"``: its
features are the scenario's feature_values columns (not computed by a plugin) and its
``pipelines`` the scenario's algorithm names (not localisation pipelines); ``criteria`` holds
the ``cutoff``. ``schedule`` is the pre-solving schedule run before the selector
(:mod:`presolve`): slots of an algorithm among ``pipelines`` and a budget in seconds, together
below the cutoff; absent or null: none. ``backup`` is the seconds the selector's runner-up runs
after the features, before its first choice (absent or null: none); schedule and backup
together stay below the cutoff.

Loading reads JSON only (``json.loads`` never runs code), maps ``selector`` through the
registry (never an import path), rebuilds the selector from plain numbers with shape checks,
and checks that every pipeline name is registered. Anything else is a :class:`ModelFileError`
naming the file.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mlauvv.errors import MlauvvError, ModelFileError, PluginError
from mlauvv.framework.core.registry import Registries, registries
from mlauvv.framework.core.safeio import atomic_path
from mlauvv.framework.core.validate import check_file_size, json_depth, limit
from mlauvv.framework.evaluation.pipeline import PipelineSpec
from mlauvv.selectors.presolve import Schedule, backup_from_json

FORMAT = "mlauvv-selector"
VERSION = 1
MAX_BYTES = 64 * 1024 * 1024
ASLIB_SPEC = "aslib:"
_SCALAR = (str, int, float, bool, type(None))


@dataclass
class SelectorModel:
    """A fitted selector plus what it needs to run: candidates, features, target, criteria."""

    selector_name: str
    selector: Any
    pipelines: list[str]
    feature_spec: str
    feature_names: list[str]
    target: str = "class"
    class_map: dict[str, str] | None = None
    criteria: dict[str, Any] = field(default_factory=dict)
    schedule: Schedule = field(default_factory=Schedule)
    """Pre-solving schedule run before the selector (empty: none)."""

    @property
    def aslib(self) -> bool:
        """Trained on an ASlib scenario: features from its files, algorithms not pipelines."""
        return self.feature_spec.startswith(ASLIB_SPEC)

    def predict(self, X: np.ndarray) -> np.ndarray:
        """``(n, d)`` features -> ``(n,)`` pipeline names."""
        return np.asarray(self.selector.predict(X))

    def extractor(self, *, regs: Registries | None = None):
        """The :class:`~mlauvv.plugins.features.FeatureSet` of ``feature_spec`` (built once)."""
        if self.aslib:
            raise ModelFileError(
                f"model of {self.feature_spec!r}: its features are the scenario's feature "
                "values, not computed from images"
            )
        if not hasattr(self, "_extractor"):
            from mlauvv.framework.core.features import make_features

            self._extractor = make_features(self.feature_spec, regs=regs)
        return self._extractor

    def choose(self, image: np.ndarray, *, regs: Registries | None = None) -> str:
        """The pipeline for one frame: features of ``image`` (uint8 gray/BGR) -> selector."""
        x = self.extractor(regs=regs).extract(image)
        return str(self.predict(x[None, :])[0])


def _check_scalar_params(params: dict[str, Any], who: str) -> dict[str, Any]:
    out = {}
    for k, v in params.items():
        if isinstance(v, np.generic):
            v = v.item()
        if isinstance(v, tuple):
            v = list(v)
        if not isinstance(v, _SCALAR) and not (
            isinstance(v, list) and all(isinstance(x, _SCALAR) for x in v)
        ):
            raise ModelFileError(f"{who}: parameter {k}={v!r} cannot be saved (not a JSON scalar)")
        if isinstance(v, float) and not math.isfinite(v):
            raise ModelFileError(f"{who}: parameter {k}={v!r} is not finite")
        out[k] = v
    return out


def model_document(model: SelectorModel) -> dict[str, Any]:
    """The JSON-able document of ``model`` (see module docstring)."""
    sel = model.selector
    params = {k: v for k, v in sel.get_params(deep=False).items()}
    if isinstance(params.get("random_state"), np.random.Generator):
        params["random_state"] = None  # the seed it drew is part of the learned state, not config
    return {
        "format": FORMAT,
        "version": VERSION,
        "selector": model.selector_name,
        "params": _check_scalar_params(params, f"selector {model.selector_name!r}"),
        "pipelines": list(model.pipelines),
        "features": {"spec": model.feature_spec, "names": list(model.feature_names)},
        "target": model.target,
        "class_map": dict(model.class_map) if model.class_map is not None else None,
        "criteria": dict(model.criteria),
        "schedule": model.schedule.to_json() if model.schedule.slots else None,
        "backup": model.schedule.backup if model.schedule.backup > 0 else None,
        "state": sel._get_state(),
    }


def save_model(model: SelectorModel, path: str | Path) -> Path:
    """Write ``model`` to ``path`` as JSON (atomically: a temp file renamed into place)."""
    path = Path(path)
    if path.is_dir():
        raise ModelFileError(f"model file {path} is a folder; give a file name", path=path)
    doc = model_document(model)
    text = json.dumps(doc, indent=1, allow_nan=False)
    # A temporary file beside ``path``, fsynced and renamed; removed if anything fails.
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return path


def _reject_constant(name: str) -> float:
    raise ValueError(f"non-finite number {name}")


def load_model(
    path: str | Path, *, regs: Registries | None = None, check_pipelines: bool = True
) -> SelectorModel:
    """Read a model file written by :func:`save_model`; :class:`ModelFileError` if it is not one.

    ``check_pipelines`` refuses a model whose pipeline names are not all registered (it would
    choose pipelines this installation cannot run).
    """
    path = Path(path)
    where = f"model file {path}"
    check_file_size(path, where, max_bytes=MAX_BYTES, error=ModelFileError)
    raw = path.read_bytes()
    depth = json_depth(raw)
    if depth > limit("MLAUVV_MAX_DEPTH"):  # before parsing: json would recurse that deep
        raise ModelFileError(
            f"{where}: JSON nested {depth} deep, more than the limit of "
            f"{limit('MLAUVV_MAX_DEPTH')}",
            path=path,
        )
    try:
        doc = json.loads(raw.decode("utf-8"), parse_constant=_reject_constant)
    except (UnicodeDecodeError, ValueError) as exc:
        if str(exc).startswith("non-finite number"):
            raise ModelFileError(
                f"{where}: {exc} (a saved model holds finite numbers only)", path=path
            ) from exc
        hint = (
            " (truncated?)"
            if raw[:1] == b"{"
            else " (not a JSON mlauvv model; pickles are never loaded)"
        )
        raise ModelFileError(f"{where}: not valid JSON{hint}: {exc}", path=path) from exc
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise ModelFileError(
            f"{where}: not an mlauvv selector model (format != {FORMAT!r})", path=path
        )
    if doc.get("version") != VERSION:
        raise ModelFileError(
            f"{where}: unsupported version {doc.get('version')!r} (this mlauvv reads {VERSION})",
            path=path,
        )
    regs = regs or registries()
    try:
        return _build(doc, regs, check_pipelines)
    except ModelFileError as exc:
        raise ModelFileError(f"{where}: {exc}", path=path) from exc
    except PluginError as exc:
        raise ModelFileError(f"{where}: {exc}", path=path) from exc
    except (MlauvvError, TypeError, ValueError, KeyError, AttributeError) as exc:
        raise ModelFileError(f"{where}: inconsistent content: {exc}", path=path) from exc


def _str_list(v: Any, what: str) -> list[str]:
    if not isinstance(v, list) or not v or not all(isinstance(x, str) and x for x in v):
        raise ModelFileError(f"{what} must be a non-empty list of names")
    return v


def _build(doc: dict[str, Any], regs: Registries, check_pipelines: bool) -> SelectorModel:
    name = doc.get("selector")
    if not isinstance(name, str):
        raise ModelFileError("'selector' must be a registry name")
    factory = regs.selectors[name].factory
    if not callable(getattr(factory, "_from_state", None)):
        raise ModelFileError(f"selector {name!r} cannot be loaded from a file")
    params = doc.get("params")
    state = doc.get("state")
    if not isinstance(params, dict) or not isinstance(state, dict):
        raise ModelFileError("'params' and 'state' must be objects")
    _check_scalar_params(params, f"selector {name!r}")
    pipelines = _str_list(doc.get("pipelines"), "'pipelines'")
    feats = doc.get("features")
    if not isinstance(feats, dict) or not isinstance(feats.get("spec"), str):
        raise ModelFileError("'features' must hold 'spec' and 'names'")
    aslib = feats["spec"].startswith(ASLIB_SPEC)
    for p in [] if aslib else pipelines:
        spec = PipelineSpec.parse(p)
        if check_pipelines:
            try:
                spec.validate(regs)
            except PluginError as exc:
                raise ModelFileError(
                    f"chooses pipeline {p!r}, which this installation cannot run: {exc}"
                ) from exc
    names = _str_list(feats.get("names"), "'features.names'")
    target = doc.get("target")
    if target not in ("class", "frame"):
        raise ModelFileError(f"'target' must be 'class' or 'frame', got {target!r}")
    cm = doc.get("class_map")
    if cm is not None and not (
        isinstance(cm, dict) and all(isinstance(v, str) and v in pipelines for v in cm.values())
    ):
        raise ModelFileError("'class_map' must map classes to the model's pipelines")
    crit = doc.get("criteria", {})
    if not isinstance(crit, dict):
        raise ModelFileError("'criteria' must be an object")
    schedule = Schedule.from_json(doc.get("schedule"), algorithms=pipelines)
    schedule = Schedule(schedule.slots, backup=backup_from_json(doc.get("backup")))
    cutoff = crit.get("cutoff")
    spent = schedule.total + schedule.backup
    if schedule and not (isinstance(cutoff, int | float) and spent < cutoff):
        raise ModelFileError(
            f"'schedule' and 'backup' take {spent:g} s, which needs a 'criteria.cutoff' above "
            f"it (got {cutoff!r})"
        )
    from mlauvv.framework.core.features import make_features

    spec_names = names if aslib else make_features(feats["spec"], regs=regs).feature_names
    if list(spec_names) != list(names):
        raise ModelFileError(
            f"features {feats['spec']!r} give {spec_names} here, but the model was trained on "
            f"{names}"
        )
    selector = factory._from_state(params, state)
    classes = [str(c) for c in selector.classes_]
    stray = sorted(set(classes) - set(pipelines))
    if stray:
        raise ModelFileError(f"selector classes {stray} are not among the model's pipelines")
    if selector.n_features_in_ != len(names):
        raise ModelFileError(
            f"selector expects {selector.n_features_in_} features but the file names {len(names)}"
        )
    return SelectorModel(
        selector_name=name,
        selector=selector,
        pipelines=pipelines,
        feature_spec=feats["spec"],
        feature_names=names,
        target=target,
        class_map=cm,
        criteria=crit,
        schedule=schedule,
    )


def load_selector(
    path: str | Path, *, regs: Registries | None = None, check_pipelines: bool = True
) -> Any:
    """The fitted selector of a model file, with what a caller needs to run it per frame.

    Returns the selector (``predict(X)`` / ``predict_proba(X)`` on ``(n, d)`` float64 features,
    ``classes_`` the pipelines it can output) with these attributes added:

    * ``pipelines_``: every pipeline the model was trained among (``classes_`` may be a subset:
      a pipeline that was best nowhere is never a target);
    * ``feature_names_`` and ``feature_spec_`` (e.g. ``"stats8"``);
    * ``features_``: the ready extractor (``extract(gray) -> (d,)``, ``feature_names``);
    * ``target_`` (``"class"`` / ``"frame"``), ``class_map_`` and ``criteria_``;
    * ``schedule_``: the pre-solving schedule (empty: none); ``features_`` is None for a model
      of an ASlib scenario.

    Errors are :class:`ModelFileError` naming the file (see :func:`load_model`).
    """
    model = load_model(path, regs=regs, check_pipelines=check_pipelines)
    sel = model.selector
    sel.pipelines_ = list(model.pipelines)
    sel.feature_names_ = list(model.feature_names)
    sel.feature_spec_ = model.feature_spec
    try:
        sel.features_ = None if model.aslib else model.extractor(regs=regs)
    except MlauvvError as exc:  # pragma: no cover - _build already built this spec once
        raise ModelFileError(f"model file {path}: {exc}", path=Path(path)) from exc
    sel.schedule_ = model.schedule
    sel.target_ = model.target
    sel.class_map_ = model.class_map
    sel.criteria_ = dict(model.criteria)
    return sel
