"""``mlauvv export RUN.mcap --format geojson|gpx|kml|csv --out FILE``: tracks for GIS tools."""

from __future__ import annotations

from pathlib import Path

import typer

from mlauvv.cli import app, console
from mlauvv.errors import ConfigError


@app.command("export")
def export_command(
    run_path: Path = typer.Argument(..., metavar="RUN.mcap", help="A run written by 'mlauvv fly'."),
    out: Path = typer.Option(..., "--out", "-o", help="File to write."),
    fmt: str = typer.Option(
        None, "--format", "-f", help="geojson, gpx, kml or csv (default: from --out's suffix)."
    ),
    crs: str = typer.Option(None, "--crs", help="CRS of the run's metres, if it names none."),
    ellipse_every: int = typer.Option(
        1, "--ellipse-every", help="95 % ellipse polygon every N frames (GeoJSON, KML; 0: none)."
    ),
) -> None:
    """Write a run's truth, VO, CV-fix and fused tracks (with 95 % ellipses) in WGS84."""
    from mlauvv.framework.navigation.export import FORMATS, export_tracks, run_tracks
    from mlauvv.framework.runlog.reader import read_run

    if fmt is None:
        by_suffix = {v: k for k, v in FORMATS.items()} | {".json": "geojson"}
        fmt = by_suffix.get(out.suffix.lower())
        if fmt is None:
            raise ConfigError(
                f"export: cannot tell the format from {out.name!r}; pass --format "
                f"({', '.join(FORMATS)})"
            )
    fmt = fmt.lower()
    if fmt not in FORMATS:
        raise ConfigError(f"export: --format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    run = read_run(run_path)
    tracks = run_tracks(run, crs=crs)
    export_tracks(tracks, fmt, out, ellipse_every=ellipse_every)
    n_fix = sum(1 for v in tracks.lonlat["fix"] if v[0] == v[0])
    console.print(
        f"{run_path}: {len(run)} frames ({n_fix} CV fixes) in {tracks.crs} -> {fmt} {out}",
        highlight=False,
        soft_wrap=True,
    )
