"""``sensor_msgs`` Image and CompressedImage messages as OpenCV arrays (uint8 BGR or gray)."""

from __future__ import annotations

from typing import Any

import numpy as np

from mlauvv.errors import ImageReadError

_CV_BAYER = {
    "bayer_rggb8": "COLOR_BayerBG2BGR",  # OpenCV names Bayer patterns by the second row
    "bayer_bggr8": "COLOR_BayerRG2BGR",
    "bayer_gbrg8": "COLOR_BayerGR2BGR",
    "bayer_grbg8": "COLOR_BayerGB2BGR",
}


def decode_image(msg: Any, msgtype: str, *, where: str) -> np.ndarray:
    """A ``sensor_msgs`` Image or CompressedImage as a uint8 BGR or gray array (OpenCV order)."""
    import cv2

    if msgtype.endswith("CompressedImage"):
        buf = np.frombuffer(bytes(msg.data), np.uint8)
        img = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED) if buf.size else None
        if img is None:
            raise ImageReadError(f"{where}: cannot decode compressed image ({msg.format!r})")
        if img.dtype != np.uint8:
            img = (img // 256).astype(np.uint8) if img.dtype == np.uint16 else img.astype(np.uint8)
        if img.ndim == 3 and img.shape[2] == 4:
            img = cv2.cvtColor(img, cv2.COLOR_BGRA2BGR)
        return img
    enc = str(msg.encoding).lower()
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.frombuffer(bytes(msg.data), np.uint8)
    chans = {"mono8": 1, "8uc1": 1, "rgb8": 3, "bgr8": 3, "8uc3": 3, "rgba8": 4, "bgra8": 4,
             "mono16": 1, "16uc1": 1, **{k: 1 for k in _CV_BAYER}}  # fmt: skip
    if enc not in chans:
        raise ImageReadError(f"{where}: image encoding {msg.encoding!r} is not supported")
    depth = 2 if enc in ("mono16", "16uc1") else 1
    if h < 1 or w < 1 or step < w * chans[enc] * depth or data.size < step * h:
        raise ImageReadError(f"{where}: image {w}x{h} step {step} holds {data.size} bytes")
    rows = data[: step * h].reshape(h, step)[:, : w * chans[enc] * depth]
    if depth == 2:
        dt = ">u2" if msg.is_bigendian else "<u2"
        return (rows.copy().view(dt).reshape(h, w) >> 8).astype(np.uint8)
    img = rows.reshape(h, w, chans[enc]) if chans[enc] > 1 else rows.reshape(h, w)
    if enc in _CV_BAYER:
        return cv2.cvtColor(np.ascontiguousarray(img), getattr(cv2, _CV_BAYER[enc]))
    conv = {"rgb8": cv2.COLOR_RGB2BGR, "rgba8": cv2.COLOR_RGBA2BGR, "bgra8": cv2.COLOR_BGRA2BGR}
    if enc in conv:
        return cv2.cvtColor(np.ascontiguousarray(img), conv[enc])
    return np.ascontiguousarray(img)
