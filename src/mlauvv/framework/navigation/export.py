"""``mlauvv export``: a run's tracks as GeoJSON, GPX, KML or CSV, in WGS84 for GIS tools.

Four tracks from one run log: the ground truth, VO alone (dead reckoning from the start, as in
Table 3), the CV fixes (each pipeline's own output, before the filter's gate) and the fused
estimate with its 95 % error ellipse (semi-axes in metres, azimuth of the major axis in degrees
clockwise from grid north; the ellipse itself as a polygon in GeoJSON and KML). Map metres go
to longitude/latitude with pyproj from the CRS the run names (``flight.crs``) or ``crs=``.
Times are the flight's real time when the run knows it (``flight.time_origin_ns``), else
seconds from the start only.

GeoJSON follows RFC 7946: a FeatureCollection in WGS84 without a ``crs`` member, positions
``[longitude, latitude]``, polygon rings closed and counter-clockwise (right-hand rule).
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from mlauvv.errors import ConfigError, GeoreferenceError
from mlauvv.framework.navigation.replay import flight_log
from mlauvv.framework.runlog.geo import (
    ellipse95,
    ellipse_ring,
    signed_area,
    time_origin_ns,
    wgs84_transform,
)
from mlauvv.framework.runlog.reader import RunData

FORMATS = {"geojson": ".geojson", "gpx": ".gpx", "kml": ".kml", "csv": ".csv"}
TRACKS = ("truth", "vo", "fix", "estimate")
LABELS = {
    "truth": "ground truth",
    "vo": "VO alone",
    "fix": "CV fixes",
    "estimate": "fused estimate",
}
_DIGITS = 8  # 1e-8 degree is about a millimetre: more digits only describe noise (RFC 7946, 11.2)


@dataclass
class Tracks:
    """A run's tracks: ``(N, 2)`` map metres and ``(N, 2)`` lon/lat degrees (NaN: none)."""

    name: str
    crs: str
    frames: list[int]
    time_s: np.ndarray
    utc: list[datetime | None]
    xy: dict[str, np.ndarray]
    lonlat: dict[str, np.ndarray]
    covariance: np.ndarray
    ellipses: list[tuple[float, float, float]]
    pipelines: list[str]
    fix_valid: list[bool]
    fix_reason: list[str]
    status: list[str]


def run_tracks(run: RunData, *, crs: str | None = None) -> Tracks:
    """The tracks of ``run`` in WGS84 (``crs`` overrides the CRS the run names)."""
    crs = crs or (run.metadata.get("flight") or {}).get("crs")
    to_ll = wgs84_transform(crs)
    if to_ll is None:
        raise GeoreferenceError(
            f"{run.path}: the run names no CRS (its flight had none), so its metres cannot be "
            "placed on the Earth; pass --crs EPSG:..."
        )
    a = flight_log(run).arrays()
    xy = {k: np.asarray(a[k], float).reshape(-1, 2) for k in ("truth", "vo", "fix", "estimate")}
    lonlat = {}
    for k, v in xy.items():
        ok = np.isfinite(v).all(axis=1)
        out = np.full_like(v, np.nan)
        if ok.any():
            lon, lat = to_ll(v[ok, 0], v[ok, 1])
            out[ok] = np.column_stack([lon, lat])
        lonlat[k] = out
    origin = time_origin_ns(run.metadata.get("flight") or {})
    utc = [
        None if origin is None else
        datetime.fromtimestamp((origin + round(t * 1e9)) / 1e9, UTC)
        for t in run.timestamps
    ]  # fmt: skip
    return Tracks(
        name=str((run.metadata.get("flight") or {}).get("name") or run.path.stem),
        crs=str(crs),
        frames=list(run.frames),
        time_s=np.asarray(run.timestamps, float),
        utc=utc,
        xy=xy,
        lonlat=lonlat,
        covariance=run.covariance,
        ellipses=[ellipse95(c) for c in run.covariance],
        pipelines=[c.pipeline for c in run.choices],
        fix_valid=[bool(f.valid) for f in run.fixes],
        fix_reason=[f.reason for f in run.fixes],
        status=list(run.status),
    )


