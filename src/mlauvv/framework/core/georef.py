"""Reading georeferenced reference images: world files and GeoTIFF tags."""

from __future__ import annotations

import math
import re
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mlauvv.errors import GeoreferenceError, ImageReadError, InputError
from mlauvv.framework.core.imageio import as_gray, read_image_reduced
from mlauvv.framework.core.validate import limit


@dataclass(frozen=True, eq=False)
class ReferenceMap:
    """A georeferenced reference image (orthophoto) with an affine pixel -> map transform.

    ``transform`` holds the six world-file parameters ``(A, D, B, E, C, F)`` in world-file
    order, so that for a pixel centre ``(col, row)``::

        easting  = A * col + B * row + C
        northing = D * col + E * row + F

    ``image`` is uint8 ``(H, W)`` or ``(H, W, 3)`` BGR; ``valid`` is an optional bool mask
    of the same ``(H, W)`` that is False where the image holds no data.
    """

    image: np.ndarray
    transform: tuple[float, float, float, float, float, float]
    crs: str | None = None
    valid: np.ndarray | None = None
    source: str | None = None

    def __post_init__(self) -> None:
        as_gray(self.image, name=f"reference {self.source or ''}".strip())
        t = tuple(float(v) for v in self.transform)
        if len(t) != 6 or not all(math.isfinite(v) for v in t):
            raise GeoreferenceError(
                f"reference {self.source or ''}: transform must be 6 finite numbers, got {t}",
                path=self.source,
            )
        a, d, b, e, _, _ = t
        if abs(a * e - b * d) < 1e-12:
            raise GeoreferenceError(
                f"reference {self.source or ''}: singular georeference (zero pixel size)",
                path=self.source,
            )
        object.__setattr__(self, "transform", t)
        if self.valid is not None and self.valid.shape != self.image.shape[:2]:
            raise InputError("reference: valid mask shape differs from the image")

    @property
    def gray(self) -> np.ndarray:
        return as_gray(self.image)

    @property
    def shape(self) -> tuple[int, int]:
        return self.image.shape[:2]

    @property
    def matrix(self) -> np.ndarray:
        """3x3 homogeneous matrix mapping ``(col, row, 1)`` to ``(easting, northing, 1)``."""
        a, d, b, e, c, f = self.transform
        return np.array([[a, b, c], [d, e, f], [0.0, 0.0, 1.0]])

    @property
    def gsd(self) -> float:
        """Mean ground size of a pixel (m/px)."""
        a, d, b, e, _, _ = self.transform
        return float(math.sqrt(abs(a * e - b * d)))

    @property
    def is_north_up(self) -> bool:
        a, d, b, e, _, _ = self.transform
        return abs(b) < 1e-9 * abs(a) and abs(d) < 1e-9 * abs(a) and a > 0 and e < 0

    def pixel_to_map(self, col: Any, row: Any) -> tuple[np.ndarray, np.ndarray]:
        """Map metres of pixel centres; accepts scalars or arrays."""
        a, d, b, e, c, f = self.transform
        col, row = np.asarray(col, dtype=float), np.asarray(row, dtype=float)
        return a * col + b * row + c, d * col + e * row + f

    def map_to_pixel(self, easting: Any, northing: Any) -> tuple[np.ndarray, np.ndarray]:
        """Pixel ``(col, row)`` (fractional) of map coordinates; accepts scalars or arrays."""
        a, d, b, e, c, f = self.transform
        det = a * e - b * d
        x = np.asarray(easting, dtype=float) - c
        y = np.asarray(northing, dtype=float) - f
        return (e * x - b * y) / det, (-d * x + a * y) / det

    def extent(self) -> tuple[float, float, float, float]:
        """``(min_e, min_n, max_e, max_n)`` of the image's outer pixel edges."""
        h, w = self.shape
        cols = np.array([-0.5, w - 0.5, w - 0.5, -0.5])
        rows = np.array([-0.5, -0.5, h - 0.5, h - 0.5])
        e, n = self.pixel_to_map(cols, rows)
        return float(e.min()), float(n.min()), float(e.max()), float(n.max())

    def contains(self, easting: Any, northing: Any) -> np.ndarray:
        """Bool array: does each point fall on a (valid) pixel of the image?"""
        col, row = self.map_to_pixel(easting, northing)
        h, w = self.shape
        inside = (col >= -0.5) & (col < w - 0.5) & (row >= -0.5) & (row < h - 0.5)
        if self.valid is not None:
            ci = np.clip(np.rint(col).astype(int), 0, w - 1)
            ri = np.clip(np.rint(row).astype(int), 0, h - 1)
            inside = inside & self.valid[ri, ci]
        return inside

    @classmethod
    def from_world_file(
        cls, image_path: str | Path, world_path: str | Path | None = None, crs: str | None = None
    ) -> ReferenceMap:
        """Read an image and its world file (``.jgw``, ``.pgw``, ``.tfw``, ``.wld``...)."""
        return read_world_filed_reference(image_path, world_path, crs)

    @classmethod
    def from_geotiff(cls, path: str | Path) -> ReferenceMap:
        """Read a GeoTIFF whose tags hold an affine georeference."""
        return read_geotiff_reference(path)

    @classmethod
    def from_file(cls, path: str | Path, crs: str | None = None) -> ReferenceMap:
        """Read a world-filed image or a GeoTIFF, whichever ``path`` is."""
        return read_reference(path, crs=crs)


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
    image, factor = read_image_reduced(ip, max_pixels=limit("MLAUVV_MAX_REFERENCE_PIXELS"))
    if factor > 1:
        transform = scale_transform(transform, factor, factor)
        warnings.warn(
            f"reference {ip} is larger than MLAUVV_MAX_REFERENCE_PIXELS: read at 1/{factor} "
            f"of its resolution ({image.shape[1]}x{image.shape[0]})",
            ReducedReferenceWarning,
            stacklevel=2,
        )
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
    from mlauvv.framework.core.imageio import check_header

    check_header(p, max_pixels=2**62, what="GeoTIFF")  # file size only; pixels below
    cap = limit("MLAUVV_MAX_REFERENCE_PIXELS")
    try:
        with tifffile.TiffFile(p) as tif:
            page: Any = tif.pages[0]  # a TiffPage (typed as TiffPage | TiffFrame)
            tags = {t.name: t.value for t in page.tags.values()}
            geokeys = tif.geotiff_metadata if tif.is_geotiff else None
            data, sx, sy = _geotiff_pixels(tif, page, cap, p)
    except (ImageReadError, GeoreferenceError):
        raise
    except Exception as exc:  # tifffile raises many types for a broken file
        raise ImageReadError(f"cannot read GeoTIFF {p}: {exc}", path=p) from exc
    transform = _geotiff_transform(tags, geokeys, p)
    if (sx, sy) != (1.0, 1.0):
        transform = scale_transform(transform, sx, sy)
        warnings.warn(
            f"GeoTIFF {p} is larger than MLAUVV_MAX_REFERENCE_PIXELS: read at an overview of "
            f"{data.shape[1]}x{data.shape[0]} (1/{sx:.3g})",
            ReducedReferenceWarning,
            stacklevel=2,
        )
    image, valid = _geotiff_bands(data, tags, p)
    crs = None
    if geokeys:
        code = geokeys.get("ProjectedCSTypeGeoKey") or geokeys.get("GeographicTypeGeoKey")
        code = getattr(code, "value", code)
        if isinstance(code, int) and 1024 <= code < 32767:
            crs = f"EPSG:{code}"
    return ReferenceMap(image=image, transform=transform, crs=crs, valid=valid, source=str(p))


