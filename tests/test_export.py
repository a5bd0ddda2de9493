"""``mlauvv export``: tracks in WGS84 read back with gpxpy, the XML parser, csv and RFC 7946 rules."""

from __future__ import annotations

import csv
import itertools
import json
import math
import xml.etree.ElementTree as ET

import gpxpy
import numpy as np
import pytest
from pyproj import Transformer

from mlauvv.cli import main
from mlauvv.framework.core.types import Flight, ReferenceMap
from mlauvv.framework.runlog.geo import CHI2_2DOF_95, ellipse_ring, signed_area
from mlauvv.framework.runlog.writer import read_run
from recording_helpers import fly_and_record, line_flight

TO_LL = Transformer.from_crs("EPSG:32617", "EPSG:4326", always_xy=True)


@pytest.fixture(scope="module")
def run_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("export") / "run.mcap"
    fly_and_record(path, line_flight(8))
    return path


def _export(run_path, tmp_path, fmt, *extra):
    out = tmp_path / f"run.{fmt}"
    assert main(["export", str(run_path), "--format", fmt, "--out", str(out), *extra]) == 0
    return out


def _positions(geom):
    c = geom["coordinates"]
    return {
        "Point": lambda: [c],
        "LineString": lambda: c,
        "MultiLineString": lambda: [p for line in c for p in line],
        "Polygon": lambda: [p for ring in c for p in ring],
    }[geom["type"]]()


def _inside(pt, ring):
    x, y, hit = pt[0], pt[1], False
    for (x1, y1), (x2, y2) in itertools.pairwise(ring):
        if (y1 > y) != (y2 > y) and x < x1 + (y - y1) * (x2 - x1) / (y2 - y1):
            hit = not hit
    return hit


def test_geojson_follows_rfc7946(run_path, tmp_path):
    doc = json.loads(_export(run_path, tmp_path, "geojson").read_text())
    run = read_run(run_path)
    assert doc["type"] == "FeatureCollection" and "crs" not in doc  # RFC 7946 4: WGS84 only
    feats = doc["features"]
    for f in feats:
        assert f["type"] == "Feature" and isinstance(f["properties"], dict)
        for p in _positions(f["geometry"]):
            assert len(p) == 2 and -180 <= p[0] <= 180 and -90 <= p[1] <= 90
    lines = {f["properties"]["track"]: f for f in feats if f["geometry"]["type"] == "LineString"}
    assert set(lines) == {"truth", "vo", "estimate"}
    # [longitude, latitude] order (RFC 7946 3.1.1): the truth matches pyproj's transform.
    for p, xy in zip(lines["truth"]["geometry"]["coordinates"], run.truth, strict=True):
        assert p == pytest.approx(TO_LL.transform(*xy), abs=1e-8)
    est = [
        f
        for f in feats
        if f["properties"]["track"] == "estimate" and f["geometry"]["type"] == "Point"
    ]
    ells = [f for f in feats if f["properties"]["track"] == "ellipse95"]
    assert len(est) == len(ells) == len(run)
    for e, poly, cov in zip(est, ells, run.covariance, strict=True):
        ring = poly["geometry"]["coordinates"][0]
        assert ring[0] == ring[-1] and len(ring) >= 4  # closed linear ring (3.1.6)
        assert signed_area(np.array(ring)) > 0  # exterior ring counter-clockwise (right-hand rule)
        assert _inside(e["geometry"]["coordinates"], ring)
        a = e["properties"]["ellipse95_semi_major_m"]
        assert a == pytest.approx(math.sqrt(CHI2_2DOF_95 * np.linalg.eigvalsh(cov)[1]), abs=2e-3)
        assert e["properties"]["ellipse95_semi_minor_m"] <= a
        assert e["properties"]["time"] is None  # this flight has no date