def export_tracks(tracks: Tracks, fmt: str, out: str | Path, *, ellipse_every: int = 1) -> Path:
    """Write ``tracks`` as ``fmt`` (one of :data:`FORMATS`) to ``out``; returns the path."""
    if fmt not in FORMATS:
        raise ConfigError(f"export: --format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    if ellipse_every < 0:
        raise ConfigError(f"export: --ellipse-every must be >= 0 (0: none), got {ellipse_every}")
    p = Path(out)
    p.parent.mkdir(parents=True, exist_ok=True)
    writer = {"geojson": _geojson, "gpx": _gpx, "kml": _kml, "csv": _csv}[fmt]
    writer(tracks, p, ellipse_every)
    return p


def _segments(ll: np.ndarray) -> list[list[list[float]]]:
    """Runs of finite positions (a track with gaps is several lines)."""
    segs, cur = [], []
    for lon, lat in ll:
        if math.isfinite(lon) and math.isfinite(lat):
            cur.append([round(float(lon), _DIGITS), round(float(lat), _DIGITS)])
        elif cur:
            segs.append(cur)
            cur = []
    if cur:
        segs.append(cur)
    return segs


def _ring_lonlat(tracks: Tracks, i: int) -> list[list[float]] | None:
    ring = ellipse_ring(tracks.xy["estimate"][i], tracks.covariance[i])
    if ring is None or not np.isfinite(tracks.xy["estimate"][i]).all():
        return None
    to_ll = wgs84_transform(tracks.crs)
    assert to_ll is not None  # run_tracks refused a run without CRS
    lon, lat = to_ll(ring[:, 0], ring[:, 1])
    ll = np.column_stack([lon, lat])
    if signed_area(ll) < 0:  # the projection may mirror: the right-hand rule is in lon/lat
        ll = ll[::-1]
    pts = [[round(float(x), _DIGITS), round(float(y), _DIGITS)] for x, y in ll]
    pts[-1] = pts[0]
    return pts


def _frame_props(tracks: Tracks, i: int) -> dict:
    a, b, az = tracks.ellipses[i]
    t = tracks.utc[i]

    def num(v: float, d: int = 3):
        return round(float(v), d) if math.isfinite(v) else None

    return {
        "frame": tracks.frames[i],
        "time_s": num(tracks.time_s[i], 6),
        "time": None if t is None else t.isoformat().replace("+00:00", "Z"),
        "pipeline": tracks.pipelines[i],
        "fix_valid": tracks.fix_valid[i],
        "fusion_status": tracks.status[i],
        "ellipse95_semi_major_m": num(a),
        "ellipse95_semi_minor_m": num(b),
        "ellipse95_azimuth_deg": num(az, 2),
    }


def _geojson(tracks: Tracks, path: Path, every: int) -> None:
    feats: list[dict[str, Any]] = []
    for k in ("truth", "vo", "estimate"):
        segs = _segments(tracks.lonlat[k])
        if not segs:
            continue
        geom = (
            {"type": "LineString", "coordinates": segs[0]}
            if len(segs) == 1
            else {"type": "MultiLineString", "coordinates": segs}
        )
        feats.append({"type": "Feature", "geometry": geom,
                      "properties": {"track": k, "name": LABELS[k]}})  # fmt: skip
    for i in range(len(tracks.frames)):
        for k in ("fix", "estimate"):
            lon, lat = tracks.lonlat[k][i]
            if not (math.isfinite(lon) and math.isfinite(lat)):
                continue
            props = {"track": k, **_frame_props(tracks, i)}
            if k == "fix":
                props = {"track": k, "frame": tracks.frames[i], "pipeline": tracks.pipelines[i],
                         "time": props["time"], "time_s": props["time_s"]}  # fmt: skip
            pt = [round(float(lon), _DIGITS), round(float(lat), _DIGITS)]
            feats.append({"type": "Feature", "geometry": {"type": "Point", "coordinates": pt},
                          "properties": props})  # fmt: skip
        if every and i % every == 0:
            ring = _ring_lonlat(tracks, i)
            if ring is not None:
                feats.append({"type": "Feature",
                              "geometry": {"type": "Polygon", "coordinates": [ring]},
                              "properties": {"track": "ellipse95", "frame": tracks.frames[i]}})  # fmt: skip
    doc = {"type": "FeatureCollection", "name": tracks.name, "features": feats}
    path.write_text(json.dumps(doc, allow_nan=False) + "\n", encoding="utf-8")


def _gpx(tracks: Tracks, path: Path, every: int) -> None:
    import gpxpy.gpx

    g = gpxpy.gpx.GPX()
    g.name = tracks.name
    g.creator = "mlauvv export"
    for k in ("truth", "vo", "estimate"):
        trk = gpxpy.gpx.GPXTrack(name=LABELS[k])
        seg = None
        for i, (lon, lat) in enumerate(tracks.lonlat[k]):
            if not (math.isfinite(lon) and math.isfinite(lat)):
                seg = None
                continue
            if seg is None:
                seg = gpxpy.gpx.GPXTrackSegment()
                trk.segments.append(seg)
            pt = gpxpy.gpx.GPXTrackPoint(float(lat), float(lon), time=tracks.utc[i])
            if k == "estimate":
                a, b, az = tracks.ellipses[i]
                pt.comment = f"frame {tracks.frames[i]}; 95% ellipse {a:.2f} x {b:.2f} m, azimuth {az:.1f} deg"
            seg.points.append(pt)
        if trk.segments:
            g.tracks.append(trk)
    for i, (lon, lat) in enumerate(tracks.lonlat["fix"]):
        if math.isfinite(lon) and math.isfinite(lat):
            g.waypoints.append(gpxpy.gpx.GPXWaypoint(
                float(lat), float(lon), time=tracks.utc[i], name=f"fix {tracks.frames[i]}",
                comment=tracks.pipelines[i], symbol="Crossing",
            ))  # fmt: skip
    path.write_text(g.to_xml(), encoding="utf-8")


def _kml(tracks: Tracks, path: Path, every: int) -> None:
    import simplekml

    kml = simplekml.Kml(name=tracks.name)
    colours = {"truth": simplekml.Color.black, "vo": simplekml.Color.orange,
               "estimate": simplekml.Color.blue}  # fmt: skip
    for k in ("truth", "vo", "estimate"):
        for j, seg in enumerate(_segments(tracks.lonlat[k])):
            ls = kml.newlinestring(
                name=LABELS[k] if j == 0 else f"{LABELS[k]} ({j + 1})", coords=seg
            )
            ls.style.linestyle.color = colours[k]
            ls.style.linestyle.width = 3 if k == "estimate" else 2
    fixes = kml.newfolder(name=LABELS["fix"])
    for i, (lon, lat) in enumerate(tracks.lonlat["fix"]):
        if math.isfinite(lon) and math.isfinite(lat):
            p = fixes.newpoint(name=f"fix {tracks.frames[i]}", coords=[(float(lon), float(lat))],
                               description=tracks.pipelines[i])  # fmt: skip
            when = tracks.utc[i]
            if when is not None:
                p.timestamp.when = when.isoformat().replace("+00:00", "Z")
    if every:
        ell = kml.newfolder(name="fused 95 % ellipses")
        for i in range(0, len(tracks.frames), every):
            ring = _ring_lonlat(tracks, i)
            if ring is not None:
                a, b, az = tracks.ellipses[i]
                poly = ell.newpolygon(name=f"frame {tracks.frames[i]}", outerboundaryis=ring,
                                      description=f"{a:.2f} x {b:.2f} m, azimuth {az:.1f} deg")  # fmt: skip
                poly.style.polystyle.color = simplekml.Color.changealphaint(
                    60, simplekml.Color.blue
                )
    kml.save(str(path))


def _csv(tracks: Tracks, path: Path, every: int) -> None:
    cols = ["frame", "time_s", "time_utc", "pipeline", "fix_valid", "fix_reason", "fusion_status"]
    for k in TRACKS:
        cols += [f"{k}_lon", f"{k}_lat", f"{k}_easting", f"{k}_northing"]
    cols += ["ellipse95_semi_major_m", "ellipse95_semi_minor_m", "ellipse95_azimuth_deg"]

    def f(v: float, d: int) -> str:
        return "" if not math.isfinite(v) else f"{v:.{d}f}"

    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for i in range(len(tracks.frames)):
            t = tracks.utc[i]
            row = [tracks.frames[i], f(tracks.time_s[i], 6),
                   "" if t is None else t.isoformat().replace("+00:00", "Z"), tracks.pipelines[i],
                   int(tracks.fix_valid[i]), tracks.fix_reason[i], tracks.status[i]]  # fmt: skip
            for k in TRACKS:
                (lon, lat), (e, n) = tracks.lonlat[k][i], tracks.xy[k][i]
                row += [f(lon, 9), f(lat, 9), f(e, 3), f(n, 3)]
            row += [f(v, 3) for v in tracks.ellipses[i]]
            w.writerow(row)
