"""``mlauvv flight render``: a synthetic flight, or a flight over any georeferenced orthophoto
(``--world``) with another image as its reference (``--reference``), into a flight folder.

The camera options (altitude, heading-prior error, attitude, motion blur...) drive both
renderers: they are the same fields of ``SyntheticConfig`` and ``OvermapConfig``.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import typer

from mlauvv.cli import console
from mlauvv.cli.flight_cmd import flight_app
from mlauvv.cli.progress import progress_bar


def camera_options(**given) -> dict:
    """Config fields of the options that were given (None = the renderer's default)."""
    names = {
        "altitude": "altitude",
        "heading_error_deg": "heading_prior_std_deg",
        "altitude_bias": "altitude_prior_bias_m",
        "altitude_noise": "altitude_prior_std_m",
        "pitch_deg": "pitch_jitter_deg",
        "roll_deg": "roll_jitter_deg",
        "noise": "noise_std",
        "speed": "speed",
        "interval": "frame_interval",
        "focal": "focal_px",
    }
    out = {names[k]: v for k, v in given.items() if k in names and v is not None}
    if given.get("motion_blur") is not None:
        out["motion_blur_px"] = (0.0, float(given["motion_blur"]))
    if given.get("no_heading"):
        out["heading_prior"] = False
    if given.get("color"):
        out["color"] = True
    return out


@flight_app.command("render")
def render_command(
    out: Path = typer.Option(..., "--out", "-o", help="Folder to write the flight into."),
    world: Path = typer.Option(
        None, "--world", help="Georeferenced orthophoto to fly over (GeoTIFF or world-filed)."
    ),
    reference: Path = typer.Option(
        None,
        "--reference",
        help="With --world: the map the flight gets (the same place on "
        "another date), cropped to the overlap.",
    ),
    seed: int = typer.Option(
        0, "--seed", help="Flight seed (>= 0); for synthetic: the world's too."
    ),
    frames: int | None = typer.Option(None, "--frames", "-n", help="Number of frames."),
    preset: str = typer.Option(
        None, "--preset", "-p", help="Synthetic preset: default, small, straight, lawnmower."
    ),
    trajectory: str = typer.Option(
        None, "--trajectory", help="With --world: lawnmower (default), straight, loop, wander."
    ),
    altitude: float = typer.Option(None, "--altitude", help="True height above ground (m)."),
    gsd: float = typer.Option(None, "--gsd", help="Frame GSD (m/px) at --altitude; sets fx."),
    focal: float = typer.Option(None, "--focal", help="Focal length fx = fy (px)."),
    heading_error_deg: float = typer.Option(
        None, "--heading-error-deg", help="Std (deg) of the heading priors' error."
    ),
    no_heading: bool = typer.Option(False, "--no-heading", help="Write no heading priors."),
    altitude_bias: float = typer.Option(
        None, "--altitude-bias", help="Altitude prior minus truth (m), a barometer offset."
    ),
    altitude_noise: float = typer.Option(
        None, "--altitude-noise", help="Std (m) of the altitude priors' white noise."
    ),
    pitch_deg: float = typer.Option(None, "--pitch-deg", help="Amplitude of the pitch wander."),
    roll_deg: float = typer.Option(None, "--roll-deg", help="Amplitude of the roll wander."),
    motion_blur: float = typer.Option(
        None, "--motion-blur", help="Largest motion-blur length (px) along the travel."
    ),
    noise: float = typer.Option(None, "--noise", help="Sensor noise std (gray levels)."),
    speed: float = typer.Option(None, "--speed", help="Ground speed (m/s)."),
    interval: float = typer.Option(None, "--interval", help="Seconds between frames."),
    color: bool = typer.Option(False, "--color", help="BGR frames (default: gray)."),
    image_format: str = typer.Option("png", "--format", help="Frame image format (png or jpg)."),
    force: bool = typer.Option(False, "--force", help="Replace a flight already in --out."),
) -> None:
    """Render a flight (frames, truth, priors, reference) into a flight folder.

    Without --world: the synthetic world of --seed. With --world and --reference: a seeded
    flight over the first image whose reference is the second (e.g. NAIP 2010 and 2020).
    poses.csv holds the true ground position below the camera and the altitude and heading
    PRIORS (with the errors asked for); truth.csv the true heading, altitude, pitch and roll.
    """
    from mlauvv.datasets.folder import IMAGE_FORMATS
    from mlauvv.datasets.manifest import MANIFEST_NAME
    from mlauvv.errors import ConfigError, DataError

    # Refuse bad options before the slow part rather than after it.
    if image_format.lower().lstrip(".") not in IMAGE_FORMATS:
        raise ConfigError(
            f"unknown image format {image_format!r}; valid: {', '.join(IMAGE_FORMATS)}"
        )
    if (out / MANIFEST_NAME).exists() and not force:
        raise DataError(
            f"{out} already holds a flight ({MANIFEST_NAME}); pass --force to replace it",
            path=out / MANIFEST_NAME,
        )
    if (world is None) != (reference is None):
        raise ConfigError("--world and --reference go together: give both, or neither")
    if gsd is not None and focal is not None:
        raise ConfigError("give --gsd or --focal, not both")
    opts = camera_options(
        altitude=altitude,
        heading_error_deg=heading_error_deg,
        no_heading=no_heading,
        altitude_bias=altitude_bias,
        altitude_noise=altitude_noise,
        pitch_deg=pitch_deg,
        roll_deg=roll_deg,
        motion_blur=motion_blur,
        noise=noise,
        speed=speed,
        interval=interval,
        focal=focal,
        color=color,
    )
    if world is not None:
        from mlauvv.datasets.overmap import render_overmap

        if preset is not None:
            raise ConfigError("--preset is for synthetic flights; --world renders use --trajectory")
        flight = render_overmap(
            world, reference, seed=seed, n_frames=frames, trajectory=trajectory, gsd=gsd, **opts
        )
        what = f"over {world.name}, reference {reference.name}, seed {seed}"
    else:
        from mlauvv.datasets.synthetic import render_flight

        preset = preset or "default"
        if trajectory is not None:
            raise ConfigError("--trajectory is for --world renders; synthetic flights use --preset")
        if gsd is not None:
            alt = opts.get("altitude")
            if alt is None:
                from mlauvv.datasets.synthetic import make_config

                alt = make_config(preset).altitude
            opts["focal_px"] = float(alt) / gsd
        flight = render_flight(seed=seed, n_frames=frames, preset=preset, **opts)
        what = f"preset {preset}, seed {seed}"
        with console.status("painting the world and the reference"):
            _ = flight.reference
    manifest = _write(flight, out, image_format)
    from mlauvv.framework.core.types import LAND_COVER_CLASSES

    labels = Counter(r.label for r in flight.records if r.label)
    tail = ""
    if labels:
        tail = "; labels " + ", ".join(f"{k} {labels.get(k, 0)}" for k in LAND_COVER_CLASSES)
    console.print(
        f"[green]wrote[/] {manifest}: {len(flight.records)} frames, {what}{tail}", highlight=False
    )


def _write(flight, out: Path, image_format: str) -> Path:
    """The flight folder and its truth.csv, staged beside ``out`` and moved in when complete
    (or after a whole frame when interrupted), as every command writes its outputs."""
    import shutil

    from mlauvv.datasets.folder import load_flight, write_flight_folder
    from mlauvv.datasets.manifest import MANIFEST_NAME
    from mlauvv.datasets.synthetic.flight import write_truth_csv
    from mlauvv.framework.core import safeio

    with safeio.claim_outputs([out / MANIFEST_NAME]), safeio.graceful_interrupts():
        stage = safeio.staging_folder(out)
        try:
            with progress_bar() as bar:
                task = bar.add_task("rendering frames", total=len(flight.records))
                write_flight_folder(
                    flight,
                    stage,
                    image_format=image_format,
                    progress=lambda i, n: bar.update(task, completed=i),
                )
            written = len(load_flight(stage / MANIFEST_NAME).records)
            write_truth_csv(flight.truth, stage / "truth.csv", n=written)
        except BaseException:
            shutil.rmtree(stage, ignore_errors=True)
            raise
        sig = safeio.interrupt_signal()
        dest = out
        if sig is not None and (out / MANIFEST_NAME).exists():
            dest = out.with_name(out.name + ".interrupted")
        safeio.move_into(
            stage, dest, stale=["frames/[0-9][0-9][0-9][0-9][0-9][0-9].*"], last=MANIFEST_NAME
        )
        manifest = dest / MANIFEST_NAME
        if sig is not None:
            raise safeio.Interrupted(
                sig,
                f"stopped after {written} of {len(flight.records)} frames; kept flight "
                f"{manifest} ({written} frames, readable)",
            )
    return manifest
