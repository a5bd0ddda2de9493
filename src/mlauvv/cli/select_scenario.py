"""``select-eval --aslib DIR`` and ``select-eval --flights T1.csv,T2.csv``: one code path.

Both build a :class:`~mlauvv.selectors.scenario.Scenario` (an ASlib folder, or flights'
performance tables with one fold per flight) and run
:func:`~mlauvv.selectors.foldeval.evaluate_scenario` over its folds.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from rich.progress import BarColumn, Progress, TextColumn
from rich.table import Table

from mlauvv.cli import console
from mlauvv.errors import ConfigError

ASLIB_SELECTORS = "single-best,pairwise-rf,regression-rf,knn,auto"


def _fmt(v: float) -> str:
    return f"{v:.3f}" if np.isfinite(v) else "n/a"


def run_scenario_eval(scen, selectors: list[str], json_out: Path | None, params=None) -> None:
    from mlauvv.selectors.foldeval import evaluate_scenario

    sel = list(dict.fromkeys([*selectors, "single-best", "oracle"]))
    with Progress(
        TextColumn("{task.description}"), BarColumn(), console=console, transient=True
    ) as bar:
        task = bar.add_task(scen.scenario_id, total=len(sel) * len(np.unique(scen.folds)))

        def tick(name: str, i: int, n: int) -> None:
            bar.update(task, advance=1, description=f"{scen.scenario_id}: {name} fold {i + 1}/{n}")

        rep = evaluate_scenario(scen, sel, params=params, progress=tick)
    label = "PAR10" if rep.runtime else f"mean {rep.measure}"
    t = Table(
        title=(f"{scen.summary()}; feature costs charged: {'yes' if rep.feature_costs else 'no'}"),
        title_justify="left",
    )
    for c in ("selector", label, "solved", "closed gap", "seconds"):
        t.add_column(c, justify="left" if c == "selector" else "right")
    for s in rep.scores:
        t.add_row(
            s.selector, f"{s.cost:.3f}", str(s.solved), _fmt(s.closed_gap), f"{s.seconds:.1f}"
        )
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
                    f"{s.extras['error_m'] / best:.3f}; cost / best fixed = "
                    f"{s.cost / min(rep.fixed.values()):.3f}"
                )
    if json_out is not None:
        from mlauvv.framework.core import safeio

        with safeio.atomic_path(Path(json_out)) as tmp:
            tmp.write_text(json.dumps(rep.to_dict(), indent=1), encoding="utf-8")


def aslib_eval(folder: Path, selectors: str | None, json_out: Path | None) -> None:
    from mlauvv.selectors.aslib_read import read_scenario

    scen = read_scenario(folder)
    run_scenario_eval(scen, _names(selectors or ASLIB_SELECTORS), json_out)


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
