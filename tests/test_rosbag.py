"""ROS 2 bags as flights: rosbags-written bags -> flight import -> fly -> export -> gpxpy."""

from __future__ import annotations

import math

import gpxpy
import numpy as np
import pytest
from mcap.reader import make_reader

from mlauvv.cli import main
from mlauvv.datasets import load_flight
from mlauvv.datasets.importer import FlightImportWarning
from mlauvv.datasets.rosbag import bag_kind, heading_from_quaternion
from mlauvv.datasets.rosbag_import import import_bag
from mlauvv.errors import DataError, InputError
from rosbag_helpers import T0_NS, synthetic_bag


@pytest.fixture(scope="module")
def mcap_bag(tmp_path_factory):
    return synthetic_bag(tmp_path_factory.mktemp("bag"), n_frames=6)


def _imported(bag, ref, **kw):
    kw.setdefault("ground_elevation", 100.0)
    result, found, chosen = import_bag(bag, reference=ref, **kw)
    return result.flight, found, chosen


def test_bag_kind_tells_bags_from_run_logs_and_other_files(mcap_bag, tmp_path):
    bag, ref, _ = mcap_bag
    assert bag_kind(bag) == "mcap" and bag_kind(next(bag.glob("*.mcap"))) == "mcap"
    assert bag_kind(ref) is None and bag_kind(tmp_path) is None
    from recording_helpers import fly_and_record, line_flight

    run = tmp_path / "run.mcap"
    fly_and_record(run, line_flight(2))
    assert bag_kind(run) is None  # an mlauvv run log is MCAP too, but not a bag


def test_flight_info_on_a_bag_says_it_is_one_and_how_to_import_it(mcap_bag, capsys):
    bag, _, _ = mcap_bag
    f = next(bag.glob("*.mcap"))
    for target in (f, bag):
        assert main(["flight", "info", str(target)]) == 2
        err = " ".join(capsys.readouterr().err.split())
        assert "is a ROS 2 bag (mcap storage)" in err and f"mlauvv flight import {target}" in err
        assert "TOML" not in err


@pytest.mark.parametrize(
    "storage, compressed, attitude",
    [
        ("mcap", False, "quaternion"),
        ("sqlite3", True, "imu"),
        ("mcap", True, "imu"),
        ("sqlite3", False, "quaternion"),
        ("ros1", True, "imu"),
    ],
)
def test_import_streams_frames_from_the_bag_with_positions_headings_and_time(
    tmp_path, storage, compressed, attitude
):
    bag, ref, orig = synthetic_bag(
        tmp_path, n_frames=4, storage=storage, compressed=compressed, attitude=attitude
    )
    assert bag_kind(bag) == storage
    flight, found, chosen = _imported(bag, ref)
    assert chosen == {
        "image": "/camera/image",
        "gnss": "/gnss/fix",
        "info": "/camera/camera_info",
        "attitude": "/attitude",
    }
    assert {t.name for t in found} == set(chosen.values())
    assert len(flight) == 4 and flight.crs == orig.crs and flight.reference is not None
    for i in range(4):
        got, want = flight[i], orig[i]
        np.testing.assert_array_equal(got.image, want.image)  # raw and PNG-compressed: lossless
        np.testing.assert_allclose(got.record.position, want.record.position, atol=1e-4)
        assert got.record.heading == pytest.approx(want.record.heading % 360.0, abs=1e-3)
        assert got.record.altitude == pytest.approx(want.record.altitude, abs=1e-3)
        assert got.record.camera == want.record.camera
        assert got.record.timestamp == pytest.approx(want.record.timestamp)
    assert flight.metadata["time_origin_ns"] == T0_NS
    assert flight.metadata["time_origin"] == "2013-06-12T12:54:13Z"


def test_a_bag_without_gnss_is_refused_naming_what_is_missing(tmp_path, capsys):
    bag, ref, _ = synthetic_bag(tmp_path, n_frames=2, with_gnss=False)
    with pytest.raises(
        DataError, match=r"no GNSS topic \(sensor_msgs/msg/NavSatFix\).*/camera/image"
    ):
        import_bag(bag, reference=ref, altitude=50.0)
    assert main(["flight", "import", str(bag), "--altitude", "50"]) == 2
    err = capsys.readouterr().err
    assert "no GNSS topic" in err and err.count("\n") == 1
    assert not (bag / "flight.toml").exists()


