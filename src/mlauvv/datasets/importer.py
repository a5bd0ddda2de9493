"""``mlauvv flight import``: write a ``flight.toml`` (and its poses CSV) for existing data.

Nothing is copied: the manifest points at the frames and the reference where they are. What is
detected in the folder (options override each part):

* **frames**: the directory (the folder itself or a sub-folder, two levels deep) holding the
  most images, leaving out georeferenced images;
* **poses**: the CSV whose file-name column matches the most frames and which gives positions
  as UTM easting/northing or as latitude/longitude (see :mod:`.sources` for the column names);
  without one, the frames' EXIF GPS. Latitude/longitude become UTM of the reference's zone, or
  of the zone the flight lies in;
* **reference**: an image with a world file, or a GeoTIFF (the GeoTIFF first: it carries its
  CRS and no-data mask);
* **camera**: focal length from the data (CSV or EXIF) and sensor size from a table of common
  models, else a documented default (:data:`.sources.DEFAULT_FOCAL_MM`) with a warning;
* **altitude above ground**: ``--altitude``, else a relative-altitude column (height above the
  take-off point), else the GPS altitude minus a ground elevation calibrated from image motion
  (:func:`.track.measure_pair_motion`: the GPS baseline over the image motion gives the GSD);
* **headings**: a yaw column, else the GPS track's direction of travel corrected by image
  motion for the camera's mounting and crab angle. The manifest's ``[poses] heading_source``
  and ``altitude_source`` say which.

Every guess is recorded under ``[metadata]`` and every fallback raises a
:class:`FlightImportWarning`. The written flight is loaded once to validate it; if that fails
the written files are removed and the error propagates.
"""

from __future__ import annotations

import glob as globlib
import math
import os
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

import numpy as np

from mlauvv.datasets import tomlw
from mlauvv.datasets.manifest import FORMAT, MANIFEST_NAME, VERSION
from mlauvv.datasets.poses import write_poses_csv
from mlauvv.datasets.sources import (
    SourcePose,
    find_pose_source,
    guess_camera,
    user_path,
    walk,
)
from mlauvv.datasets.track import (
    altitude_prior,
    chain_headings,
    heading_prior,
    measure_pair_motion,
)
from mlauvv.errors import DataError, GeoreferenceError, InputError, MlauvvError
from mlauvv.framework.core.geo import check_crs, from_wgs84, known_crs, utm_epsg, utm_zone
from mlauvv.framework.core.georef import find_world_file
from mlauvv.framework.core.imageio import IMAGE_SUFFIXES, image_size
from mlauvv.framework.core.times import datetimes_to_seconds, numeric_unit
from mlauvv.framework.core.types import Flight, ReferenceMap


class FlightImportWarning(UserWarning):
    """Import had to guess or fall back (camera default, uncorrected headings, dropped frames)."""


@dataclass
class ImportResult:
    """What :func:`import_flight` wrote and found."""

    manifest: Path
    poses_csv: Path
    flight: Flight
    notes: dict[str, str] = field(default_factory=dict)
    """What came from where (also in the manifest's ``[metadata]``)."""
    warnings: list[str] = field(default_factory=list)


