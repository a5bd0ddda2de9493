"""``mlauvv flight import DIR``: write a flight manifest for existing data (nothing is copied)."""

from __future__ import annotations

import warnings
from pathlib import Path

import typer
from rich.markup import escape

from mlauvv.cli import console
from mlauvv.cli.flight_cmd import _progress, flight_app
from mlauvv.errors import InputError


def parse_sensor(text: str | None) -> tuple[float, float | None] | None:
    """``"6.17x4.55"`` -> ``(6.17, 4.55)``; ``"6.17"`` -> ``(6.17, None)`` (height from aspect)."""
    if text is None:
        return None
    parts = text.lower().replace("*", "x").split("x")
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        vals = []
    if len(vals) not in (1, 2) or not all(v > 0 for v in vals):
        raise InputError(f"--sensor-mm must be WIDTHxHEIGHT or WIDTH in mm, got {text!r}")
    return vals[0], vals[1] if len(vals) == 2 else None


@flight_app.command("import")
def import_command(
    folder: Path = typer.Argument(
        ..., metavar="DIR", help="Folder holding the frames (and GPS CSV, reference)."
    ),
    out: Path = typer.Option(
        None,
        "--out",
        "-o",
        help="Manifest to write (.toml, or a folder for flight.toml); default DIR/flight.toml.",
    ),
    frames: str = typer.Option(None, "--frames", help="Frames glob relative to DIR."),
    poses: Path = typer.Option(None, "--poses", help="CSV with file names and positions."),
    reference: Path = typer.Option(
        None, "--reference", help="Reference image with a world file, or a GeoTIFF."
    ),
    crs: str = typer.Option(None, "--crs", help="Map CRS, e.g. EPSG:32617 (WGS84 / UTM)."),
    focal_mm: float = typer.Option(None, "--focal-mm", help="Camera focal length (mm)."),
    sensor_mm: str = typer.Option(
        None, "--sensor-mm", help="Sensor size WIDTHxHEIGHT (mm), or WIDTH (height from aspect)."
    ),
    altitude: float = typer.Option(
        None, "--altitude", help="Height above ground (m) for every frame."
    ),
    interval: float = typer.Option(
        None, "--interval", help="Space frames this many seconds apart (ignore timestamps)."
    ),
    calibrate_pairs: int = typer.Option(
        48,
        "--calibrate-pairs",
        help="Frame pairs registered to calibrate altitude/heading from image motion (0: none).",
    ),
    chain: bool = typer.Option(
        False,
        "--chain-headings",
        help="Register every consecutive pair and carry headings through their rotation "
        "(slower; better at a fixed wing's turns).",
    ),
    relative: bool = typer.Option(
        False, "--relative", help="With --out: data paths relative to the manifest (with ..)."
    ),
    force: bool = typer.Option(False, "--force", help="Overwrite an existing manifest."),
) -> None:
    """Detect frames, GPS (CSV or EXIF), reference and camera in DIR; write its flight.toml."""
    from mlauvv.cli.flight_cmd import summary_table
    from mlauvv.datasets.folder import check_frames
    from mlauvv.datasets.importer import FlightImportWarning, import_flight

    sensor = parse_sensor(sensor_mm)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FlightImportWarning)  # printed below from the result
        with _progress() as bar:
            task = bar.add_task("calibrating from image motion", total=None)
            result = import_flight(
                folder,
                out=out,
                frames=frames,
                poses=poses,
                reference=reference,
                crs=crs,
                focal_mm=focal_mm,
                sensor_mm=sensor,
                altitude=altitude,
                interval=interval,
                calibrate_pairs=calibrate_pairs,
                chain=chain,
                relative=relative,
                force=force,
                progress=lambda i, n: bar.update(task, completed=i, total=n),
            )
    console.print(f"wrote [bold]{result.manifest}[/] and {result.poses_csv.name}", highlight=False)
    for key, value in result.notes.items():
        console.print(f"  {key}: {value}", highlight=False)
    console.print(summary_table(result.flight, check_frames(result.flight)))
    for msg in result.warnings:
        console.print(f"[yellow]warning:[/] {escape(str(msg))}", highlight=False)
