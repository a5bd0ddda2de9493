"""Flight folders: read (:func:`load_flight`) and write (:func:`write_flight_folder`).

A flight folder is a directory with a ``flight.toml`` manifest (see :mod:`.manifest` for the
keys and README.md for the format), a poses CSV (see :mod:`.poses`), the frame images and
optionally a georeferenced reference image. Paths in the manifest are relative to the folder,
or absolute (``mlauvv flight import --out`` points a manifest at read-only data elsewhere).

Loading validates everything that is cheap to check (manifest, poses, that every frame file
exists, reference and its georeference) and reads pixels lazily: a frame's image is decoded on
access, and a frame that is corrupt or of another size than the manifest says raises
:class:`ImageReadError` naming the file then. :func:`check_frames` reads every frame's header
(fast) to find such frames up front; ``mlauvv flight info`` runs it.

Frame sizes: with ``[frames] width/height`` every frame must have that size. Without them each
frame's size is read from its header at load time and the camera is scaled to it, which
assumes every frame covers the full sensor (true for resized frames, not for crops).
"""

from __future__ import annotations

import glob as globlib
import warnings
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

from mlauvv.datasets import tomlw
from mlauvv.datasets.manifest import FORMAT, MANIFEST_NAME, VERSION, Manifest, read_manifest
from mlauvv.datasets.poses import PoseRow, check_monotonic, read_poses_csv, write_poses_csv
from mlauvv.errors import ConfigError, DataError, GeoreferenceError, ImageReadError, InputError
from mlauvv.framework.core.georef import north_up
from mlauvv.framework.core.imageio import image_size, read_image
from mlauvv.framework.core.safeio import interrupt_signal
from mlauvv.framework.core.types import CameraIntrinsics, Flight, FrameRecord, ReferenceMap


class PosesOutsideReferenceWarning(UserWarning):
    """Some ground-truth positions fall outside the reference map (or on its no-data area)."""


def load_flight(path: str | Path) -> Flight:
    """Load the flight folder (or manifest file) ``path`` as a lazy :class:`Flight`.

    Raises :class:`DataError` (or a subclass) naming the culprit for any inconsistency, and
    warns with :class:`PosesOutsideReferenceWarning` when positions fall outside the reference.
    """
    m = read_manifest(path)
    csv_path = m.resolve(m.poses_csv)
    if m.frames_bag is not None:  # frames stream from a ROS bag (see .rosbag_flight)
        from mlauvv.datasets.rosbag_flight import bag_records

        rows, frame_paths, bag_frames = bag_records(m)
        loader = _checked(bag_frames)
        names = [r.name or str(i) for i, r in enumerate(rows)]
        cameras = _cameras(m, [None] * len(rows))
    else:
        frame_paths = _frame_paths(m)
        rows = _match_poses(m, frame_paths)
        names = [r.name or fp.stem for r, fp in zip(rows, frame_paths, strict=True)]
        cameras = _cameras(m, frame_paths)
        loader = _make_loader(gray=m.gray)
    check_monotonic(rows, names, path=csv_path)
    records = [
        FrameRecord(
            index=i,
            timestamp=r.time,
            camera=cam,
            altitude=r.altitude,
            heading=r.heading,
            position=r.position,
            label=r.label,
            name=name,
            source=str(fp),
        )
        for i, (r, fp, cam, name) in enumerate(zip(rows, frame_paths, cameras, names, strict=True))
    ]
    reference = _reference(m)
    crs = m.crs
    if reference is not None and reference.crs and crs and reference.crs != crs:
        raise GeoreferenceError(
            f"manifest {m.path}: flight crs {crs} differs from the reference's {reference.crs}",
            path=m.path,
        )
    flight = Flight(
        records,
        loader,
        reference,
        name=m.name,
        crs=crs,
        metadata=_metadata(m),
    )
    if reference is not None:
        check_footprints(flight, reference, where=f"flight {m.path}")
        _warn_outside(flight, reference)
    return flight


