"""Checks of the ``selectors`` space: scikit-learn classifiers from features to pipelines.

Each selector builds with keyword-only parameters; fits on features and per-class targets (with
costs and candidates when it ``uses_costs``); predicts only known pipelines; ``predict_proba``
is ``(n, len(classes_))`` with rows summing to 1 and ``argmax`` equal to ``predict`` (what the
navigator relies on); is deterministic; refuses NaN features and use before ``fit``;
round-trips through a model file and refuses a tampered one; learns which candidate is cheap
where the features tell; and runs over the folds of a scenario (the ASlib evaluation path).
"""

from __future__ import annotations

import functools
import inspect
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from sklearn.exceptions import NotFittedError

from mlauvv.errors import InputError
from mlauvv.selectors.evaluation import fit_selector, predict_selector
from mlauvv.selectors.persistence import SelectorModel, load_model, save_model
from mlauvv.selectors.targets import SelectionData, make_targets
from mlauvv.testing._base import CheckSkipped, Context, check, expect, raises

PIPELINES = ("average+mlp+ncc", "gauss+sobel+ncc", "none+canny+ncc")
CLASSES = ("building", "crossroad", "road", "smooth")
BEST = dict(zip(CLASSES, (PIPELINES[0], PIPELINES[0], PIPELINES[1], PIPELINES[2]), strict=True))
FEATURES = ("mean", "std", "entropy", "max", "min", "range", "canny_pct", "sobel_pct")
# Keep the checks fast: fewer iterations where a selector has such a knob.
QUICK = {"max_iter": 200, "generations": 5, "population": 8, "n_estimators": 10}
BASELINES = ("single-best", "oracle", "random")


@functools.cache
def _problem(n_per_class: int = 10, seed: int = 6) -> tuple[Any, Any, Any]:
    """A known selection problem: each class has one clearly best pipeline and informative
    features (class-dependent means plus noise)."""
    rng = np.random.default_rng(seed)
    rows, feats, f = [], [], 0
    for ci, c in enumerate(CLASSES):
        for _ in range(n_per_class):
            centre = np.zeros(len(FEATURES))
            centre[ci] = 3.0
            x = centre + 0.3 * rng.standard_normal(len(FEATURES))
            feats.append(
                {"frame": f, "frame_name": f"img{f:04d}", **dict(zip(FEATURES, x, strict=True))}
            )
            for p in PIPELINES:
                mean = 2.0 if p == BEST[c] else 8.0
                rows.append(
                    {
                        "frame": f,
                        "frame_name": f"img{f:04d}",
                        "pipeline": p,
                        "label": c,
                        "error_m": float(abs(mean + rng.standard_normal())),
                        "runtime_ms": 5.0 + 10.0 * PIPELINES.index(p),
                        "confidence": 3.0,
                        "valid": True,
                        "reason": "",
                    }
                )
            f += 1
    d = SelectionData.from_table(pd.DataFrame(rows)).with_features(pd.DataFrame(feats))
    y, cmap = make_targets(d, "class")
    return d, y, cmap


def _params(ctx: Context) -> dict[str, Any]:
    accepted = inspect.signature(ctx.factory).parameters
    return {k: v for k, v in QUICK.items() if k in accepted}


def _fit(ctx: Context) -> Any:
    d, y, _ = _problem()
    return fit_selector(ctx.name, d, y, params=_params(ctx), regs=ctx.registries)


def _proba(sel: Any, d: Any) -> np.ndarray:
    if getattr(sel, "needs_costs_to_predict", False):
        return sel.predict_proba(d.X, costs=d.cost)
    return sel.predict_proba(d.X)


@check("selectors")
def check_selector_keyword_only_params_round_trip(ctx: Context) -> None:
    sig = inspect.signature(ctx.factory)
    expect(all(p.kind == p.KEYWORD_ONLY for p in sig.parameters.values()), "not keyword-only")
    sel = ctx.make()
    expect(set(sel.get_params()) == set(sig.parameters), "get_params misses parameters")
    expect(type(sel)(**sel.get_params()).get_params() == sel.get_params(), "no round trip")


@check("selectors")
def check_selector_predicts_known_pipelines_consistently(ctx: Context) -> None:
    d, _, _ = _problem()
    sel = _fit(ctx)
    pred = predict_selector(sel, d)
    expect(pred.shape == (len(d),) and set(pred) <= set(d.pipelines), "unknown pipelines")
    p = _proba(sel, d)
    expect(p.shape == (len(d), len(sel.classes_)), f"predict_proba shape {p.shape}")
    expect(np.all(p >= 0) and np.allclose(p.sum(axis=1), 1.0), "rows are not probabilities")
    argmax = np.asarray(sel.classes_)[p.argmax(axis=1)].astype(str)
    expect(np.array_equal(argmax, pred), "argmax of predict_proba differs from predict")