def import_flight(
    folder: str | Path,
    *,
    out: str | Path | None = None,
    frames: str | None = None,
    poses: str | Path | None = None,
    reference: str | Path | None = None,
    crs: str | None = None,
    focal_mm: float | None = None,
    sensor_mm: tuple[float, float | None] | None = None,
    altitude: float | None = None,
    interval: float | None = None,
    calibrate_pairs: int = 48,
    chain: bool = False,
    relative: bool = False,
    force: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> ImportResult:
    """Detect the layout of ``folder`` and write a manifest for it (see the module docstring).

    ``out``: the manifest to write (a ``.toml`` path, or a directory to hold ``flight.toml``);
    default ``folder/flight.toml``. ``frames`` is a glob relative to ``folder``; ``poses`` and
    ``reference`` are paths (relative to ``folder`` or to the working directory). ``sensor_mm``
    is ``(width, height)``, height None = from the frames' aspect. ``interval`` spaces the frames
    evenly in time instead of using the data's timestamps. ``calibrate_pairs``: frame pairs
    registered to calibrate altitude/heading from image motion (0 = never). ``chain``: register
    every consecutive pair instead and carry headings through them (:func:`.track.chain_headings`;
    slower, better at a fixed wing's turns). ``relative``: write data paths outside the
    manifest's folder relative to it (with ``..``) instead of absolute.
    """
    root = Path(folder).expanduser()
    if not root.is_dir():
        raise DataError(f"flight import: {root} is not a folder", path=root)
    manifest = _manifest_path(root, out)
    poses_out = manifest.with_name(manifest.stem + "_poses.csv")
    where = manifest.parent
    if where.is_dir() and not where.stat().st_mode & 0o222:
        # A read-only folder (the data's, say): its permissions mean "do not write here", even
        # for a user (root) whom the OS would let through.
        raise DataError(
            f"{where} is read-only; write the manifest elsewhere with --out", path=where
        )
    for p in (manifest, poses_out):
        if p.exists() and not force:
            raise DataError(f"{p} already exists; pass --force to overwrite it", path=p)
    if crs is not None and not crs.upper().startswith("EPSG:"):
        raise InputError(f"--crs must look like EPSG:32617, got {crs!r}")
    if crs is not None:
        check_crs(crs, where=f"--crs {crs!r}")
    said: list[str] = []

    def warn(msg: str) -> None:
        said.append(msg)
        warnings.warn(msg, FlightImportWarning, stacklevel=3)

    notes: dict[str, str] = {"imported_from": str(root.resolve())}
    ref_path, ref = _find_reference(root, reference, notes)
    frame_paths = _find_frames(root, frames, exclude={ref_path} if ref_path else set(), warn=warn)
    rows, pose_source = find_pose_source(root, poses, frame_paths, skip={poses_out}, warn=warn)
    notes["pose_source"] = pose_source
    frame_paths, rows = _pair_rows(frame_paths, rows, warn)
    times, order = _times(rows, interval, notes, warn)
    frame_paths = [frame_paths[i] for i in order]
    rows = [rows[i] for i in order]
    crs = crs or (ref.crs if ref is not None else None)
    positions, crs = _positions(rows, crs, notes, warn)
    sizes = [image_size(p) for p in frame_paths]
    cam = guess_camera(rows, sizes[0], focal_mm=focal_mm, sensor_mm=sensor_mm)
    notes["camera_source"] = cam.source
    if cam.defaulted:
        missing = " and ".join(cam.defaulted)
        model = f" (model {cam.model})" if cam.model else ""
        warn(
            f"camera {missing} unknown{model}: assuming {cam.focal_mm:g} mm on a "
            f"{cam.sensor_width_mm:g} mm wide sensor; pass --focal-mm and --sensor-mm"
        )
    motion = []
    known = np.all(np.isfinite(positions), axis=1)
    if (calibrate_pairs > 0 or chain) and known.sum() >= 2:
        wanted = len(frame_paths) if chain else calibrate_pairs
        motion = measure_pair_motion(frame_paths, positions, max_pairs=wanted, progress=progress)
    where = [r.where for r in rows]
    if altitude is not None:
        if not (math.isfinite(altitude) and altitude > 0):
            raise InputError(f"--altitude must be a positive number of metres, got {altitude}")
        alt, alt_source = np.full(len(rows), float(altitude)), "--altitude option (constant)"
    else:
        alt, alt_source = altitude_prior(
            [r.rel_alt for r in rows],
            [r.gps_alt for r in rows],
            motion,
            cam.focal_px(*sizes[0]),
            where=where,
        )
    yaw_label = f"{rows[0].yaw_column or 'yaw'} of the data"
    headings, heading_source, corr = heading_prior(
        [r.yaw for r in rows], yaw_label, positions, motion
    )
    if heading_source is not None and corr is None:
        why = "--calibrate-pairs 0" if calibrate_pairs <= 0 else "no frame pair could be registered"
        warn(f"headings are the {heading_source}: {why}")
    elif corr is not None and rows[0].yaw is not None and corr.quarter_turns.any():
        warn(
            f"image motion disagrees with {yaw_label} by quarter turns on "
            f"{int(np.count_nonzero(corr.quarter_turns))} frame(s); headings are corrected"
        )
    if chain and corr is not None:
        headings, chained = chain_headings(headings, motion)
        heading_source += f"; chained through image rotation on {chained} frames"

    base = manifest.parent
    doc: dict = {
        "format": FORMAT,
        "version": VERSION,
        "name": root.resolve().name,
        "crs": crs,
        "frames": _frames_table(frame_paths, base, relative),
        "poses": {
            "csv": poses_out.name,
            "heading_source": heading_source,
            "altitude_source": alt_source,
        },
        "camera": {
            "focal_mm": cam.focal_mm,
            "sensor_width_mm": cam.sensor_width_mm,
            "sensor_height_mm": cam.sensor_height_mm,
            "model": cam.model,
        },
    }
    if len(set(sizes)) == 1:
        doc["frames"]["width"], doc["frames"]["height"] = sizes[0]
    else:
        warn(f"frames have {len(set(sizes))} sizes; the camera is scaled to each frame's size")
    if ref_path is not None:
        doc["reference"] = {"image": _rel(ref_path, base, relative), "crs": crs}
    doc["metadata"] = {"importer": "mlauvv flight import", **notes}
    listed = doc["frames"].get("files")
    table = [
        {
            "file": p.name if listed is None else listed[k],
            "time": float(t),
            "easting": float(e) if np.isfinite(e) else None,
            "northing": float(n) if np.isfinite(n) else None,
            "altitude": round(float(a), 3),
            "heading": None if h is None or not np.isfinite(h) else round(float(h), 3),
            "label": r.label,
        }
        for k, (p, r, t, (e, n), a, h) in enumerate(
            zip(frame_paths, rows, times, positions, alt, headings, strict=True)
        )
    ]
    flight = write_checked_manifest(manifest, doc, poses_out, table, warn)
    notes["heading_source"] = heading_source or "none"
    notes["altitude_source"] = alt_source
    return ImportResult(manifest, poses_out, flight, notes, said)


def write_checked_manifest(
    manifest: Path, doc: dict, poses_out: Path, table: list, warn: Callable[[str], None]
) -> Flight:
    """Write the manifest and its poses, then load them back as a user would; a flight that
    does not load leaves neither file behind. The loader's warnings go through ``warn``."""
    try:
        manifest.parent.mkdir(parents=True, exist_ok=True)
        write_poses_csv(poses_out, table)
        manifest.write_text(tomlw.dumps(doc), encoding="utf-8")
    except OSError as exc:  # e.g. a read-only data folder
        raise DataError(
            f"cannot write {manifest}: {exc.strerror or exc}; write it elsewhere with --out",
            path=manifest,
        ) from exc
    try:
        from mlauvv.datasets.folder import load_flight

        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            flight = load_flight(manifest)
        for w in caught:
            warn(str(w.message))
    except MlauvvError:
        manifest.unlink(missing_ok=True)
        poses_out.unlink(missing_ok=True)
        raise
    return flight


def _manifest_path(root: Path, out: str | Path | None) -> Path:
    if out is None:
        return root / MANIFEST_NAME
    p = Path(out).expanduser()
    return p if p.suffix.lower() == ".toml" else p / MANIFEST_NAME


def _rel(p: Path, base: Path, relative: bool = False) -> str:
    # Relative inside the manifest's folder (the folder can move); elsewhere absolute, or with
    # ".." when asked (manifest and data move together, e.g. repo beside ../shared/data).
    # Symlinks are kept (not resolved): a folder of links to the data is still relative.
    p, base = Path(os.path.abspath(p)), Path(os.path.abspath(base))
    try:
        return p.relative_to(base).as_posix()
    except ValueError:
        return Path(os.path.relpath(p, base)).as_posix() if relative else p.as_posix()


def _is_geotiff(p: Path) -> bool:
    if p.suffix.lower() not in (".tif", ".tiff"):
        return False
    import tifffile

    try:
        with tifffile.TiffFile(p) as tif:
            tags = tif.pages[0].tags
            return any(code in tags for code in (33550, 33922, 34264))
    except Exception:  # not a TIFF tifffile can open: not a reference
        return False


def _find_reference(root: Path, given, notes) -> tuple[Path | None, ReferenceMap | None]:
    if given is not None:
        p = user_path(root, given, "reference image")
        return p, ReferenceMap.from_file(p)  # raises GeoreferenceError naming p if it has none
    geotiffs = [p for p in walk(root, (".tif", ".tiff")) if _is_geotiff(p)]
    world = [p for p in walk(root, IMAGE_SUFFIXES) if find_world_file(p) is not None]
    found = geotiffs + [p for p in world if p not in geotiffs]
    if not found:
        return None, None
    if len(found) > 1:  # often one mosaic in two formats; --reference picks another
        others = ", ".join(p.relative_to(root).as_posix() for p in found[1:])
        notes["reference_choice"] = f"first of several found (also: {others})"
    return found[0], ReferenceMap.from_file(found[0])


def _find_frames(root: Path, pattern: str | None, exclude: set[Path], warn) -> list[Path]:
    from mlauvv.datasets.folder import not_a_file, refuse_odd_entries

    if pattern is not None:
        found = sorted(Path(p) for p in globlib.glob(globlib.escape(str(root)) + "/" + pattern))
        if not found:
            raise DataError(f"--frames {pattern!r} matches no file in {root}", path=root)
        refuse_odd_entries(found, where=f"--frames {pattern!r} in {root}", path=root)
        # The reference (and anything else georeferenced) is never a frame, nor is a file that
        # is no image at all (its world file, the GPS CSV, the manifest under a glob of "*").
        ex = {x.resolve() for x in exclude}
        refs = [p for p in found if p.resolve() in ex or find_world_file(p) or _is_geotiff(p)]
        other = [p for p in found if p.suffix.lower() not in IMAGE_SUFFIXES and p not in refs]
        paths = [p for p in found if p not in refs and p not in other]
        if not paths:
            what = "the reference image" if refs else "no image file"
            names = ", ".join(p.name for p in (refs or other)[:3])
            raise DataError(
                f"--frames {pattern!r} matches only {what} ({names}) in {root}; name the frames",
                path=root,
            )
        if refs:
            warn(f"--frames {pattern!r}: left out the georeferenced image(s) "
                 f"{', '.join(p.name for p in refs[:3])} (a reference, not a frame)")  # fmt: skip
        if other:
            warn(f"--frames {pattern!r}: left out {len(other)} file(s) that are not images: "
                 f"{', '.join(p.name for p in other[:3])}")  # fmt: skip
        return paths
    by_dir: dict[Path, list[Path]] = {}
    for p in walk(root, IMAGE_SUFFIXES):
        if p in exclude or find_world_file(p) is not None or _is_geotiff(p):
            continue
        by_dir.setdefault(p.parent, []).append(p)
    if not by_dir:
        raise DataError(
            f"no frames found in {root} (images {', '.join(IMAGE_SUFFIXES)} up to two folders "
            "deep); name them with --frames GLOB",
            path=root,
        )
    best = max(sorted(by_dir), key=lambda d: len(by_dir[d]))
    for q in sorted(best.iterdir()):  # found by walking, not named: say what is left out
        why = not_a_file(q) if q.suffix.lower() in IMAGE_SUFFIXES else None
        if why is not None:
            warn(f"{q} is {why}, not a frame; left out")
    return by_dir[best]


def _pair_rows(frame_paths, rows, warn) -> tuple[list[Path], list[SourcePose]]:
    by_name: dict[str, SourcePose] = {}
    for r in rows:
        name = Path(r.file.replace("\\", "/")).name
        if name in by_name:
            raise DataError(f"{r.where}: frame {name} already has a row ({by_name[name].where})")
        by_name[name] = r
    kept = [p for p in frame_paths if p.name in by_name]
    dropped = [p.name for p in frame_paths if p.name not in by_name]
    unused = len(by_name) - len(kept)
    if not kept:
        eg = ", ".join(sorted(by_name)[:2])
        raise DataError(
            f"{rows[0].where.split(' line ')[0]}: no row names a frame of "
            f"{frame_paths[0].parent} (rows name e.g. {eg}; frames are e.g. "
            f"{', '.join(p.name for p in frame_paths[:2])}); check the file-name column"
        )
    if dropped:
        warn(f"{len(dropped)} frame(s) have no pose row and are left out: {', '.join(dropped[:5])}")
    if unused:
        warn(f"{unused} pose row(s) name no frame found and are ignored")
    return kept, [by_name[p.name] for p in kept]


def _times(rows, interval, notes, warn) -> tuple[np.ndarray, list[int]]:
    n = len(rows)
    if interval is not None:
        if not (math.isfinite(interval) and interval > 0):
            raise InputError(f"--interval must be a positive number of seconds, got {interval}")
        notes["time_source"] = f"frames spaced {interval:g} s apart (--interval)"
        return np.arange(n) * float(interval), list(range(n))
    given = [r.time for r in rows]
    if all(t is None for t in given):
        warn("the data has no timestamps: frames are spaced 1 s apart (set --interval)")
        notes["time_source"] = "none in the data: frames spaced 1 s apart"
        return np.arange(n, dtype=float), list(range(n))
    missing = [r for r in rows if r.time is None]
    if missing:
        raise DataError(f"{missing[0].where}: no timestamp while other frames have one")
    where = [r.where for r in rows]
    if all(isinstance(t, datetime) for t in given):
        # All with a zone (UTC) or all without (the camera's clock); a mix is refused.
        absolute = np.array(datetimes_to_seconds(given, where="timestamps", rows=where))
        first = int(np.argmin(absolute))
        secs = absolute - absolute[first]
        notes["time_origin"] = given[first].isoformat()
    elif all(isinstance(t, float) for t in given):
        scale, unit = numeric_unit(given, where=f"{where[0]}: timestamps")
        secs = np.array(given, dtype=float) * scale
        if unit != "s":
            notes["time_unit"] = f"{unit} since 1970 (told by magnitude), converted to seconds"
    else:
        raise DataError(f"{rows[0].where}: timestamps mix dates and plain seconds")
    order = sorted(range(n), key=lambda i: (secs[i], i))  # capture order, not name order
    s = secs[order]
    same = [i for i in range(1, n) if s[i] <= s[i - 1]]
    if same:
        a, b = rows[order[same[0] - 1]], rows[order[same[0]]]
        raise DataError(
            f"{a.where} and {b.where}: frames {a.file} and {b.file} share the timestamp "
            f"{s[same[0]]:g} s ({len(same)} such pair(s)); space the frames with --interval"
        )
    notes["time_source"] = "timestamps of the data, seconds since the first frame"
    return s, order


def _positions(rows, crs, notes, warn) -> tuple[np.ndarray, str | None]:
    n = len(rows)
    pos = np.full((n, 2), np.nan)
    epsgs = {r.epsg for r in rows if r.epsg and r.easting is not None}
    target = crs or (next(iter(epsgs)) if len(epsgs) == 1 else None)
    has_ll = [i for i, r in enumerate(rows) if r.lat is not None and r.lon is not None]
    if target is None and has_ll and not any(r.easting is not None for r in rows):
        lat = float(np.median([rows[i].lat for i in has_ll]))
        lon = float(np.median([rows[i].lon for i in has_ll]))
        try:
            target = utm_epsg(utm_zone(lat, lon), lat >= 0)
        except InputError as exc:  # beyond UTM's latitudes (the poles); name the data
            raise GeoreferenceError(
                f"{rows[has_ll[0]].where} and the other rows: median latitude {lat:g}, longitude "
                f"{lon:g}: {exc}; pass "
                "--crs with a projection for it"
            ) from None
    convertible = known_crs(target)
    used = set()
    for i, r in enumerate(rows):
        same_crs = r.epsg is None or target is None or r.epsg == target
        if r.easting is not None and r.northing is not None and same_crs:
            pos[i] = (r.easting, r.northing)
            used.add("easting/northing")
        elif r.lat is not None and r.lon is not None:
            if not convertible:
                raise GeoreferenceError(
                    f"{r.where}: cannot convert latitude/longitude to {target}: not a map "
                    "projection PROJ knows (e.g. EPSG:32617, EPSG:26914); pass --crs"
                )
            try:
                e, nn = from_wgs84(str(target), r.lat, r.lon)
            except InputError as exc:  # outside the projection's domain
                raise GeoreferenceError(f"{r.where}: {exc}") from None
            pos[i] = (float(e), float(nn))
            used.add(f"latitude/longitude converted to {target}")
        elif r.easting is not None:
            raise GeoreferenceError(
                f"{r.where}: position is in {r.epsg} but the flight is in {target}, and the row "
                "has no latitude/longitude to convert"
            )
    if target is None and np.isfinite(pos).any():
        warn("the coordinate system of the positions is unknown; pass --crs EPSG:...")
    notes["positions"] = ", ".join(sorted(used)) or "none"
    return pos, target


def _frames_table(paths: list[Path], base: Path, relative: bool) -> dict:
    d = paths[0].parent
    suffixes = {p.suffix for p in paths}
    if all(p.parent == d for p in paths) and len(suffixes) == 1:
        rel = _rel(d, base, relative)
        prefix = "" if rel == "." else globlib.escape(rel) + "/"
        suffix = suffixes.pop()
        pattern = prefix + "*" + suffix
        # Globbed in the frames' folder itself: the manifest's folder may not exist yet.
        matched = sorted(globlib.glob(globlib.escape(str(d)) + "/*" + suffix), key=os.path.normpath)
        # The glob must give these frames, in this (capture) order.
        if [os.path.normpath(p) for p in matched] == [os.path.normpath(p) for p in paths]:
            return {"glob": pattern}
    return {"files": [_rel(p, base, relative) for p in paths]}
