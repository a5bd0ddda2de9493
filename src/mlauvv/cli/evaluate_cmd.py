"""``mlauvv evaluate``: Rice's performance mapping of a flight, printed as the paper's Table 1."""

from __future__ import annotations

import math
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from mlauvv.cli import app, console, err_console
from mlauvv.cli.progress import progress_bar
from mlauvv.datasets.flightsource import parse_flight_source
from mlauvv.errors import ConfigError
from mlauvv.framework.core import safeio
from mlauvv.framework.evaluation.evaluate import (
    DEFAULT_PRIOR_OFFSET_M,
    check_options,
    evaluate_flight,
)
from mlauvv.framework.evaluation.localize import DEFAULT_WINDOW_M
from mlauvv.framework.evaluation.performance import ClassSummary, PerformanceTable, class_summary
from mlauvv.framework.evaluation.pipeline import expand_pipelines


def _cell(value: float, n_invalid: int, best: bool) -> str:
    text = "-" if math.isnan(value) else f"{value:,.1f}"
    if n_invalid:
        text += f" [dim]({n_invalid} inv)[/]"
    return f"[bold green]{text}[/]" if best else text


def table1(
    summary: ClassSummary, title: str = "Accumulated error (m) per land-cover class"
) -> Table:
    """The paper's Table 1 (accumulated error per class), then mean error and runtime."""
    t = Table(title=title, title_justify="left")
    for name in ("Id", "Filter", "Edge", "Matcher"):
        t.add_column(name)
    for c in summary.classes:
        t.add_column(f"{c or '(none)'}\n{summary.frames_per_class[c]} fr", justify="right")
    for name in ("mean err (m)", "median (m)", "runtime (ms)", "invalid"):
        t.add_column(name, justify="right")
    best = summary.best_per_class()
    best_mean = min(
        summary.pipelines,
        key=lambda p: math.inf if math.isnan(summary.mean_error[p]) else summary.mean_error[p],
    )
    for i, p in enumerate(summary.pipelines, start=1):
        parts = p.split("+")
        cells = [
            _cell(summary.accumulated[p][c], summary.invalid[p][c], best[c] == p)
            for c in summary.classes
        ]
        mean = summary.mean_error[p]
        t.add_row(
            str(i),
            *parts,
            *cells,
            _cell(mean, 0, p == best_mean),
            "-" if math.isnan(summary.median_error[p]) else f"{summary.median_error[p]:.2f}",
            "-" if math.isnan(summary.mean_runtime_ms[p]) else f"{summary.mean_runtime_ms[p]:.2f}",
            str(summary.n_invalid[p]),
        )
    return t


def print_table1(table: PerformanceTable) -> None:
    summary = class_summary(table)
    # Piped into a file or a log the table keeps its natural width instead of wrapping at 80.
    out = console if console.is_terminal else Console(width=200)
    out.print(table1(summary))
    best = summary.best_per_class()
    for c in summary.classes:
        console.print(f"best for [bold]{c or '(unlabelled)'}[/]: {best[c]}")
    console.print(
        "[dim]Accumulated error sums valid fixes only; '(n inv)' counts frames without a fix. "
        "Best: fewest invalid, then least accumulated error.[/]"
    )


def _frame_positions(n: int, limit: int | None, stride: int) -> list[int] | None:
    if stride < 1:
        raise ConfigError(f"--stride must be >= 1, got {stride}")
    if limit is not None and limit < 1:
        raise ConfigError(f"--limit must be >= 1, got {limit}")
    if limit is None and stride == 1:
        return None
    picked = list(range(0, n, stride))
    return picked[:limit] if limit is not None else picked