def check_footprints(flight: Flight, reference: ReferenceMap, *, where: str) -> None:
    """Refuse frames that, warped to the reference's resolution, would be absurdly large.

    A frame's side at the reference's ground sampling distance is what matching allocates; an
    altitude or focal length off by orders of magnitude makes it gigabytes.
    """
    from mlauvv.framework.core.validate import MAX_FRAME_SIDE_AT_REFERENCE_PX as cap

    a, d, b, e = reference.transform[:4]
    ref_gsd = float(np.sqrt(abs(a * e - b * d)))
    if not (np.isfinite(ref_gsd) and ref_gsd > 0):
        return
    for r in flight.records:
        side = max(r.camera.width, r.camera.height) * r.camera.gsd(r.altitude) / ref_gsd
        if not side <= cap:
            raise DataError(
                f"{where}: frame {r.name or r.index} at {r.altitude:g} m with fx {r.camera.fx:g} "
                f"px covers {side:.0f} reference pixels a side ({ref_gsd:g} m each), more than "
                f"{cap}; check its altitude, the camera and the reference's resolution"
            )


def flight_files(flight: Flight) -> list[Path]:
    """Every file ``flight`` is read from: manifest, poses, frames, reference, world file, mask.

    Outputs of a command are checked against these so that no run writes over its own inputs.
    """
    files = [Path(r.source) for r in flight.records if r.source]
    ref = flight.reference
    if ref is not None and ref.source:
        from mlauvv.framework.core.georef import find_world_file

        rp = Path(ref.source)
        files.append(rp)
        wf = find_world_file(rp)
        if wf is not None:
            files.append(wf)
    manifest = (flight.metadata or {}).get("manifest")
    if manifest:
        files.append(Path(manifest))
        try:
            m = read_manifest(manifest)
        except DataError:
            return files
        files.append(m.resolve(m.poses_csv))
        if m.reference_valid not in (None, "all"):
            files.append(m.resolve(m.reference_valid))
    return files


def not_a_file(p: Path) -> str | None:
    """What ``p`` is when it is not a regular file one can read (None: it is one)."""
    import stat

    try:
        mode = p.stat().st_mode
    except FileNotFoundError:
        return "a broken link" if p.is_symlink() else "missing"
    except OSError as exc:
        return f"unreadable ({exc.strerror or exc})"
    if stat.S_ISREG(mode):
        return None
    for test, what in ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO"),
                       (stat.S_ISSOCK, "a socket"), (stat.S_ISCHR, "a device"),
                       (stat.S_ISBLK, "a device")):  # fmt: skip
        if test(mode):
            return what
    return "not a regular file"


def refuse_odd_entries(paths: list[Path], *, where: str, path: Path | None = None) -> None:
    """Refuse, in one line, entries among ``paths`` that are not regular files.

    A broken link, a FIFO (reading it blocks) or a folder among the frames is a mistake in the
    data; dropping it silently would fly a different flight than the user's.
    """
    odd = [(p, w) for p in paths if (w := not_a_file(p)) is not None]
    if odd:
        shown = ", ".join(f"{p.name} ({w})" for p, w in odd[:5])
        more = f" and {len(odd) - 5} more" if len(odd) > 5 else ""
        raise ImageReadError(
            f"{where}: {len(odd)} match(es) are not image files: {shown}{more}; remove them or "
            "narrow the pattern",
            path=path,
        )


def _frame_paths(m: Manifest) -> list[Path]:
    if m.frames_files is not None:
        paths = [m.resolve(f) for f in m.frames_files]
        for p in paths:
            why = not_a_file(p)
            if why == "missing":
                raise ImageReadError(f"manifest {m.path}: frame file not found: {p}", path=p)
            if why is not None:
                raise ImageReadError(f"manifest {m.path}: frame {p} is {why}", path=p)
        return paths
    pattern = m.frames_glob or ""
    base = Path(pattern).expanduser()
    full = str(base) if base.is_absolute() else globlib.escape(str(m.folder)) + "/" + pattern
    found = [Path(p) for p in globlib.glob(full)]
    refuse_odd_entries(found, where=f"manifest {m.path}: [frames] glob {pattern!r}", path=m.path)
    paths = sorted(found, key=str)
    if not paths:
        raise ImageReadError(
            f"manifest {m.path}: [frames] glob {pattern!r} matches no file in {m.folder}",
            path=m.folder,
        )
    return paths