class ReducedReferenceWarning(UserWarning):
    """A reference over the pixel limit was read at a lower resolution."""


class NorthUpWarning(UserWarning):
    """A rotated reference was resampled north-up (an interpolated copy, not the original)."""


_WARP_MAX_SIDE = 32767  # OpenCV's warps take images below SHRT_MAX pixels a side


def north_up(ref: ReferenceMap) -> ReferenceMap:
    """``ref`` with north up and east right: flipped (exact) or resampled (bilinear).

    Template matching compares a north-up frame with the reference's pixels, so a reference
    whose world file has rotation terms (B, D), a negative x scale or a positive y scale is
    brought to north-up here once, at load, as GDAL's ``gdalwarp`` would: a flip when only the
    signs are off (no pixel changes value), else a resampling to a grid of the same ground
    size per pixel (``sqrt|AE - BD|``) covering the rotated image, no-data outside it. A
    grid over ``MLAUVV_MAX_REFERENCE_PIXELS`` is made coarser. Stretched or sheared pixels, and
    rotated images too large for OpenCV's warp, are refused (:class:`GeoreferenceError`).
    """
    if ref.is_north_up:
        return ref
    import cv2

    a, d, b, e, c, f = ref.transform
    h, w = ref.shape
    img, valid = ref.image, ref.valid
    scale = max(abs(a), abs(e), abs(b), abs(d))
    if abs(b) <= 1e-9 * scale and abs(d) <= 1e-9 * scale:  # only flipped: exact
        if a < 0:
            img, c, a = img[:, ::-1], c + a * (w - 1), -a
            valid = None if valid is None else valid[:, ::-1]
        if e > 0:
            img, f, e = img[::-1], f + e * (h - 1), -e
            valid = None if valid is None else valid[::-1]
        return ReferenceMap(np.ascontiguousarray(img), (a, 0.0, 0.0, e, c, f), ref.crs,
                            None if valid is None else np.ascontiguousarray(valid), ref.source)  # fmt: skip
    where = f"reference {ref.source or ''}: world file terms A={a:g} D={d:g} B={b:g} E={e:g}"
    sx, sy = math.hypot(a, d), math.hypot(b, e)
    if max(sx, sy) > 4 * min(sx, sy) or abs(a * b + d * e) > 0.1 * sx * sy:
        # Pixels 4 times longer than wide, or sheared by more than ~6 deg, are no orthophoto.
        raise GeoreferenceError(
            f"{where}: stretched or sheared pixels ({sx:g} x {sy:g} map units); resample it "
            "north-up first (gdalwarp)",
            path=ref.source,
        )
    g = ref.gsd
    e0, n0, e1, n1 = ref.extent()
    out_w, out_h = math.ceil((e1 - e0) / g - 1e-9), math.ceil((n1 - n0) / g - 1e-9)
    cap = limit("MLAUVV_MAX_REFERENCE_PIXELS")
    if out_w * out_h > cap:
        k = math.sqrt(out_w * out_h / cap)
        g, out_w, out_h = g * k, max(1, int(out_w / k)), max(1, int(out_h / k))
    if max(w, h, out_w, out_h) >= _WARP_MAX_SIDE:
        raise GeoreferenceError(
            f"{where}: rotated and {max(w, h, out_w, out_h)} px a side, more than "
            f"{_WARP_MAX_SIDE - 1} (OpenCV's warp); resample it north-up first (gdalwarp)",
            path=ref.source,
        )
    new = (g, 0.0, 0.0, -g, e0 + g / 2, n1 - g / 2)
    new_m = np.array([[g, 0.0, new[4]], [0.0, -g, new[5]], [0.0, 0.0, 1.0]])
    m = (np.linalg.inv(ref.matrix) @ new_m)[:2]  # output pixel -> input pixel
    flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
    out = cv2.warpAffine(img, m, (out_w, out_h), flags=flags, borderValue=0)
    src_valid = np.full((h, w), 255, np.uint8) if valid is None else valid.astype(np.uint8) * 255
    mask = cv2.warpAffine(src_valid, m, (out_w, out_h),
                          flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP, borderValue=0) > 0  # fmt: skip
    angle = math.degrees(math.atan2(d, a))  # of the image's x axis, counterclockwise from east
    warnings.warn(
        f"reference {ref.source or ''} is rotated (x axis {angle:.1f} deg from east, world-file "
        f"terms B={b:g}, D={d:g}): resampled north-up to {out_w}x{out_h} at {g:g} m/px",
        NorthUpWarning,
        stacklevel=2,
    )
    return ReferenceMap(out, new, ref.crs, mask, ref.source)