def test_ellipse_ring_is_counter_clockwise_and_has_the_95_percent_axes():
    cov = np.array([[9.0, 3.0], [3.0, 4.0]])
    ring = ellipse_ring([10.0, 20.0], cov, n=720)
    assert signed_area(ring) > 0 and np.allclose(ring[0], ring[-1])
    d = ring[:-1] - [10.0, 20.0]
    # Every point lies on the chi2(2) 95 % contour of the covariance.
    m = np.einsum("ij,jk,ik->i", d, np.linalg.inv(cov), d)
    np.testing.assert_allclose(m, CHI2_2DOF_95, rtol=1e-9)


def test_gpx_reads_back_with_gpxpy(run_path, tmp_path):
    g = gpxpy.parse(_export(run_path, tmp_path, "gpx").read_text())
    run = read_run(run_path)
    assert [t.name for t in g.tracks] == ["ground truth", "VO alone", "fused estimate"]
    est = g.tracks[2].segments[0].points
    assert len(est) == len(run)
    for pt, xy in zip(est, run.estimate, strict=True):
        assert (pt.longitude, pt.latitude) == pytest.approx(TO_LL.transform(*xy), abs=1e-9)
        assert pt.time is None and "95% ellipse" in pt.comment
    fixes = [f for f in run.fixes if f.valid or f.reason.startswith("gated")]
    assert len(g.waypoints) == len(fixes) > 0
    assert all(w.name.startswith("fix ") for w in g.waypoints)


def test_kml_has_lon_lat_lines_fixes_and_ellipse_polygons(run_path, tmp_path):
    root = ET.parse(_export(run_path, tmp_path, "kml", "--ellipse-every", "2")).getroot()
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    marks = root.findall(".//k:Placemark", ns)
    lines = {
        m.findtext("k:name", namespaces=ns): m
        for m in marks
        if m.find(".//k:LineString", ns) is not None
    }
    assert set(lines) == {"ground truth", "VO alone", "fused estimate"}
    run = read_run(run_path)
    coords = lines["ground truth"].findtext(".//k:coordinates", namespaces=ns).split()
    first = [float(v) for v in coords[0].split(",")[:2]]
    assert first == pytest.approx(TO_LL.transform(*run.truth[0]), abs=1e-8)  # KML is lon,lat
    polys = root.findall(".//k:Polygon", ns)
    assert len(polys) == len(range(0, len(run), 2))


def test_csv_has_one_row_per_frame(run_path, tmp_path):
    rows = list(csv.DictReader(_export(run_path, tmp_path, "csv").open()))
    run = read_run(run_path)
    assert [int(r["frame"]) for r in rows] == run.frames
    r = rows[3]
    assert (float(r["estimate_lon"]), float(r["estimate_lat"])) == pytest.approx(
        TO_LL.transform(*run.estimate[3]), abs=1e-8
    )
    assert float(r["estimate_easting"]) == pytest.approx(run.estimate[3][0], abs=1e-3)
    assert r["pipeline"] and r["time_utc"] == ""


def test_a_run_without_crs_is_refused_unless_one_is_given(tmp_path, capsys):
    fl = line_flight(2)
    ref = ReferenceMap(fl.reference.image, fl.reference.transform, None)
    path = tmp_path / "nocrs.mcap"
    fly_and_record(path, Flight(fl.records, fl._loader, ref, name="x", crs=None))
    assert read_run(path).metadata["flight"]["crs"] is None
    assert main(["export", str(path), "--out", str(tmp_path / "x.gpx")]) == 2
    assert "names no CRS" in capsys.readouterr().err
    assert main(["export", str(path), "--out", str(tmp_path / "x.gpx"), "--crs", "EPSG:32617"]) == 0


def test_unknown_format_is_one_line(run_path, tmp_path, capsys):
    assert main(["export", str(run_path), "--out", str(tmp_path / "x.shp")]) == 2
    assert "cannot tell the format" in capsys.readouterr().err
    assert main(["export", str(run_path), "--format", "shp", "--out", str(tmp_path / "x")]) == 2