def _match_poses(m: Manifest, frame_paths: list[Path]) -> list[PoseRow]:
    csv_path = m.resolve(m.poses_csv)
    rows = read_poses_csv(csv_path)
    n = len(frame_paths)
    if rows[0].file is None:  # index column
        by_index: dict[int, PoseRow] = {}
        for r in rows:
            if r.index in by_index:
                raise DataError(
                    f"poses CSV {csv_path.name} line {r.line}: index {r.index} repeats line "
                    f"{by_index[r.index].line}",
                    path=csv_path,
                )
            if r.index >= n:
                raise DataError(
                    f"poses CSV {csv_path.name} line {r.line}: index {r.index} but the manifest "
                    f"names {n} frames",
                    path=csv_path,
                )
            by_index[r.index] = r
        missing = [i for i in range(n) if i not in by_index]
        if missing:
            raise DataError(
                f"{n} frames but {len(rows)} poses in {csv_path.name}: no pose for frame "
                f"index {_few(missing)}",
                path=csv_path,
            )
        return [by_index[i] for i in range(n)]
    keys = _frame_keys(m, frame_paths)
    by_frame: dict[int, PoseRow] = {}
    unknown: list[str] = []
    for r in rows:
        i = keys.get(r.file.replace("\\", "/"))
        if i is None:
            unknown.append(f"{r.file} (line {r.line})")
        elif i in by_frame:
            raise DataError(
                f"poses CSV {csv_path.name} line {r.line}: frame {r.file} already has a pose on "
                f"line {by_frame[i].line}",
                path=csv_path,
            )
        else:
            by_frame[i] = r
    missing = [frame_paths[i].name for i in range(n) if i not in by_frame]
    if unknown or missing:
        parts = []
        if missing:
            parts.append(f"no pose for frame(s) {_few(missing)}")
        if unknown:
            parts.append(f"poses for unknown frame(s) {_few(unknown)}")
        raise DataError(
            f"{n} frames but {len(rows)} poses in {csv_path}: {'; '.join(parts)}", path=csv_path
        )
    return [by_frame[i] for i in range(n)]


def _frame_keys(m: Manifest, frame_paths: list[Path]) -> dict[str, int]:
    # A pose row names its frame by the path as written relative to the folder, or by file name
    # when that is unambiguous.
    keys: dict[str, int] = {}
    basenames: dict[str, list[int]] = {}
    for i, p in enumerate(frame_paths):
        try:
            keys[p.relative_to(m.folder).as_posix()] = i
        except ValueError:
            keys[p.as_posix()] = i
        basenames.setdefault(p.name, []).append(i)
    for name, idx in basenames.items():
        if len(idx) == 1:
            keys.setdefault(name, idx[0])
    if m.frames_files is not None:
        for i, f in enumerate(m.frames_files):
            keys[Path(f).as_posix()] = i
    return keys


def _few(items: list, k: int = 5) -> str:
    shown = ", ".join(str(x) for x in items[:k])
    return shown + (f" and {len(items) - k} more" if len(items) > k else "")


def _cameras(m: Manifest, frame_paths: list[Path]) -> list[CameraIntrinsics]:
    cam = m.camera
    if m.frame_size is not None:
        sizes = [m.frame_size] * len(frame_paths)
    else:  # per-frame sizes from the headers (fast); the camera is scaled to each
        sizes = [image_size(p) for p in frame_paths]
    cache: dict[tuple[int, int], CameraIntrinsics] = {}
    base_size = cam.size or m.frame_size or sizes[0]
    out = []
    for w, h in sizes:
        if (w, h) not in cache:
            if cam.mm is not None:
                f, sw, sh = cam.mm
                cache[(w, h)] = CameraIntrinsics.from_focal_mm(f, sw, sh, w, h)
            else:
                fx, fy, cx, cy = cam.pixels
                bw, bh = base_size
                _check_principal_point(m, cx, cy, bw, bh, stated=cam.size is not None)
                base = CameraIntrinsics(fx, fy, cx, cy, bw, bh)
                if (w, h) != (bw, bh):
                    _check_same_aspect(m, bw, bh, w, h)
                cache[(w, h)] = base if (w, h) == (bw, bh) else base.scaled(w, h)
        out.append(cache[(w, h)])
    return out


