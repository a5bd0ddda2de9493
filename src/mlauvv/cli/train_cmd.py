"""``mlauvv train``: fit a selector on one flight's table, or several flights', and save it.

Where features come from: see :mod:`mlauvv.cli.select_cmd`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import typer
from rich.table import Table

from mlauvv.cli import app, console
from mlauvv.cli.select_cmd import (
    CRIT_OPT,
    DROP_OPT,
    FEAT_TABLE_OPT,
    FLIGHT_OPT,
    FORCE_OPT,
    INVALID_OPT,
    SPEC_OPT,
    _flight_inputs,
    _fmt,
    _gap,
    _parse_params,
    load_data,
)
from mlauvv.errors import ConfigError
from mlauvv.framework.core import safeio


@app.command("train")
def train_command(
    table: list[Path] = typer.Option(
        ...,
        "--table",
        help="Performance table CSV; several flights: T1.csv,T2.csv or a repeated --table.",
    ),
    out: Path = typer.Option(..., "--out", help="Model file (JSON) to write."),
    selector: str = typer.Option(
        "mlp", "--selector", help="Registered selector: mlp, bayes-net, ..."
    ),
    target: str = typer.Option("class", "--target", help="class (paper) or frame."),
    split: float = typer.Option(
        0.7, "--split", help="Training share of all frames (0.3, 0.5, 0.7)."
    ),
    val: float = typer.Option(0.3, "--val", help="Held-out validation share."),
    cv: int = typer.Option(0, "--cv", help="Also report K-fold CV hit ratio on the training part."),
    seed: int = typer.Option(0, "--seed", min=0, help="Seed of the split, CV folds and selector."),
    features_table: Path | None = FEAT_TABLE_OPT,
    flight: str | None = FLIGHT_OPT,
    spec: str = SPEC_OPT,
    criteria: str | None = CRIT_OPT,
    invalid_error: float | None = INVALID_OPT,
    drop_incomplete: bool = DROP_OPT,
    param: list[str] = typer.Option(
        None, "--param", help="Selector parameter NAME=VALUE (repeatable)."
    ),
    force: bool = FORCE_OPT,
) -> None:
    """Train a selector on part of a table, validate it on the held-out frames, save it.

    Several tables (one per flight, features beside each): validation holds out ``--val`` of
    the flights whole, training takes every frame of the others (``--split`` is not used), and
    ``--cv`` folds are by flight too.
    """
    tables = [Path(p.strip()) for t in table for p in str(t).split(",") if p.strip()]
    if len(tables) > 1 and (features_table is not None or flight is not None):
        raise ConfigError(
            "train: with several --table, features come from each table's <table>.features.csv"
            " (--features-table and --flight name one flight)"
        )
    safeio.check_outputs(
        {"--out": out}, inputs=[*tables, features_table, *_flight_inputs(flight)], force=force
    )
    from mlauvv.selectors import evaluation as ev
    from mlauvv.selectors.multiflight import concat_flights, split_flights
    from mlauvv.selectors.persistence import SelectorModel, save_model
    from mlauvv.selectors.targets import make_targets, split_frames

    kw: dict[str, Any] = dict(
        spec=spec, criteria=criteria, invalid_error=invalid_error, drop_incomplete=drop_incomplete
    )
    groups = None
    if len(tables) == 1:
        data = load_data(tables[0], features_table=features_table, flight=flight, **kw)
    else:
        datas = [load_data(t, features_table=None, flight=None, **kw) for t in tables]
        data, groups = concat_flights(datas, [str(t) for t in tables])
    if getattr(_factory(selector), "needs_costs_to_predict", False):
        raise ConfigError(
            f"selector {selector!r} reads the performance table at predict time and cannot be "
            "deployed from a model file; compare it with 'mlauvv select-eval'"
        )
    params = _parse_params(param)
    if "random_state" not in params and "random_state" in _param_names(selector):
        params["random_state"] = seed
    rng = np.random.default_rng(seed)
    if groups is None:
        tr, va = split_frames(data.labels, train=split, val=val, rng=rng)
    else:
        tr, va = split_flights(groups, val=val, rng=rng)
    train, vdata = data.subset(tr), data.subset(va)
    y_tr, cmap = make_targets(train, target)
    sel = ev.fit_selector(selector, train, y_tr, params=params)
    y_va = ev._val_targets(vdata, target, cmap)
    pred = ev.predict_selector(sel, vdata)
    sbs = ev.single_best(train)
    sbs_cost = ev.accumulated_cost(vdata, np.full(len(vdata), sbs))
    vbs_cost = float(vdata.cost.min(axis=1).sum())
    how = (
        f"split {split:g}"
        if groups is None
        else f"{len(set(groups[va].tolist()))} held-out flight(s)"
    )
    t = Table(title=f"{selector} ({target} targets, {how}, seed {seed})", title_justify="left")
    for c in (
        "frames train/val",
        "hit ratio",
        "acc. error (m)",
        "SBS acc. error",
        "VBS acc. error",
        "closed gap",
    ):
        t.add_column(c, justify="right")
    n = len(vdata)
    t.add_row(
        f"{len(train)}/{n}",
        _fmt(ev.hit_ratio(pred, y_va), pct=True),
        _fmt(ev.accumulated_error(vdata, pred)),
        f"{_fmt(ev.accumulated_error(vdata, np.full(n, sbs)))} ({sbs})",
        _fmt(float(vdata.error_filled[np.arange(n), np.argmin(vdata.cost, axis=1)].sum())),
        _gap(ev.closed_gap(sbs_cost, vbs_cost, ev.accumulated_cost(vdata, pred))),
    )
    console.print(t)
    if cv:
        g_tr = None if groups is None else groups[tr]
        scores = _cv_hits(selector, train, y_tr, cv, seed, params, groups=g_tr)
        console.print(
            f"{cv}-fold CV hit ratio on the training part: {100 * np.mean(scores):.1f} % +- {100 * np.std(scores):.1f}"
        )
    model = SelectorModel(
        selector_name=selector, selector=sel, pipelines=list(data.pipelines), feature_spec=spec,
        feature_names=list(data.feature_names), target=target, class_map=cmap,
        criteria=data.criteria.to_dict(),
    )  # fmt: skip
    with safeio.claim_outputs([out]):
        save_model(model, out)
    console.print(f"model -> {out}")


def _factory(selector: str):
    from mlauvv.framework.core.registry import registries

    return registries().selectors[selector].factory


def _param_names(selector: str) -> list[str]:
    factory = _factory(selector)
    return list(factory._get_param_names()) if hasattr(factory, "_get_param_names") else []


def _cv_hits(selector, train, y, k, seed, params, *, groups=None) -> list[float]:
    from sklearn.model_selection import GroupKFold, KFold, StratifiedKFold

    from mlauvv.selectors import evaluation as ev

    if groups is not None:
        # A flight's frames stay in one fold (its neighbours would leak into training).
        n_flights = len(set(groups.tolist()))
        if k < 2 or k > n_flights:
            raise ConfigError(f"--cv {k}: need 2 <= K <= {n_flights} training flights")
        folds = GroupKFold(n_splits=k).split(np.zeros(len(y)), y, groups)
    else:
        _, counts = np.unique(y, return_counts=True)
        if k < 2 or k > len(train):
            raise ConfigError(f"--cv {k}: need 2 <= K <= {len(train)} training frames")
        splitter = (StratifiedKFold if counts.min() >= k else KFold)(
            n_splits=k, shuffle=True, random_state=seed
        )
        folds = splitter.split(np.zeros(len(y)), y)
    hits = []
    for a, b in folds:
        sel = ev.fit_selector(selector, train.subset(a), y[a], params=params)
        hits.append(ev.hit_ratio(ev.predict_selector(sel, train.subset(b)), y[b]))
    return hits
