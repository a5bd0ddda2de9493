"""``mlauvv flight import DIR|BAG``: write a flight manifest for existing data (nothing is copied).

DIR is a folder of frames (with a GPS CSV or EXIF GPS); BAG is a ROS 2 bag (rosbag2 folder,
``.mcap`` or ``.db3``) or a ROS 1 ``.bag``, whose frames then stream from the bag.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import typer
from rich.markup import escape

from mlauvv.cli import console
from mlauvv.cli.flight_cmd import flight_app
from mlauvv.cli.progress import progress_bar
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
        ...,
        metavar="DIR|BAG",
        help="Folder holding the frames (and GPS CSV, reference), or a ROS bag.",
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
    image_topic: str = typer.Option(None, "--image-topic", help="ROS bag: camera topic."),
    gnss_topic: str = typer.Option(None, "--gnss-topic", help="ROS bag: NavSatFix topic."),
    info_topic: str = typer.Option(None, "--camera-info-topic", help="ROS bag: CameraInfo topic."),
    attitude_topic: str = typer.Option(
        None, "--attitude-topic", help="ROS bag: orientation topic (QuaternionStamped, Imu, ...)."
    ),
    ground_elevation: float = typer.Option(
        None,
        "--ground-elevation",
        help="ROS bag: ground height in the GNSS altitude's datum; altitude above ground = "
        "fix altitude minus this (else give --altitude).",
    ),
) -> None:
    """Detect frames, GPS (CSV or EXIF), reference and camera in DIR, or the topics of a ROS
    bag; write its flight.toml."""
    from mlauvv.cli.flight_cmd import summary_table
    from mlauvv.datasets.folder import check_frames
    from mlauvv.datasets.importer import FlightImportWarning, import_flight
    from mlauvv.datasets.rosbag import bag_kind

    sensor = parse_sensor(sensor_mm)
    if bag_kind(folder) is not None:
        folder_only = {"--frames": frames, "--poses": poses, "--interval": interval}
        given = [k for k, v in folder_only.items() if v is not None] + (
            ["--chain-headings"] if chain else []
        )
        if given:
            raise InputError(f"{', '.join(given)}: for folders of frames; {folder} is a ROS bag")
        topics = {"image": image_topic, "gnss": gnss_topic, "info": info_topic,
                  "attitude": attitude_topic}  # fmt: skip
        _import_bag(folder, out, topics, reference, crs, altitude, ground_elevation,
                    focal_mm, sensor, force)  # fmt: skip
        return
    if any(v is not None for v in (image_topic, gnss_topic, info_topic, attitude_topic)):
        raise InputError(f"--*-topic options apply to ROS bags; {folder} is not one")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FlightImportWarning)  # printed below from the result
        with progress_bar() as bar:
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


def _import_bag(bag, out, topics, reference, crs, altitude, ground, focal_mm, sensor, force):
    from rich.table import Table

    from mlauvv.cli.flight_cmd import summary_table
    from mlauvv.datasets.importer import FlightImportWarning
    from mlauvv.datasets.rosbag_import import import_bag

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FlightImportWarning)  # printed below from the result
        with progress_bar() as bar:
            task = bar.add_task("reading the bag", total=None)
            result, found, chosen = import_bag(
                bag, out=out, topics=topics, reference=reference, crs=crs, altitude=altitude,
                ground_elevation=ground, focal_mm=focal_mm,
                sensor_mm=sensor, force=force,
                progress=lambda i, n: bar.update(task, completed=i, total=n),
            )  # fmt: skip
    used = {v: k for k, v in chosen.items() if v}
    t = Table(title=f"topics in {bag}", title_justify="left")
    for col in ("topic", "type", "messages", "used as"):
        t.add_column(col, justify="right" if col == "messages" else "left")
    for tp in found:
        t.add_row(tp.name, tp.msgtype, str(tp.count), used.get(tp.name, "-"))
    console.print(t)
    console.print(f"wrote [bold]{result.manifest}[/] and {result.poses_csv.name}", highlight=False)
    for key, value in result.notes.items():
        console.print(f"  {key}: {value}", highlight=False)
    console.print(
        summary_table(
            result.flight, [(r.camera.width, r.camera.height) for r in result.flight.records]
        )
    )
    for msg in result.warnings:
        console.print(f"[yellow]warning:[/] {escape(str(msg))}", highlight=False)
    if result.flight.reference is None:
        console.print(
            "note: a ROS bag has no reference map; add one with --reference IMAGE (a GeoTIFF or "
            "an image with a world file) before 'mlauvv fly'",
            highlight=False,
        )