def _check_principal_point(m: Manifest, cx: float, cy: float, w: int, h: int, *, stated: bool):
    """Refuse intrinsics whose principal point is far off the centre of the size they are for.

    Real cameras have it within a few per cent of the centre; one a quarter of the way across
    (or outside the image) means intrinsics of another image size applied to these frames.
    """
    from mlauvv.framework.core.validate import PRINCIPAL_POINT_MAX_OFFSET as k

    for key, c, side in (("cx", cx, w), ("cy", cy, h)):
        off = abs(c - (side - 1) / 2)
        if off > k * side:
            size = "[camera] width x height" if stated else "frames of"
            fix = "" if stated else ("; if they are for another size, state it as [camera] "
                                     "width/height and they are scaled to the frames")  # fmt: skip
            raise DataError(
                f"manifest {m.path}: [camera] {key} = {c:g} is {off:.0f} px from the centre of "
                f"{size} {w}x{h} (at most {k:.0%} of the side): intrinsics for another image "
                f"size?{fix}",
                path=m.path,
            )


def _check_same_aspect(m: Manifest, bw: int, bh: int, w: int, h: int) -> None:
    # Scaling intrinsics is right for a resized image, wrong for a crop; another aspect ratio
    # means a crop (or another camera), which no scaling rule can fix.
    if abs((w / h) / (bw / bh) - 1) > 0.01:
        raise DataError(
            f"manifest {m.path}: the [camera] intrinsics are for {bw}x{bh} images but a frame is "
            f"{w}x{h}, another aspect ratio (a crop, not a resize); give the intrinsics of these "
            "frames",
            path=m.path,
        )


def _make_loader(*, gray: bool) -> Callable[[FrameRecord], np.ndarray]:
    return _checked(lambda rec: read_image(rec.source, gray=gray))


def _checked(read: Callable[[FrameRecord], np.ndarray]) -> Callable[[FrameRecord], np.ndarray]:
    def load(rec: FrameRecord) -> np.ndarray:
        img = read(rec)
        cam = rec.camera
        if img.shape[:2] != (cam.height, cam.width):
            raise ImageReadError(
                f"frame {rec.index} ({rec.source}) is {img.shape[1]}x{img.shape[0]} but the "
                f"manifest says {cam.width}x{cam.height}",
                path=rec.source,
            )
        return img

    return load


def check_frames(
    flight: Flight, *, progress: Callable[[int, int], None] | None = None
) -> list[tuple[int, int]]:
    """Check every frame's header and end: readable, complete, of its camera's size.

    Returns the sizes. Raises :class:`ImageReadError` naming the first bad frame file. Pixels
    are not decoded (fast); a file corrupt inside is found when its frame is read.
    """
    sizes = []
    n = len(flight.records)
    bag = flight.metadata.get("frames_bag")
    for i, rec in enumerate(flight.records):
        if bag is not None:  # a bag frame has no header to peek at: decode it
            img = flight[i].image
            w, h = img.shape[1], img.shape[0]
        else:
            w, h = image_size(rec.source)
            _check_tail(Path(rec.source))
        if (w, h) != (rec.camera.width, rec.camera.height):
            raise ImageReadError(
                f"frame {rec.index} ({rec.source}) is {w}x{h} but the manifest says "
                f"{rec.camera.width}x{rec.camera.height}",
                path=rec.source,
            )
        sizes.append((w, h))
        if progress is not None:
            progress(i + 1, n)
    return sizes