def scale_transform(t, sx: float, sy: float):
    """The transform of the same image resampled by ``sx``, ``sy`` full pixels per pixel.

    Pixel centres: reduced pixel ``i`` sits over full pixel ``sx * i + (sx - 1) / 2``.
    """
    a, d, b, e, c, f = t
    ox, oy = (sx - 1) / 2, (sy - 1) / 2
    return (a * sx, d * sx, b * sy, e * sy, c + a * ox + b * oy, f + d * ox + e * oy)


def _geotiff_pixels(tif, page, cap: int, p: Path):
    """The pixels of the first page, or of its largest overview within ``cap`` pixels."""
    w, h = int(page.imagewidth), int(page.imagelength)
    if w * h <= cap:
        return page.asarray(), 1.0, 1.0
    levels = list(getattr(tif.series[0], "levels", None) or [])[1:] if tif.series else []
    for lev in levels:
        lh, lw = lev.shape[:2] if lev.shape[-1] in (1, 3, 4) else lev.shape[-2:]
        if lw * lh <= cap:
            return lev.asarray(), w / lw, h / lh
    raise ImageReadError(
        f"GeoTIFF {p} is {w}x{h} = {w * h / 1e6:.0f} megapixels, more than the limit of "
        f"{cap / 1e6:.0f} (MLAUVV_MAX_REFERENCE_PIXELS), and has no overview within it; add "
        "overviews (gdaladdo) or raise the limit",
        path=p,
    )


def _geotiff_transform(tags: dict, geokeys: dict | None, p: Path):
    # GeoTIFF's raster space puts (0, 0) at the top-left *corner* unless RasterPixelIsPoint; our
    # transform is about pixel centres, hence the half-pixel shift below.
    is_point = False
    if geokeys:
        rt = geokeys.get("GTRasterTypeGeoKey")
        is_point = getattr(rt, "value", rt) == 2
    half = 0.0 if is_point else 0.5

    def numbers(name: str, n: int) -> np.ndarray:
        try:
            v = np.asarray(tags[name], dtype=float).reshape(-1)
        except (TypeError, ValueError):
            v = np.zeros(0)
        if v.size < n or not np.isfinite(v[:n]).all():
            raise GeoreferenceError(
                f"GeoTIFF {p}: {name} must hold {n} finite numbers, has {v.size}: {v[:8].tolist()}",
                path=p,
            )
        return v

    if "ModelTransformationTag" in tags:
        m = numbers("ModelTransformationTag", 16)[:16].reshape(4, 4)
        a, b, c = m[0, 0], m[0, 1], m[0, 3]
        d, e, f = m[1, 0], m[1, 1], m[1, 3]
    elif "ModelPixelScaleTag" in tags and "ModelTiepointTag" in tags:
        sx, sy = numbers("ModelPixelScaleTag", 2)[:2]
        tp = numbers("ModelTiepointTag", 6)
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
