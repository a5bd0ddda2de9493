"""``mlauvv flight ...``: inspect and import flight folders.

``flight_app`` is the sub-app with ``flight info``; other modules add their own commands to it
(``flight import`` and ``flight render`` live in their own modules).
"""

from __future__ import annotations

import warnings
from collections import Counter
from pathlib import Path

import numpy as np
import typer
from rich.markup import escape
from rich.table import Table

from mlauvv.cli import app, console
from mlauvv.cli.progress import progress_bar

flight_app = typer.Typer(
    name="flight",
    help="Flight folders: render, inspect, import.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
app.add_typer(flight_app, name="flight")


@flight_app.command("info")
def info_command(
    folder: Path = typer.Argument(..., help="A flight folder (or its flight.toml)."),
) -> None:
    """Check that every frame can be read (fast header check) and summarise the flight."""
    from mlauvv.datasets import load_flight
    from mlauvv.datasets.folder import check_frames

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        flight = load_flight(folder)
    with progress_bar() as bar:
        task = bar.add_task("checking frames", total=len(flight.records))
        sizes = check_frames(flight, progress=lambda i, n: bar.update(task, completed=i))
    console.print(summary_table(flight, sizes))
    labels = Counter(r.label or "(none)" for r in flight.records)
    if any(r.label for r in flight.records):
        lt = Table(title="labels", title_justify="left")
        lt.add_column("label")
        lt.add_column("frames", justify="right")
        for name, count in sorted(labels.items(), key=lambda kv: (-kv[1], kv[0])):
            lt.add_row(name, str(count))
        console.print(lt)
    for w in caught:
        console.print(f"[yellow]warning:[/] {escape(str(w.message))}", highlight=False)
    console.print(f"[green]ok[/]: {len(flight.records)} frames readable")


def summary_table(flight, sizes: list[tuple[int, int]]) -> Table:
    """The rows of ``flight info``: a rich two-column table."""
    from mlauvv.datasets.folder import frame_gsd, poses_outside

    recs = flight.records
    t = Table(title=f"flight {flight.name}", title_justify="left", show_header=False)
    t.add_column("what", style="bold")
    t.add_column("value")
    t.add_row("manifest", str(flight.metadata.get("manifest", "")))
    t.add_row("crs", flight.crs or "(unknown)")
    size_counts = Counter(sizes)
    t.add_row(
        "frames",
        f"{len(recs)}  ("
        + ", ".join(f"{n} x {w}x{h}" for (w, h), n in size_counts.most_common())
        + ")",
    )
    ts = flight.timestamps()
    dt = np.diff(ts)
    t.add_row(
        "duration",
        f"{ts[-1] - ts[0]:.1f} s  (frame interval median {np.median(dt):.2f} s)"
        if len(ts) > 1
        else "single frame",
    )
    cam = recs[0].camera
    t.add_row(
        "camera",
        f"fx {cam.fx:.1f}  fy {cam.fy:.1f}  cx {cam.cx:.1f}  cy {cam.cy:.1f} px at "
        f"{cam.width}x{cam.height}",
    )
    alt = np.array([r.altitude for r in recs])
    t.add_row(
        "altitude AGL",
        f"median {np.median(alt):.1f} m  (range {alt.min():.1f} .. {alt.max():.1f})"
        + _source(flight, "altitude_source"),
    )
    gsd = frame_gsd(flight)
    t.add_row(
        "frame GSD",
        f"median {np.median(gsd):.4f} m/px  (range {gsd.min():.4f} .. {gsd.max():.4f})",
    )
    headings = [r.heading for r in recs if r.heading is not None]
    t.add_row(
        "heading prior",
        f"{len(headings)} of {len(recs)} frames" + _source(flight, "heading_source"),
    )
    pos = flight.positions()
    known = np.all(np.isfinite(pos), axis=1)
    if known.any():
        p = pos[known]
        lo, hi = p.min(axis=0), p.max(axis=0)
        track = float(np.sum(np.hypot(*np.diff(p, axis=0).T))) if len(p) > 1 else 0.0
        t.add_row(
            "extent (poses)",
            f"E {lo[0]:.1f} .. {hi[0]:.1f}, N {lo[1]:.1f} .. {hi[1]:.1f}  "
            f"({hi[0] - lo[0]:.0f} x {hi[1] - lo[1]:.0f} m, track {track:.0f} m)",
        )
        t.add_row("positions", f"{int(known.sum())} of {len(recs)} frames")
    else:
        t.add_row("positions", "none (no ground truth)")
    ref = flight.reference
    if ref is None:
        t.add_row("reference", "none")
    else:
        e0, n0, e1, n1 = ref.extent()
        h, w = ref.shape
        valid = "" if ref.valid is None else f", {100 * ref.valid.mean():.0f} % valid"
        t.add_row("reference", f"{ref.source}  ({w}x{h} px{valid})")
        t.add_row("reference GSD", f"{ref.gsd:.4f} m/px")
        t.add_row(
            "reference extent",
            f"E {e0:.1f} .. {e1:.1f}, N {n0:.1f} .. {n1:.1f}  ({e1 - e0:.0f} x {n1 - n0:.0f} m)",
        )
        outside, with_pos = poses_outside(flight, ref)
        t.add_row("poses inside reference", f"{with_pos - outside} of {with_pos}")
    return t


def _source(flight, key: str) -> str:
    src = flight.metadata.get(key)
    return f"  [dim](source: {src})[/]" if src else ""