def _check_tail(path: Path) -> None:
    # A file cut short keeps a valid header; its end marker tells (JPEG EOI, PNG IEND chunk)
    # without decoding the pixels.
    tails = {".jpg": b"\xff\xd9", ".jpeg": b"\xff\xd9", ".png": b"IEND"}
    marker = tails.get(path.suffix.lower())
    if marker is None:
        return
    with path.open("rb") as fh:
        fh.seek(max(0, path.stat().st_size - 16))
        if marker not in fh.read():
            raise ImageReadError(f"image file is truncated: {path}", path=path)


def _reference(m: Manifest) -> ReferenceMap | None:
    if m.reference_image is None:
        return None
    p = m.resolve(m.reference_image)
    ref = ReferenceMap.from_file(p, crs=m.reference_crs or m.crs)
    image = ref.image
    if m.reference_gray and image.ndim == 3:
        image = np.ascontiguousarray(image[:, :, 0])  # the file is gray; its 3 channels are equal
    if m.reference_valid is None:
        return north_up(ReferenceMap(image, ref.transform, ref.crs, ref.valid, ref.source))
    valid = None
    if m.reference_valid != "all":
        vp = m.resolve(m.reference_valid)
        valid = read_image(vp, gray=True) > 0
        if valid.shape != ref.shape:
            raise ImageReadError(
                f"reference valid mask {vp} is {valid.shape[1]}x{valid.shape[0]} but the "
                f"reference is {ref.shape[1]}x{ref.shape[0]}",
                path=vp,
            )
    # North-up last: the valid mask is drawn over the file's own pixel grid.
    return north_up(ReferenceMap(image, ref.transform, ref.crs, valid, ref.source))


def _metadata(m: Manifest) -> dict:
    meta = dict(m.metadata)
    if m.heading_source is not None:
        meta.setdefault("heading_source", m.heading_source)
    if m.altitude_source is not None:
        meta.setdefault("altitude_source", m.altitude_source)
    meta.setdefault("manifest", str(m.path))
    if m.frames_bag is not None:
        meta.setdefault("frames_bag", str(m.resolve(m.frames_bag)))
    return meta


def poses_outside(flight: Flight, reference: ReferenceMap) -> tuple[int, int]:
    """``(outside, with_position)``: how many known positions fall off the reference."""
    pos = flight.positions()
    known = np.all(np.isfinite(pos), axis=1)
    if not known.any():
        return 0, 0
    inside = reference.contains(pos[known, 0], pos[known, 1])
    return int((~inside).sum()), int(known.sum())


def _warn_outside(flight: Flight, reference: ReferenceMap) -> None:
    outside, known = poses_outside(flight, reference)
    if outside:
        warnings.warn(
            f"flight {flight.name}: {outside} of {known} poses fall outside the reference "
            f"{reference.source} (or on its no-data area)",
            PosesOutsideReferenceWarning,
            stacklevel=3,
        )


IMAGE_FORMATS = {"png": ".png", "jpg": ".jpg", "jpeg": ".jpg", "tif": ".tif", "bmp": ".bmp"}


