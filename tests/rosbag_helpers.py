"""ROS 2 bags written with ``rosbags`` from a synthetic flight, for the bag import tests."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
from pyproj import Transformer
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from mlauvv.datasets.folder import _write_reference
from mlauvv.datasets.synthetic import render_flight

T0_NS = 1_371_041_653_000_000_000  # 2013-06-12 12:54:13 UTC, a Seneca-like date


def synthetic_bag(
    out: Path,
    *,
    n_frames: int = 6,
    storage: str = "mcap",
    compressed: bool = False,
    with_gnss: bool = True,
    with_info: bool = True,
    attitude: str = "quaternion",
    seed: int = 1,
    bad_latitude_at: int | None = None,
) -> tuple[Path, Path, object]:
    """Write the synthetic ``small`` flight of ``seed`` as a ROS 2 bag folder in ``out``.

    ``storage``: ``mcap`` or ``sqlite3`` (a rosbag2 folder), or ``ros1`` (a ROS 1 ``.bag`` file).
    Returns ``(bag, reference image, flight)``. Frames at 1 s, GNSS at 2 Hz between and
    around them, attitude (``quaternion``: QuaternionStamped, ``imu``: Imu, ``none``) at 2 Hz.
    ``bad_latitude_at``: index of a GNSS message whose latitude is written off the globe.
    """
    flight = render_flight(seed=seed, preset="small", n_frames=n_frames)
    ros1 = storage == "ros1"
    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    M = ts.types
    ser = ts.serialize_ros1 if ros1 else ts.serialize_cdr
    Header, Time = M["std_msgs/msg/Header"], M["builtin_interfaces/msg/Time"]
    to_ll = Transformer.from_crs(flight.crs, "EPSG:4326", always_xy=True)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    bag = out / ("flight.bag" if ros1 else f"flight_{storage}")

    def header(t_ns: int, frame: str = "camera"):
        stamp = Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9)
        return (
            Header(seq=0, stamp=stamp, frame_id=frame)
            if ros1
            else Header(stamp=stamp, frame_id=frame)
        )

    recs = flight.records
    t_img = [T0_NS + round(r.timestamp * 1e9) for r in recs]
    with Writer1(bag) if ros1 else Writer(bag, version=9, storage_plugin=plugin) as w:
        img_type = "sensor_msgs/msg/CompressedImage" if compressed else "sensor_msgs/msg/Image"
        c_img = w.add_connection("/camera/image", img_type, typestore=ts)
        c_gnss = (
            w.add_connection("/gnss/fix", "sensor_msgs/msg/NavSatFix", typestore=ts)
            if with_gnss
            else None
        )
        c_info = (
            w.add_connection("/camera/camera_info", "sensor_msgs/msg/CameraInfo", typestore=ts)
            if with_info
            else None
        )
        att_type = {
            "quaternion": "geometry_msgs/msg/QuaternionStamped",
            "imu": "sensor_msgs/msg/Imu",
        }.get(attitude)
        c_att = w.add_connection("/attitude", att_type, typestore=ts) if att_type else None
        # Poses at half-frame steps so that frames are interpolated between fixes.
        pos = np.array([r.position for r in recs])
        heads = np.array([r.heading for r in recs])
        alts = np.array([r.altitude for r in recs])
        t_s = np.array([r.timestamp for r in recs])
        t_half = np.arange(t_s[0] - 0.5, t_s[-1] + 0.75, 0.5)
        for j, t in enumerate(t_half):
            t_ns = T0_NS + round(t * 1e9)
            e = np.interp(t, t_s, pos[:, 0])
            n = np.interp(t, t_s, pos[:, 1])
            if c_gnss is not None:
                lon, lat = to_ll.transform(e, n)
                if j == bad_latitude_at:
                    lat = 412.5
                status = M["sensor_msgs/msg/NavSatStatus"](status=0, service=1)
                fix = M["sensor_msgs/msg/NavSatFix"](
                    header=header(t_ns, "gps"), status=status, latitude=lat, longitude=lon,
                    altitude=float(np.interp(t, t_s, alts)) + 100.0,
                    position_covariance=np.zeros(9), position_covariance_type=0,
                )  # fmt: skip
                w.write(c_gnss, t_ns, ser(fix, "sensor_msgs/msg/NavSatFix"))
            if c_att is not None:
                h = float(np.interp(t, t_s, np.degrees(np.unwrap(np.radians(heads)))))
                yaw = math.radians(90.0 - h)
                q = M["geometry_msgs/msg/Quaternion"](
                    x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)
                )
                if attitude == "imu":
                    V = M["geometry_msgs/msg/Vector3"]
                    msg = M["sensor_msgs/msg/Imu"](
                        header=header(t_ns, "imu"), orientation=q, orientation_covariance=np.zeros(9),
                        angular_velocity=V(x=0.0, y=0.0, z=0.0), angular_velocity_covariance=np.zeros(9),
                        linear_acceleration=V(x=0.0, y=0.0, z=9.81), linear_acceleration_covariance=np.zeros(9),
                    )  # fmt: skip
                else:
                    msg = M["geometry_msgs/msg/QuaternionStamped"](
                        header=header(t_ns, "body"), quaternion=q
                    )
                w.write(c_att, t_ns, ser(msg, att_type))
        cam = recs[0].camera
        for i, t_ns in enumerate(t_img):
            img = flight[i].image
            if c_info is not None and i == 0:
                kk = np.array([cam.fx, 0, cam.cx, 0, cam.fy, cam.cy, 0, 0, 1], float)
                mats = {"d": np.zeros(5), "k": kk, "r": np.eye(3).ravel(), "p": np.zeros(12)}
                if ros1:  # ROS 1 spells the matrices in capitals
                    mats = {k.upper(): v for k, v in mats.items()}
                info = M["sensor_msgs/msg/CameraInfo"](
                    header=header(t_ns), height=cam.height, width=cam.width, distortion_model="plumb_bob",
                    **mats, binning_x=0, binning_y=0,
                    roi=M["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False),
                )  # fmt: skip
                w.write(c_info, t_ns, ser(info, "sensor_msgs/msg/CameraInfo"))
            if compressed:
                ok, buf = cv2.imencode(".png", img)
                assert ok
                msg = M["sensor_msgs/msg/CompressedImage"](
                    header=header(t_ns), format="png", data=buf.ravel()
                )
            else:
                rgb = cv2.cvtColor(img, cv2.COLOR_BGR2RGB) if img.ndim == 3 else img
                enc, ch = ("rgb8", 3) if img.ndim == 3 else ("mono8", 1)
                msg = M["sensor_msgs/msg/Image"](
                    header=header(t_ns), height=img.shape[0], width=img.shape[1], encoding=enc,
                    is_bigendian=0, step=img.shape[1] * ch, data=np.ascontiguousarray(rgb).ravel(),
                )  # fmt: skip
            w.write(c_img, t_ns, ser(msg, img_type))
    (out / "mapdata").mkdir(exist_ok=True)
    table = _write_reference(flight.reference, out / "mapdata")
    return bag, out / "mapdata" / table["image"], flight