@check("selectors")
def check_selector_deterministic(ctx: Context) -> None:
    d, _, _ = _problem()
    a, b = _fit(ctx), _fit(ctx)
    expect(np.array_equal(predict_selector(a, d), predict_selector(b, d)), "predictions differ")
    expect(np.array_equal(_proba(a, d), _proba(b, d)), "probabilities differ")


@check("selectors")
def check_selector_refuses_nan_and_use_before_fit(ctx: Context) -> None:
    d, y, _ = _problem()
    X = d.X.copy()
    X[0, 0] = np.nan
    with raises(InputError, match="NaN"):
        ctx.make().fit(X, y)
    with raises(NotFittedError):
        ctx.make().predict(d.X)


@check("selectors")
def check_selector_round_trips_through_a_model_file(ctx: Context) -> None:
    d, _, cmap = _problem()
    sel = _fit(ctx)
    if not callable(getattr(type(sel), "_from_state", None)):
        raise CheckSkipped(f"selector {ctx.name!r} does not support model files")
    model = SelectorModel(
        selector_name=ctx.name,
        selector=sel,
        pipelines=list(d.pipelines),
        feature_spec="stats8",
        feature_names=list(d.feature_names),
        target="class",
        class_map=cmap,
    )
    with tempfile.TemporaryDirectory() as tmp:
        back = load_model(save_model(model, Path(tmp) / f"{ctx.name}.json"))
    expect(
        np.array_equal(predict_selector(back.selector, d), predict_selector(sel, d)),
        "predictions change through the model file",
    )
    expect(np.allclose(_proba(back.selector, d), _proba(sel, d), rtol=1e-12), "probabilities")


def _two_regimes(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Feature 0 < 0: candidate 'a' is cheap; >= 0: 'b' is; the other feature is noise."""
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, 2))
    costs = np.where(X[:, :1] < 0, [[1.0, 10.0]], [[10.0, 1.0]]) * rng.uniform(0.9, 1.1, (n, 2))
    return X, np.array(["a", "b"])[np.argmin(costs, axis=1)], costs


@check("selectors")
def check_selector_learns_which_candidate_is_cheap(ctx: Context) -> None:
    if ctx.name in BASELINES:
        raise CheckSkipped(f"{ctx.name!r} is a baseline: it ignores the features by design")
    X, y, c = _two_regimes(120, 1)
    Xt, yt, _ = _two_regimes(60, 2)
    sel = ctx.make(**_params(ctx))
    if getattr(sel, "uses_costs", False):
        sel.fit(X, y, costs=c, candidates=["a", "b"])
    else:
        sel.fit(X, y)
    hit = float(np.mean(np.asarray(sel.predict(Xt)).astype(str) == yt))
    expect(hit >= 0.85, f"picks the cheap candidate on only {hit:.0%} of held-out rows")


@check("selectors")
def check_selector_refuses_a_tampered_model_file(ctx: Context) -> None:
    import json

    from mlauvv.errors import ModelFileError

    d, _, cmap = _problem()
    sel = _fit(ctx)
    if not callable(getattr(type(sel), "_from_state", None)):
        raise CheckSkipped(f"selector {ctx.name!r} does not support model files")
    model = SelectorModel(
        selector_name=ctx.name, selector=sel, pipelines=list(d.pipelines), feature_spec="stats8",
        feature_names=list(d.feature_names), target="class", class_map=cmap,
    )  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        path = save_model(model, Path(tmp) / "m.json")
        doc = json.loads(path.read_text())
        for key, value in doc["state"].items():
            if key in ("classes", "n_features_in") or not isinstance(value, list | dict):
                continue
            path.write_text(json.dumps({**doc, "state": {**doc["state"], key: "not an array"}}))
            with raises(ModelFileError):
                load_model(path, regs=ctx.registries)


@check("selectors")
def check_selector_runs_over_the_folds_of_a_scenario(ctx: Context) -> None:
    from mlauvv.selectors.foldeval import evaluate_scenario
    from mlauvv.selectors.scenario import scenario_from_selection

    d, _, _ = _problem()
    scen = scenario_from_selection(d, folds=np.arange(len(d)) % 2 + 1)
    rep = evaluate_scenario(scen, [ctx.name], params={ctx.name: _params(ctx)}, regs=ctx.registries)
    s = rep.scores[0]
    expect(bool(np.isfinite(s.cost)), "non-finite cost over the folds")
    expect(sum(s.choices.values()) == len(scen), "not every instance got a choice")
    expect(set(s.choices) <= set(scen.algorithms), "chose an algorithm the scenario lacks")