def write_flight_folder(
    flight: Flight,
    out_dir: str | Path,
    *,
    image_format: str = "png",
    overwrite: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Write ``flight`` as a flight folder in ``out_dir``; returns the manifest's path.

    Frames go to ``frames/000000.<ext>`` (``png`` is lossless; ``jpg`` is not), poses to
    ``poses.csv`` (with each frame's ``name``), the reference to ``reference/reference.png``
    with a ``.pgw`` world file and a ``valid.png`` mask when it has one. Every frame must share
    one camera. An existing flight folder is refused unless ``overwrite``, which also removes
    its old frames first so that none is left behind to be matched by the glob.
    """
    ext = IMAGE_FORMATS.get(image_format.lower().lstrip("."))
    if ext is None:
        raise ConfigError(
            f"unknown image format {image_format!r}; valid: {', '.join(IMAGE_FORMATS)}"
        )
    if not flight.records:
        raise InputError(f"flight {flight.name}: cannot write a flight with no frames")
    cam = flight.records[0].camera
    for r in flight.records:
        if r.camera != cam:
            raise InputError(
                f"flight {flight.name}: frame {r.index} has another camera than frame "
                f"{flight.records[0].index}; a flight folder holds one camera"
            )
    out = Path(out_dir)
    manifest = out / MANIFEST_NAME
    if manifest.exists():
        if not overwrite:
            raise DataError(
                f"{out} already holds a flight ({MANIFEST_NAME}); pass overwrite=True "
                "(CLI: --force) to replace it",
                path=manifest,
            )
        for old in (out / "frames").glob("[0-9][0-9][0-9][0-9][0-9][0-9].*"):
            old.unlink()
    (out / "frames").mkdir(parents=True, exist_ok=True)
    rows, gray = [], None
    n = len(flight)
    for i, frame in enumerate(flight):
        img = frame.image
        gray = img.ndim == 2 if gray is None else gray
        if (img.ndim == 2) != gray:
            raise InputError(f"flight {flight.name}: frame {frame.index} mixes gray and colour")
        rel = f"frames/{i:06d}{ext}"
        _write_image(out / rel, img)
        r = frame.record
        rows.append(
            {
                "file": rel,
                "time": float(r.timestamp),
                "easting": None if r.position is None else float(r.position[0]),
                "northing": None if r.position is None else float(r.position[1]),
                "altitude": float(r.altitude),
                "heading": None if r.heading is None else float(r.heading),
                "label": r.label,
                "name": r.name or None,
            }
        )
        if progress is not None:
            progress(i + 1, n)
        if interrupt_signal() is not None:
            break  # SIGINT/SIGTERM: the frames so far make a complete, shorter flight
    write_poses_csv(out / "poses.csv", rows)
    meta = {k: v for k, v in flight.metadata.items() if k not in ("manifest", "frames_bag")}
    doc: dict = {
        "format": FORMAT,
        "version": VERSION,
        "name": flight.name,
        "crs": flight.crs,
        "frames": {"glob": f"frames/*{ext}", "width": cam.width, "height": cam.height},
        "poses": {"csv": "poses.csv"},
        "camera": {"fx": cam.fx, "fy": cam.fy, "cx": cam.cx, "cy": cam.cy},
    }
    if gray:
        doc["frames"]["gray"] = True
    for key in ("heading_source", "altitude_source"):
        if isinstance(meta.get(key), str):
            doc["poses"][key] = meta.pop(key)
    if flight.reference is not None:
        doc["reference"] = _write_reference(flight.reference, out)
    if meta:
        doc["metadata"] = meta
    manifest.write_text(tomlw.dumps(doc), encoding="utf-8")
    return manifest


def _write_image(path: Path, img: np.ndarray) -> None:
    ok, buf = cv2.imencode(path.suffix, img)
    if not ok:
        raise ImageReadError(f"could not encode {path}", path=path)
    buf.tofile(str(path))


def _write_reference(ref: ReferenceMap, out: Path) -> dict:
    d = out / "reference"
    d.mkdir(exist_ok=True)
    _write_image(d / "reference.png", ref.image)
    (d / "reference.pgw").write_text(
        "\n".join(repr(float(v)) for v in ref.transform) + "\n", encoding="utf-8"
    )
    table = {"image": "reference/reference.png", "crs": ref.crs, "valid": "all"}
    if ref.image.ndim == 2:
        table["gray"] = True
    if ref.valid is not None:
        _write_image(d / "valid.png", np.where(ref.valid, 255, 0).astype(np.uint8))
        table["valid"] = "reference/valid.png"
    return table


def frame_gsd(flight: Flight) -> np.ndarray:
    """``(N,)`` ground sampling distance (m/px) of each frame from altitude and camera."""
    return np.array([r.camera.gsd(r.altitude) for r in flight.records], dtype=float)


__all__ = [
    "PosesOutsideReferenceWarning",
    "check_frames",
    "frame_gsd",
    "load_flight",
    "poses_outside",
    "write_flight_folder",
]
