"""``mlauvv features``, ``mlauvv select-eval``, ``mlauvv export-aslib``.

Features for a table's frames come from, in order: ``--features-table F.csv``; ``--flight``
(a flight folder or ``synthetic:SEED[:PRESET[:N]]``, features computed now); or the file
``<table>.features.csv`` beside the table (made by ``mlauvv features FLIGHT --out ...``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import typer
from rich.table import Table

from mlauvv.cli import app, console
from mlauvv.cli.jsonout import write_file
from mlauvv.cli.progress import progress_bar
from mlauvv.errors import ConfigError, DataError
from mlauvv.framework.core import safeio

FORCE_OPT = typer.Option(False, "--force", help="Replace an existing output.")


def _flight_inputs(flight: str | None) -> list[Path]:
    """Files a flight argument reads (so no output is written over them)."""
    if flight is None or flight.startswith("synthetic"):
        return []
    from mlauvv.datasets.flightsource import parse_flight_source
    from mlauvv.datasets.folder import flight_files

    return flight_files(parse_flight_source(flight).open())


FEAT_TABLE_OPT = typer.Option(
    None, "--features-table", help="Feature table CSV for the table's frames."
)
FLIGHT_OPT = typer.Option(
    None, "--flight", help="Flight folder or synthetic:SEED to compute features from."
)
SPEC_OPT = typer.Option(
    "stats8", "--features", help="Feature extractors, e.g. stats8 or stats8+hist."
)
CRIT_OPT = typer.Option(
    None, "--criteria", help="Weights, e.g. 'error=1,time_ms=0.05' (default error=1)."
)
INVALID_OPT = typer.Option(
    None, "--invalid-error", help="Error (m) charged to an invalid fix (default: worst in table)."
)
DROP_OPT = typer.Option(
    False, "--drop-incomplete", help="Drop frames lacking some pipeline instead of failing."
)


def _open_flight(text: str):
    from mlauvv.datasets.flightsource import parse_flight_source

    return parse_flight_source(text).open()


def _features_df(flight_text: str, spec: str, frames=None):
    from mlauvv.selectors.featuretable import compute_feature_table

    flight = _open_flight(flight_text)
    with progress_bar() as bar:
        task = bar.add_task(
            "features", total=len(frames) if frames is not None else len(flight.records)
        )
        return compute_feature_table(
            flight, spec=spec, frames=frames, progress=lambda i, n: bar.update(task, completed=i)
        )


def load_data(
    table: Path,
    *,
    features_table: Path | None,
    flight: str | None,
    spec: str,
    criteria: str | None,
    invalid_error: float | None,
    drop_incomplete: bool,
):
    """The table's :class:`SelectionData` with features attached (see module docstring)."""
    from mlauvv.framework.core.features import make_features
    from mlauvv.selectors.featuretable import default_feature_path, read_feature_table
    from mlauvv.selectors.targets import Criteria, SelectionData

    crit = Criteria.parse(criteria, invalid_error_m=invalid_error)
    data = SelectionData.from_table(Path(table), crit, drop_incomplete=drop_incomplete)
    names = make_features(spec).feature_names
    if features_table is not None:
        df = read_feature_table(features_table, names)
    elif flight is not None:
        df = _features_df(flight, spec, frames=data.frames.tolist())
    else:
        beside = default_feature_path(table)
        if not beside.is_file():
            raise DataError(
                f"no features for {table}: give --features-table, --flight, or create {beside} "
                "with 'mlauvv features FLIGHT --out ...'"
            )
        df = read_feature_table(beside, names)
    return data.with_features(df, names=names)


def _parse_params(items: list[str] | None) -> dict[str, object]:
    from mlauvv.cli.options import parse_params

    return parse_params(items, "--param", "generations=20")


def _fmt(v: float, pct: bool = False) -> str:
    if not np.isfinite(v):
        return "n/a"
    return f"{100 * v:.1f} %" if pct else f"{v:.1f}"


def _gap(v: float) -> str:
    return f"{v:.2f}" if np.isfinite(v) else "n/a"


