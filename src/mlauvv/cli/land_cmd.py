"""``mlauvv land SEQUENCE --out RUN.mcap``: stereo landing on a descent or motion-stereo pairs.

Prints per-frame distance error, displacement error and tracking success, then a summary; logs
the same to MCAP (topics in :mod:`mlauvv.framework.runlog.landing_topics`).
"""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.table import Table

from mlauvv.cli import app, console
from mlauvv.errors import ConfigError
from mlauvv.framework.core import safeio


def _fmt(v, spec: str = ".3f") -> str:
    return "-" if v is None else format(v, spec)


def _params(text: str | None, what: str) -> dict:
    if not text:
        return {}
    try:
        out = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"land: {what} must be a JSON object: {exc}") from exc
    if not isinstance(out, dict):
        raise ConfigError(f"land: {what} must be a JSON object, got {text!r}")
    return out


@app.command("land")
def land_command(
    sequence: str = typer.Argument(
        ...,
        help="'synthetic[:seed=0,frames=40,baseline=0.1,width=640]' or a folder of frames "
        "with a GPS CSV (consecutive frames become motion-stereo pairs).",
    ),
    out: Path | None = typer.Option(None, "--out", "-o", help="MCAP file to write."),
    estimator: str = typer.Option("zncc", help="Landing distance plugin (zncc, sgbm, ...)."),
    box: str = typer.Option(
        "auto",
        help="First box: 'target' (the synthetic pad's centre square), 'safe' (best safe area), "
        "'centre' (central third); 'auto' = target on synthetic data, else centre.",
    ),
    estimator_params: str | None = typer.Option(None, help="JSON object of estimator params."),
    tracker_params: str | None = typer.Option(None, help="JSON object of tracker params."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="Summary only."),
    as_json: bool = typer.Option(False, "--json", help="One JSON document (docs/cli-json.md)."),
    force: bool = typer.Option(False, "--force", help="Replace an existing --out."),
) -> None:
    """Track a landing box and measure distance and displacement to it, frame by frame."""
    from mlauvv.framework.landing.run import LandingConfig, land
    from mlauvv.framework.landing.sequence import open_sequence

    seq = open_sequence(sequence)
    cfg = LandingConfig(
        estimator=estimator,
        estimator_params=_params(estimator_params, "--estimator-params"),
        tracker_params=_params(tracker_params, "--tracker-params"),
        box=box,
        track=getattr(seq, "trackable", True),
    )
    table = Table(title=f"landing on {seq.name}", title_justify="left")
    for col in (
        "frame",
        "valid",
        "range m",
        "truth m",  # range, or height (h) where only the altitude is known
        "err m",
        "h err m",
        "displ m",
        "track",
        "IoU",
    ):
        table.add_column(col, justify="right")
    table.add_column("note", max_width=36)

    def add(row):
        d, t = row["distance"], row["track"]
        track = "-" if t is None else ("ok" if t["success"] else "acc" if t["accepted"] else "lost")
        if t is not None and t["success"] is None:
            track = "acc" if t["accepted"] else "lost"
        table.add_row(
            str(d["frame"]),
            "yes" if d["valid"] else "no",
            _fmt(d["range_m"]),
            _fmt(d["truth_range_m"])
            if d["truth_range_m"] is not None
            else _fmt(d["truth_height_m"], ".3f") + " (h)"
            if d["truth_height_m"] is not None
            else "-",
            _fmt(d["range_error_m"], "+.3f"),
            _fmt(d["height_error_m"], "+.3f"),
            _fmt(d["displacement_error_m"]),
            track,
            _fmt(t["iou"] if t else None, ".2f"),
            d["reason"] or ("re-centred" if t and t["recentred"] else ""),
        )

    safeio.check_outputs({"--out": out}, inputs=_sequence_files(seq, sequence), force=force)
    with safeio.claim_outputs([out]), safeio.graceful_interrupts():
        run = land(seq, cfg, out=out, on_row=None if quiet or as_json else add)
        if as_json:
            from mlauvv.cli.jsonout import emit

            rows = [] if quiet else run.rows
            emit("land", {"sequence": seq.name, "rows": rows, "summary": run.summary,
                          "run_log": None if out is None else str(run.out or out)})  # fmt: skip
        else:
            _report(run, table, quiet, out)
        if run.interrupted:
            kept = (
                f"log {run.out} ({len(run.rows)} complete frames, readable)"
                if out
                else ("nothing (no --out)")
            )
            raise safeio.Interrupted(
                run.interrupted, f"stopped after {len(run.rows)} frames; kept {kept}"
            )


def _sequence_files(seq, text: str) -> list[Path]:
    """Files a landing run reads: the sequence folder's files (outputs must not be one)."""
    folder = Path(text)
    if not folder.is_dir():
        return [folder] if folder.is_file() else []
    return [p for p in folder.rglob("*") if p.is_file()]


def _report(run, table, quiet: bool, out: Path | None) -> None:
    if not quiet:
        console.print(table)
    s = run.summary
    summ = Table(title="summary", title_justify="left", show_header=False)
    summ.add_column("what")
    summ.add_column("value", justify="right")
    summ.add_row("frames (valid distance)", f"{s['valid']} / {s['frames']}")
    summ.add_row("mean |range error| (m)", _fmt(s["mean_abs_range_error_m"]))
    summ.add_row("RMS range error (m)", _fmt(s["rms_range_error_m"]))
    summ.add_row("mean relative range error", _fmt(s["mean_rel_range_error"], ".2%"))
    summ.add_row("mean |height error| (m)", _fmt(s["mean_abs_height_error_m"]))
    summ.add_row("mean displacement error (m)", _fmt(s["mean_displacement_error_m"]))
    summ.add_row("tracking success (IoU >= 0.5)", _fmt(s["tracking_success"], ".1%"))
    summ.add_row("tracker accepted", _fmt(s["tracking_accepted"], ".1%"))
    for k, v in s["mean_stage_ms"].items():
        summ.add_row(f"mean {k} (ms)", f"{v:.2f}")
    console.print(summ)
    if out is not None and not run.interrupted:
        console.print(f"wrote {out}")
