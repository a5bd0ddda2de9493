"""Reading georeferenced reference images: world files and GeoTIFF tags."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from mlauvv.errors import GeoreferenceError, ImageReadError
from mlauvv.framework.core.imageio import read_image
from mlauvv.framework.core.types import ReferenceMap

WORLD_SUFFIXES = {
    ".jpg": (".jgw", ".jpgw", ".wld"),
    ".jpeg": (".jgw", ".jpegw", ".wld"),
    ".png": (".pgw", ".pngw", ".wld"),
    ".tif": (".tfw", ".tifw", ".wld"),
    ".tiff": (".tfw", ".tiffw", ".wld"),
    ".bmp": (".bpw", ".bmpw", ".wld"),
}


def find_world_file(image_path: Path) -> Path | None:
    """The world file beside ``image_path`` by the usual naming rules, or None."""
    for suf in WORLD_SUFFIXES.get(image_path.suffix.lower(), (".wld",)):
        for cand in (image_path.with_suffix(suf), image_path.with_suffix(suf.upper())):
            if cand.is_file():
                return cand
    return None


def read_world_file(path: str | Path) -> tuple[float, float, float, float, float, float]:
    """The six parameters ``(A, D, B, E, C, F)`` of a world file, validated."""
    p = Path(path)
    if not p.is_file():
        raise GeoreferenceError(f"world file not found: {p}", path=p)
    lines = [ln.strip() for ln in p.read_text(errors="replace").splitlines() if ln.strip()]
    if len(lines) != 6:
        raise GeoreferenceError(
            f"world file {p}: expected 6 numbers, found {len(lines)} lines", path=p
        )
    try:
        vals = tuple(float(v) for v in lines)
    except ValueError as exc:
        raise GeoreferenceError(f"world file {p}: not a number ({exc})", path=p) from exc
    if not all(np.isfinite(vals)):
        raise GeoreferenceError(f"world file {p}: non-finite value", path=p)
    return vals  # type: ignore[return-value]


def crs_from_prj(path: Path) -> str | None:
    """``EPSG:NNNN`` from a ``.prj`` WKT's last AUTHORITY clause, or None."""
    if not path.is_file():
        return None
    codes = re.findall(r'AUTHORITY\["EPSG","?(\d+)"?\]', path.read_text(errors="replace"))
    return f"EPSG:{codes[-1]}" if codes else None


def read_world_filed_reference(
    image_path: str | Path, world_path: str | Path | None = None, crs: str | None = None
) -> ReferenceMap:
    """A :class:`ReferenceMap` from an image and its world file (found beside it if not given)."""
    ip = Path(image_path)
    if not ip.is_file():
        raise ImageReadError(f"reference image not found: {ip}", path=ip)
    wp = Path(world_path) if world_path is not None else find_world_file(ip)
    if wp is None:
        raise GeoreferenceError(
            f"reference image {ip} has no georeference: no world file "
            f"({'/'.join(WORLD_SUFFIXES.get(ip.suffix.lower(), ('.wld',)))}) beside it",
            path=ip,
        )
    transform = read_world_file(wp)
    image = read_image(ip)
    valid = _nodata_mask(image)
    if crs is None:
        crs = crs_from_prj(ip.with_suffix(".prj"))
    return ReferenceMap(image=image, transform=transform, crs=crs, valid=valid, source=str(ip))


def _nodata_mask(image: np.ndarray) -> np.ndarray | None:
    # Orthomosaic previews mark no-data as pure white; only trust that when it forms a sizeable area.
    white = np.all(image >= 254, axis=2) if image.ndim == 3 else image >= 254
    if white.mean() < 0.02:
        return None
    return ~white