@app.command("evaluate")
def evaluate_command(
    flight: str = typer.Argument(
        ..., help="Flight folder, or synthetic:SEED[:PRESET[:N_FRAMES]] for the synthetic world."
    ),
    pipelines: list[str] = typer.Option(
        ["paper"],
        "--pipelines",
        "-p",
        help="Pipelines or presets (paper, classical, paper-phase), repeatable or comma-separated.",
    ),
    out: Path = typer.Option(None, "--out", "-o", help="Write the PerformanceTable here (CSV)."),
    scheduler: str = typer.Option(
        None, "--scheduler", help="Run on an existing Dask cluster: tcp://HOST:PORT."
    ),
    workers: int = typer.Option(
        None, "--workers", "-w", help="Local worker processes (default: one per core; 1: none)."
    ),
    prior_offset: float = typer.Option(
        DEFAULT_PRIOR_OFFSET_M,
        "--prior-offset-m",
        "--prior-offset",
        help="Prior = ground truth + a seeded offset uniform on the disk of this radius (m).",
    ),
    seed: int = typer.Option(0, "--seed", min=0, help="Seed of the prior offsets."),
    window: float = typer.Option(
        DEFAULT_WINDOW_M, "--window", help="Side of the search window around the prior (m)."
    ),
    heading_sigma: float = typer.Option(
        0.0,
        "--heading-sigma-deg",
        help="Stated 1-sigma error of the frames' heading priors (deg): each fix searches "
        "+-3 sigma of headings (0: the prior is used as exact, one match per fix).",
    ),
    limit: int = typer.Option(None, "--limit", help="Evaluate at most N frames."),
    stride: int = typer.Option(1, "--stride", help="Evaluate every K-th frame."),
    batch_size: int = typer.Option(None, "--batch-size", help="Frames per task."),
    force: bool = typer.Option(False, "--force", help="Replace an existing --out."),
) -> None:
    """Run every pipeline on every frame of a labelled flight and print the paper's Table 1."""
    source = parse_flight_source(flight)
    specs = expand_pipelines(pipelines)
    check_options(
        prior_offset_m=prior_offset,
        window_m=window,
        n_workers=workers,
        batch_size=batch_size,
        heading_sigma_deg=heading_sigma,
    )
    fl = source.open()
    from mlauvv.datasets.folder import flight_files

    safeio.check_outputs({"--out": out}, inputs=flight_files(fl), force=force)
    with safeio.claim_outputs([out]), safeio.graceful_interrupts():
        _evaluate(fl, source, specs, out, scheduler, workers, prior_offset, seed, window, limit,
                  stride, batch_size, heading_sigma)  # fmt: skip


def _evaluate(fl, source, specs, out, scheduler, workers, prior_offset, seed, window, limit,
              stride, batch_size, heading_sigma=0.0) -> None:  # fmt: skip
    positions = _frame_positions(len(fl), limit, stride)
    total = len(fl) if positions is None else len(positions)
    err_console.print(
        f"evaluating {len(specs)} pipelines on {total} frames of {fl.name}"
        + (f" on {scheduler}" if scheduler else "")
    )
    with progress_bar("{task.description}", eta=True, stderr=True) as bar:
        task = bar.add_task("frames", total=total)
        table = evaluate_flight(
            source,
            specs,
            prior_offset_m=prior_offset,
            seed=seed,
            window_m=window,
            heading_sigma_deg=heading_sigma,
            frames=positions,
            scheduler=scheduler,
            n_workers=workers,
            batch_size=batch_size,
            progress=lambda done, _total: bar.update(task, completed=done),
        )
    sig = safeio.interrupt_signal()
    if len(table):
        print_table1(table)
    if sig is None:
        if out is not None:
            path = table.save_csv(out)
            console.print(f"wrote {len(table)} rows to {path}")
        return
    n = len(set(table.columns["frame"].tolist())) if len(table) else 0
    kept = "nothing (no --out)"
    if out is not None:
        dest = safeio.partial_path(out) if out.exists() else out
        table.save_csv(dest)
        kept = f"table {dest} ({len(table)} full rows of {n} frames)"
    raise safeio.Interrupted(sig, f"stopped after {n} of {total} frames; kept {kept}")