@app.command("features")
def features_command(
    flight: str = typer.Argument(..., help="Flight folder or synthetic:SEED[:PRESET[:N]]."),
    out: Path = typer.Option(..., "--out", help="Feature table CSV to write."),
    spec: str = SPEC_OPT,
    force: bool = FORCE_OPT,
) -> None:
    """Compute the feature table (one row per frame) of a flight."""
    from mlauvv.selectors.featuretable import ID_COLUMNS, write_feature_table

    safeio.check_outputs({"--out": out}, inputs=_flight_inputs(flight), force=force)
    df = _features_df(flight, spec)
    with safeio.claim_outputs([out]):
        write_feature_table(df, out)
    n_features = sum(c not in ID_COLUMNS for c in df.columns)  # frame, frame_name, label are not
    console.print(f"{len(df)} frames x {n_features} features ({spec}) -> {out}")


@app.command("select-eval")
def select_eval_command(
    table: Path | None = typer.Option(None, "--table", help="Performance table CSV."),
    aslib: Path | None = typer.Option(
        None, "--aslib", help="ASlib scenario folder: evaluate over its cv.arff folds."
    ),
    flights: str | None = typer.Option(
        None, "--flights", help="Tables T1.csv,T2.csv,...: one fold per flight."
    ),
    selectors: str | None = typer.Option(
        None, "--selectors", help="Comma-separated selectors (default mlp,bayes-net for --table)."
    ),
    splits: str = typer.Option(
        "0.3,0.5,0.7", "--splits", help="Training shares (comma-separated)."
    ),
    val: float = typer.Option(0.3, "--val", help="Held-out share (same flight)."),
    target: str = typer.Option("class", "--target", help="class (paper) or frame."),
    seed: int = typer.Option(0, "--seed", min=0),
    features_table: Path | None = FEAT_TABLE_OPT,
    flight: str | None = FLIGHT_OPT,
    val_table: Path | None = typer.Option(
        None, "--val-table", help="Validate on another flight's table."
    ),
    val_features_table: Path | None = typer.Option(None, "--val-features-table"),
    val_flight: str | None = typer.Option(None, "--val-flight"),
    spec: str = SPEC_OPT,
    criteria: str | None = CRIT_OPT,
    invalid_error: float | None = INVALID_OPT,
    drop_incomplete: bool = DROP_OPT,
    presolve: str = typer.Option(
        "both", "--presolve", help="--aslib: pre-solving schedules off, on, or both (each twice)."
    ),
    save_model: Path | None = typer.Option(
        None, "--save-model", help="--aslib: fit the first selector on all instances, save it."
    ),
    model: Path | None = typer.Option(
        None, "--model", help="--aslib: judge a saved model (and its schedule) on every instance."
    ),
    json_out: Path | None = typer.Option(None, "--json", help="Also write the report as JSON."),
    force: bool = typer.Option(False, "--force", help="Replace an existing --json/--save-model."),
) -> None:
    """The paper's Tables 2 and 3 for a table; PAR10/closed gap over folds for --aslib/--flights."""
    from mlauvv.cli.select_scenario import aslib_eval, flights_eval
    from mlauvv.selectors.evaluation import run_protocol

    if sum(x is not None for x in (table, aslib, flights)) != 1:
        raise ConfigError("select-eval: give exactly one of --table, --aslib, --flights")
    flight_tables = [Path(p.strip()) for p in (flights or "").split(",") if p.strip()]
    ins = [table, features_table, val_table, val_features_table, *flight_tables]
    ins += [*_flight_inputs(flight), *_flight_inputs(val_flight)]
    if aslib is None and (save_model or model):
        raise ConfigError("select-eval: --save-model and --model go with --aslib")
    ins += [model] if model is not None else []
    outs = {"--json": json_out, "--save-model": save_model}
    safeio.check_outputs(outs, inputs=ins, force=force)  # before any work
    if aslib is not None:
        return aslib_eval(aslib, selectors, json_out, presolve=presolve, save_model=save_model,
                          model=model)  # fmt: skip
    kw = dict(
        spec=spec, criteria=criteria, invalid_error=invalid_error, drop_incomplete=drop_incomplete
    )
    if flights is not None:
        load = lambda p: load_data(p, features_table=None, flight=None, **kw)  # noqa: E731
        return flights_eval(flights, selectors, json_out, load)
    selectors = selectors or "mlp,bayes-net"

    try:
        split_list = [float(s) for s in splits.split(",") if s.strip()]
    except ValueError:
        raise ConfigError(f"--splits {splits!r}: expected numbers like 0.3,0.5,0.7") from None
    sel_list = [s.strip() for s in selectors.split(",") if s.strip()]
    if not sel_list:
        raise ConfigError(
            f"--selectors {selectors!r}: give at least one selector, e.g. mlp,bayes-net"
        )
    data = load_data(table, features_table=features_table, flight=flight, **kw)
    vdata = None
    if val_table is not None:
        # run_protocol charges both flights one penalty for an invalid fix.
        vdata = load_data(val_table, features_table=val_features_table, flight=val_flight, **kw)
    rep = run_protocol(
        data,
        selectors=sel_list,
        splits=split_list,
        val=val,
        target=target,
        seed=seed,
        val_data=vdata,
    )
    t2 = Table(
        title=f"Table 2: hit ratio on {rep.n_val} validation frames ({target} targets)",
        title_justify="left",
    )
    t2.add_column("selector")
    for s in rep.splits:
        t2.add_column(f"{100 * s:g} % training", justify="right")
    for name, row in rep.table2().items():
        t2.add_row(name, *(_fmt(row[s], pct=True) for s in rep.splits))
    console.print(t2)
    top = max(rep.splits)
    t3 = Table(
        title=f"Table 3: accumulated error (m) on the validation frames, selectors at {100 * top:g} %",
        title_justify="left",
    )
    t3.add_column("algorithm")
    t3.add_column("accumulated error (m)", justify="right")
    t3.add_column("closed gap", justify="right")
    for p, e in rep.fixed_error.items():
        t3.add_row(p, _fmt(e), "")
    for r in rep.at_split(top):
        t3.add_row(f"adaptive: {r.selector}", _fmt(r.accumulated_error), _gap(r.closed_gap))
    console.print(t3)
    best_fixed = min(rep.fixed_error.values())
    console.print(
        f"SBS (chosen on training) {rep.sbs}: {rep.sbs_error:.1f} m; VBS: {rep.vbs_error:.1f} m; "
        f"best fixed in hindsight: {best_fixed:.1f} m"
    )
    for r in rep.at_split(top):
        if r.selector in sel_list:
            ratio = r.accumulated_error / rep.sbs_error if rep.sbs_error > 0 else float("nan")
            verdict = "meets" if ratio <= 0.85 else "misses"
            console.print(
                f"{r.selector}: adaptive / single-best = {ratio:.3f} ({verdict} the paper's goal <= 0.85)"
            )
    if json_out is not None:
        doc = {
            "target": rep.target, "splits": rep.splits, "n_val": rep.n_val, "sbs": rep.sbs,
            "sbs_error": rep.sbs_error, "vbs_error": rep.vbs_error, "fixed_error": rep.fixed_error,
            "results": [r.__dict__ for r in rep.results],
            "class_maps": {str(k): v for k, v in rep.class_maps.items()},
        }  # fmt: skip
        write_file("select-eval-table", doc, json_out)


