"""``mlauvv report RUN.mcap --out report.html``: one self-contained HTML page about a run."""

from __future__ import annotations

from pathlib import Path

import typer

from mlauvv.cli import app, console


@app.command("report")
def report_command(
    run_path: Path = typer.Argument(..., metavar="RUN.mcap", help="A run written by 'mlauvv fly'."),
    out: Path = typer.Option(..., "--out", "-o", help="HTML file to write."),
    flight: str = typer.Option(
        None,
        "--flight",
        help="Flight whose reference map goes under the track (default: the one the run names).",
    ),
) -> None:
    """Trajectory over the reference, error per frame, pipelines, validity, Table 3, config."""
    from mlauvv.framework.navigation.report import write_report
    from mlauvv.framework.runlog.reader import read_run

    run = read_run(run_path)
    p, note = write_report(run, out, flight=flight)
    console.print(f"{run_path}: {len(run)} frames -> {p} ({note})", highlight=False, soft_wrap=True)