def test_a_gnss_fix_off_the_globe_is_refused_naming_topic_and_time(tmp_path, capsys):
    bag, ref, _ = synthetic_bag(tmp_path, n_frames=2, bad_latitude_at=1)
    with pytest.raises(DataError, match=r"/gnss/fix at \d+ ns: NavSatFix latitude 412.5"):
        import_bag(bag, reference=ref, altitude=50.0)
    assert main(["flight", "import", str(bag), "--altitude", "50"]) == 2
    err = capsys.readouterr().err
    assert "off the globe" in err and err.count("\n") == 1
    assert not (bag / "flight.toml").exists()


def test_topics_can_be_named_and_wrong_names_or_types_are_refused(mcap_bag, tmp_path):
    bag, _ref, _ = mcap_bag
    with pytest.raises(InputError, match="no such topic"):
        import_bag(bag, out=tmp_path / "a.toml", topics={"image": "/nope"}, altitude=50.0)
    with pytest.raises(InputError, match="is sensor_msgs/msg/NavSatFix; expected"):
        import_bag(bag, out=tmp_path / "b.toml", topics={"image": "/gnss/fix"}, altitude=50.0)
    res, _, chosen = import_bag(
        bag, out=tmp_path / "c.toml", topics={"attitude": "/attitude"}, altitude=50.0
    )
    assert chosen["attitude"] == "/attitude" and res.flight.records[0].altitude == 50.0


def test_altitude_and_camera_must_come_from_somewhere(tmp_path):
    bag, _ref, _orig = synthetic_bag(tmp_path, n_frames=2, with_info=False, attitude="none")
    with pytest.raises(InputError, match="--altitude M"):
        import_bag(bag, out=tmp_path / "a.toml")
    no_attitude = pytest.warns(FlightImportWarning, match="no attitude topic")
    with no_attitude, pytest.raises(InputError, match="no CameraInfo"):
        import_bag(bag, out=tmp_path / "b.toml", altitude=60.0)
    with pytest.warns(FlightImportWarning, match="no attitude topic"):
        res, _, chosen = import_bag(
            bag, out=tmp_path / "c.toml", altitude=60.0, focal_mm=4.0, sensor_mm=(6.0, None)
        )
    cam = res.flight.records[0].camera
    assert chosen["attitude"] is None and res.flight.records[0].heading is None
    assert cam.fx == pytest.approx(4.0 / 6.0 * 360)
    assert any("no attitude topic" in w for w in res.warnings)


def test_heading_from_enu_quaternion_is_clockwise_from_north():
    def q(yaw_deg):
        y = math.radians(yaw_deg)
        return 0.0, 0.0, math.sin(y / 2), math.cos(y / 2)

    assert heading_from_quaternion(*q(90)) == pytest.approx(0.0)  # facing north
    assert heading_from_quaternion(*q(0)) == pytest.approx(90.0)  # east
    assert heading_from_quaternion(*q(-90)) == pytest.approx(180.0)