@app.command("export-aslib")
def export_aslib_command(
    table: Path = typer.Argument(..., help="Performance table CSV."),
    out_dir: Path = typer.Argument(..., help="Scenario folder to write."),
    features_table: Path | None = FEAT_TABLE_OPT,
    flight: str | None = FLIGHT_OPT,
    spec: str = SPEC_OPT,
    scenario_id: str = typer.Option("mlauvv", "--id", help="ASlib scenario_id."),
    folds: int = typer.Option(10, "--folds"),
    seed: int = typer.Option(0, "--seed", min=0),
    drop_incomplete: bool = DROP_OPT,
    force: bool = FORCE_OPT,
) -> None:
    """Write the table and its features as an ASlib scenario (solution_quality)."""
    from mlauvv.selectors.aslib import export_aslib

    marker = out_dir / "description.txt"
    if marker.exists() and not force:
        raise ConfigError(f"{out_dir} already holds an ASlib scenario; pass --force to replace it")

    data = load_data(
        table, features_table=features_table, flight=flight, spec=spec, criteria=None,
        invalid_error=None, drop_incomplete=drop_incomplete,
    )  # fmt: skip
    with safeio.claim_outputs([marker]):
        # Written beside out_dir and moved in when complete: a failure leaves what was there.
        stage = safeio.staging_folder(out_dir)
        try:
            export_aslib(data, stage, scenario_id=scenario_id, folds=folds, seed=seed)
        except BaseException:
            import shutil

            shutil.rmtree(stage, ignore_errors=True)
            raise
        safeio.move_into(stage, out_dir, last="description.txt")
    console.print(
        f"ASlib scenario {scenario_id!r}: {len(data)} instances x {len(data.pipelines)} algorithms -> {out_dir}"
    )
