"""``select-eval --aslib DIR`` and ``select-eval --flights T1.csv,T2.csv``: one code path.

Both build a :class:`~mlauvv.selectors.scenario.Scenario` (an ASlib folder, or flights'
performance tables with one fold per flight) and run
:func:`~mlauvv.selectors.foldeval.evaluate_scenario` over its folds.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from rich.progress import BarColumn, Progress, TextColumn
from rich.table import Table

from mlauvv.cli import console
from mlauvv.cli.jsonout import write_file
from mlauvv.errors import ConfigError

ASLIB_SELECTORS = "single-best,pairwise-rf,regression-rf,knn,auto"


def _fmt(v: float) -> str:
    return f"{v:.3f}" if np.isfinite(v) else "n/a"


def _ratio(a: float, b: float) -> str:
    """``a / b`` to three decimals; n/a where the best fixed is perfect (0) or undefined."""
    return _fmt(a / b) if b > 0 else "n/a"


def run_scenario_eval(
    scen, selectors: list[str], json_out: Path | None, params=None, presolve: str = "off"
) -> None:
    from mlauvv.selectors.foldeval import evaluate_scenario

    sel = list(dict.fromkeys([*selectors, "single-best", "oracle"]))
    with Progress(
        TextColumn("{task.description}"), BarColumn(), console=console, transient=True
    ) as bar:
        task = bar.add_task(scen.scenario_id, total=len(sel) * len(np.unique(scen.folds)))

        def tick(name: str, i: int, n: int) -> None:
            bar.update(task, advance=1, description=f"{scen.scenario_id}: {name} fold {i + 1}/{n}")

        rep = evaluate_scenario(scen, sel, params=params, presolve=presolve, progress=tick)
    label = "PAR10" if rep.runtime else f"mean {rep.measure}"
    t = Table(
        title=(f"{scen.summary()}; feature costs charged: {'yes' if rep.feature_costs else 'no'}"),
        title_justify="left",
    )
    cols = ["selector", label, "solved", "closed gap", "seconds"]
    sched = any(s.schedules is not None for s in rep.scores)
    for c in cols + (["pre-solving schedule"] if sched else []):
        t.add_column(c, justify="left" if c in ("selector", "pre-solving schedule") else "right")
    for s in rep.scores:
        row = [s.selector, f"{s.cost:.3f}", str(s.solved), _fmt(s.closed_gap), f"{s.seconds:.1f}"]
        t.add_row(*row, *([s.schedule] if sched else []))
    console.print(t)
    console.print(
        f"SBS (best mean over all instances) {rep.sbs}: {rep.sbs_cost:.3f} ({rep.sbs_solved} "
        f"solved); VBS: {rep.vbs_cost:.3f} ({rep.vbs_solved} solved); closed gap = "
        "(SBS - selector) / (SBS - VBS)"
    )
    for note in scen.notes:
        console.print(f"note: {note}")
    if "error_m" in scen.extras:
        best = min(rep.fixed_extras["error_m"].values())
        for s in rep.scores:
            if s.selector in selectors and s.selector not in ("single-best", "oracle"):
                console.print(
                    f"{s.selector}: accumulated error / best fixed = "
                    f"{_ratio(s.extras['error_m'], best)}; cost / best fixed = "
                    f"{_ratio(s.cost, min(rep.fixed.values()))}"
                )
    if json_out is not None:
        write_file("select-eval", rep.to_dict(), json_out)


def aslib_eval(
    folder: Path,
    selectors: str | None,
    json_out: Path | None,
    *,
    presolve: str = "off",
    save_model: Path | None = None,
    model: Path | None = None,
) -> None:
    from mlauvv.selectors.aslib_read import read_scenario
    from mlauvv.selectors.foldeval import PRESOLVE

    if presolve not in PRESOLVE:
        raise ConfigError(f"--presolve {presolve!r}: expected one of {', '.join(PRESOLVE)}")
    scen = read_scenario(folder)
    if model is not None:
        return _judge_model(scen, model, json_out)
    names = _names(selectors or ASLIB_SELECTORS)
    if save_model is not None:
        return _save_model(scen, names[0], presolve != "off", save_model)
    run_scenario_eval(scen, names, json_out, presolve=presolve)


def _save_model(scen, name: str, presolve: bool, out: Path) -> None:
    from mlauvv.framework.core import safeio
    from mlauvv.selectors.aslib_model import train_scenario_model
    from mlauvv.selectors.persistence import save_model

    m = train_scenario_model(scen, name, presolve=presolve)
    with safeio.claim_outputs([out]):
        save_model(m, out)
    console.print(
        f"{name} on all {len(scen)} instances of {scen.scenario_id}, pre-solving schedule: "
        f"{m.schedule.describe()} -> {out}"
    )


def _judge_model(scen, path: Path, json_out: Path | None) -> None:
    """A saved model (trained elsewhere) charged on every instance of ``scen``."""
    from mlauvv.selectors.aslib_model import scenario_features
    from mlauvv.selectors.foldeval import NO_FEATURES, closed_gap, ranked_columns
    from mlauvv.selectors.persistence import load_model

    m = load_model(path, check_pipelines=False)
    if not m.aslib or m.pipelines != list(scen.algorithms):
        raise ConfigError(
            f"model file {path}: trained on {m.feature_spec!r} with algorithms {m.pipelines}, "
            f"not on {scen.scenario_id}'s {list(scen.algorithms)}"
        )
    rows = np.arange(len(scen))
    cols, runner = ranked_columns(m.selector, scen, rows, scenario_features(m, scen))
    feats = m.selector_name not in NO_FEATURES
    charged = scen.charged(rows, cols, features=feats, schedule=m.schedule, runner_up=runner)
    _, sbs, vbs = scen.sbs_vbs()
    gap = closed_gap(sbs, vbs, float(charged.mean()))
    solved = int(scen.solved(rows, charged).sum())
    console.print(
        f"{m.selector_name} ({path}) on {scen.summary()}: cost {charged.mean():.3f}, solved "
        f"{solved}, closed gap {_fmt(gap)} (SBS {sbs:.3f}, VBS {vbs:.3f}; its training "
        f"instances included); pre-solving schedule: {m.schedule.describe()}"
    )
    if json_out is not None:
        doc = {"selector": m.selector_name, "cost": float(charged.mean()), "solved": solved,
               "closed_gap": gap, "schedule": m.schedule.to_json(),
               "backup": m.schedule.backup or None}  # fmt: skip
        write_file("select-eval-model", doc, json_out)


def flights_eval(tables: str, selectors: str | None, json_out: Path | None, load) -> None:
    """``load(path) -> SelectionData`` with features (the caller's table loader)."""
    from mlauvv.selectors.scenario import flights_scenario

    paths = [Path(p.strip()) for p in tables.split(",") if p.strip()]
    if len(paths) < 2:
        raise ConfigError(f"--flights {tables!r}: give at least two tables (one fold per flight)")
    datas = [load(p) for p in paths]
    scen = flights_scenario(datas, [p.stem for p in paths])
    run_scenario_eval(scen, _names(selectors or ASLIB_SELECTORS), json_out)


def _names(text: str) -> list[str]:
    names = [s.strip() for s in text.split(",") if s.strip()]
    if not names:
        raise ConfigError(f"--selectors {text!r}: give at least one selector")
    from mlauvv.framework.core.registry import registries

    regs = registries()
    for n in names:
        regs.selectors[n]  # unknown names fail here, listing the valid ones
    return names