def read_geotiff_reference(path: str | Path) -> ReferenceMap:
    """A :class:`ReferenceMap` from a GeoTIFF's ModelPixelScale/Tiepoint or Transformation tags.

    Bands: 1 -> gray; 3 -> RGB; 4 -> RGB + alpha (alpha becomes the valid mask) unless the file
    says otherwise (NAIP's 4 bands are RGB + NIR; then the first three are used).
    """
    import tifffile

    p = Path(path)
    if not p.is_file():
        raise ImageReadError(f"GeoTIFF not found: {p}", path=p)
    try:
        with tifffile.TiffFile(p) as tif:
            page = tif.pages[0]
            tags = {t.name: t.value for t in page.tags.values()}
            data = page.asarray()
            geokeys = tif.geotiff_metadata if tif.is_geotiff else None
    except Exception as exc:  # tifffile raises many types for a broken file
        raise ImageReadError(f"cannot read GeoTIFF {p}: {exc}", path=p) from exc
    transform = _geotiff_transform(tags, geokeys, p)
    image, valid = _geotiff_bands(data, tags, p)
    crs = None
    if geokeys:
        code = geokeys.get("ProjectedCSTypeGeoKey") or geokeys.get("GeographicTypeGeoKey")
        code = getattr(code, "value", code)
        if isinstance(code, int) and 1024 <= code < 32767:
            crs = f"EPSG:{code}"
    return ReferenceMap(image=image, transform=transform, crs=crs, valid=valid, source=str(p))


def _geotiff_transform(tags: dict, geokeys: dict | None, p: Path):
    # GeoTIFF's raster space puts (0, 0) at the top-left *corner* unless RasterPixelIsPoint; our
    # transform is about pixel centres, hence the half-pixel shift below.
    is_point = False
    if geokeys:
        rt = geokeys.get("GTRasterTypeGeoKey")
        is_point = getattr(rt, "value", rt) == 2
    half = 0.0 if is_point else 0.5
    if "ModelTransformationTag" in tags:
        m = np.asarray(tags["ModelTransformationTag"], dtype=float).reshape(4, 4)
        a, b, c = m[0, 0], m[0, 1], m[0, 3]
        d, e, f = m[1, 0], m[1, 1], m[1, 3]
    elif "ModelPixelScaleTag" in tags and "ModelTiepointTag" in tags:
        sx, sy = tags["ModelPixelScaleTag"][:2]
        tp = tags["ModelTiepointTag"]
        i, j, x, y = tp[0], tp[1], tp[3], tp[4]
        a, b, d, e = float(sx), 0.0, 0.0, -float(sy)
        c, f = x - i * a, y - j * e
    else:
        raise GeoreferenceError(
            f"GeoTIFF {p} has no georeference (no ModelPixelScale/ModelTiepoint or "
            "ModelTransformation tag)",
            path=p,
        )
    c, f = c + half * a + half * b, f + half * d + half * e
    return (a, d, b, e, c, f)


def _geotiff_bands(data: np.ndarray, tags: dict, p: Path):
    if data.ndim == 3 and data.shape[0] in (1, 3, 4) and data.shape[2] not in (1, 3, 4):
        data = np.moveaxis(data, 0, -1)  # planar configuration
    if data.dtype == np.uint16:
        data = (data >> 8).astype(np.uint8)
    elif data.dtype != np.uint8:
        raise ImageReadError(f"GeoTIFF {p}: unsupported pixel type {data.dtype}", path=p)
    valid = None
    if data.ndim == 2:
        return np.ascontiguousarray(data), valid
    extra = tags.get("ExtraSamples")
    extra = tuple(np.atleast_1d(extra)) if extra is not None else ()
    bands = data.shape[2]
    if bands == 4 and extra and int(extra[0]) in (1, 2):  # associated/unassociated alpha
        valid = data[:, :, 3] > 0
    if bands >= 3:
        bgr = np.ascontiguousarray(data[:, :, 2::-1])
        return bgr, valid
    return np.ascontiguousarray(data[:, :, 0]), valid


def read_reference(path: str | Path, crs: str | None = None) -> ReferenceMap:
    """Read a reference from a world-filed image, or from a GeoTIFF when no world file exists."""
    p = Path(path)
    if not p.exists():
        raise ImageReadError(f"reference image not found: {p}", path=p)
    if find_world_file(p) is not None:
        return read_world_filed_reference(p, crs=crs)
    if p.suffix.lower() in (".tif", ".tiff"):
        ref = read_geotiff_reference(p)
        if crs and ref.crs is None:
            ref = ReferenceMap(ref.image, ref.transform, crs, ref.valid, ref.source)
        return ref
    raise GeoreferenceError(
        f"reference image {p} has no georeference: no world file beside it and not a GeoTIFF",
        path=p,
    )