def test_bag_to_flight_import_to_fly_to_gpx_read_back_with_gpxpy(tmp_path, capsys):
    bag, ref, orig = synthetic_bag(tmp_path, n_frames=6, storage="sqlite3", compressed=True)
    assert (
        main(["flight", "import", str(bag), "--reference", str(ref), "--ground-elevation", "100"])
        == 0
    )
    out = capsys.readouterr().out
    assert "/camera/image" in out and "sensor_msgs/msg/CompressedImage" in out and "image" in out
    run = tmp_path / "run.mcap"
    assert main(["fly", str(bag), "--particles", "200", "--out", str(run)]) == 0
    with open(run, "rb") as fh:
        stats = make_reader(fh).get_summary().statistics
    assert stats.message_start_time == T0_NS  # Foxglove shows 2013-06-12, not 1970
    gpx_path = tmp_path / "run.gpx"
    assert main(["export", str(run), "--format", "gpx", "--out", str(gpx_path)]) == 0
    g = gpxpy.parse(gpx_path.read_text())
    names = [t.name for t in g.tracks]
    assert names == ["ground truth", "VO alone", "fused estimate"]
    truth = g.tracks[0].segments[0].points
    assert len(truth) == 6 and len(g.waypoints) <= 6
    from pyproj import Transformer

    to_ll = Transformer.from_crs(orig.crs, "EPSG:4326", always_xy=True)
    for pt, rec in zip(truth, orig.records, strict=True):
        lon, lat = to_ll.transform(*rec.position)
        assert (pt.longitude, pt.latitude) == pytest.approx((lon, lat), abs=1e-8)
        assert pt.time.year == 2013 and pt.time.tzinfo is not None
    assert truth[1].time_difference(truth[0]) == pytest.approx(1.0)
    est = g.tracks[2].segments[0].points
    assert "95% ellipse" in est[0].comment
    # The flight flew: the fused track stays near the truth (the synthetic flight is easy).
    d = [pt.distance_2d(tp) for pt, tp in zip(est, truth, strict=True)]
    assert max(d) < 25.0


def test_manifest_with_a_bag_needs_its_topic_and_size(mcap_bag, tmp_path):
    bag, _ref, _ = mcap_bag
    res, _, _ = import_bag(bag, out=tmp_path / "m.toml", altitude=50.0)
    text = res.manifest.read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace('topic = "/camera/image"\n', ""))
    (tmp_path / "bad_poses.csv").write_text(res.poses_csv.read_text())
    with pytest.raises(DataError, match="bag and topic go together"):
        load_flight(bad)


def _image_msg(arr, encoding, *, bigendian=0):
    from rosbags.typesys import Stores, get_typestore

    M = get_typestore(Stores.ROS2_HUMBLE).types
    h, w = arr.shape[:2]
    header = M["std_msgs/msg/Header"](
        stamp=M["builtin_interfaces/msg/Time"](sec=1, nanosec=0), frame_id="c"
    )
    raw = np.ascontiguousarray(arr)
    return M["sensor_msgs/msg/Image"](header=header, height=h, width=w, encoding=encoding,
                                      is_bigendian=bigendian, step=raw.strides[0],
                                      data=raw.view(np.uint8).ravel())  # fmt: skip


def test_raw_image_encodings_decode_to_opencv_order():
    import cv2

    from mlauvv.datasets.rosbag_image import decode_image
    from mlauvv.errors import ImageReadError

    rng = np.random.default_rng(0)
    bgr = rng.integers(0, 256, (6, 8, 3), dtype=np.uint8)
    T = "sensor_msgs/msg/Image"
    np.testing.assert_array_equal(decode_image(_image_msg(bgr, "bgr8"), T, where="x"), bgr)
    np.testing.assert_array_equal(
        decode_image(_image_msg(bgr[:, :, ::-1], "rgb8"), T, where="x"), bgr
    )
    rgba = np.dstack([bgr[:, :, ::-1], np.full((6, 8), 255, np.uint8)])
    np.testing.assert_array_equal(decode_image(_image_msg(rgba, "rgba8"), T, where="x"), bgr)
    m16 = rng.integers(0, 65536, (6, 8), dtype=np.uint16)
    np.testing.assert_array_equal(
        decode_image(_image_msg(m16, "mono16"), T, where="x"), (m16 >> 8).astype(np.uint8)
    )
    big = m16.astype(">u2")
    np.testing.assert_array_equal(
        decode_image(_image_msg(big, "mono16", bigendian=1), T, where="x"),
        (m16 >> 8).astype(np.uint8),
    )
    bayer = rng.integers(0, 256, (6, 8), dtype=np.uint8)
    want = cv2.cvtColor(bayer, cv2.COLOR_BayerBG2BGR)
    np.testing.assert_array_equal(
        decode_image(_image_msg(bayer, "bayer_rggb8"), T, where="x"), want
    )
    with pytest.raises(ImageReadError, match="encoding 'yuv422' is not supported"):
        decode_image(_image_msg(bayer, "yuv422"), T, where="x")
    short = _image_msg(bayer, "mono8")
    short.height = 60
    with pytest.raises(ImageReadError, match="image 8x60"):
        decode_image(short, T, where="x")
