"""What ``mlauvv land`` runs on: a synthetic descent spec or a folder of frames with GPS.

``synthetic`` or ``synthetic:seed=0,frames=40,baseline=0.1,width=640`` (keys: seed, frames,
baseline, width, start, end, offset, tilt, cell) -> :class:`SyntheticSequence`;
a folder holding images and a GPS CSV (Brighton's layout) -> motion-stereo pairs of consecutive
frames (:mod:`mlauvv.datasets.motion_stereo`).

A sequence yields frames with ``index, timestamp, left, right, camera, baseline, attitude`` and
answers ``truth(frame, box)`` (dict or None) and, where the scene is known, ``anchor``/``project``
for the ground square a tracker holds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mlauvv.errors import ConfigError, DataError
from mlauvv.framework.core.registry import registries
from mlauvv.framework.core.stereo_geometry import attitude_matrix, pixel_rays, project
from mlauvv.framework.core.types import CameraIntrinsics

SYNTHETIC_KEYS = {
    "seed": ("seed", int),
    "frames": ("n_frames", int),
    "baseline": ("baseline", float),
    "width": ("width", int),
    "start": ("start_height", float),
    "end": ("end_height", float),
    "offset": ("offset", float),
    "tilt": ("tilt_deg", float),
    "cell": ("cell", float),
}


def parse_synthetic_spec(spec: str) -> dict:
    """Keyword arguments of :func:`render_descent` from ``synthetic:key=value,...``."""
    _, _, rest = spec.partition(":")
    out: dict = {}
    for item in filter(None, (p.strip() for p in rest.split(","))):
        key, eq, val = item.partition("=")
        if not eq or key not in SYNTHETIC_KEYS:
            raise ConfigError(
                f"sequence {spec!r}: bad item {item!r}; use key=value with keys "
                f"{', '.join(SYNTHETIC_KEYS)}"
            )
        name, kind = SYNTHETIC_KEYS[key]
        try:
            out[name] = kind(val)
        except ValueError:
            raise ConfigError(
                f"sequence {spec!r}: {key} must be {kind.__name__}, got {val!r}"
            ) from None
    if out.get("seed", 0) < 0:
        raise ConfigError(f"sequence {spec!r}: seed must be >= 0, got {out['seed']}")
    return out


@dataclass(frozen=True)
class Anchor:
    """A level ground square the tracker holds: world centre (3,), side (m) and the world
    directions (2, 3) of its edges (the image axes of the frame it was taken in)."""

    centre: np.ndarray
    side_m: float
    axes: np.ndarray


class SyntheticSequence:
    """A rendered descent with full ground truth (distance, displacement, tracked square)."""

    has_scene = True

    def __init__(self, **kwargs) -> None:
        from mlauvv.datasets.synthetic_stereo import DEFAULT_CAMERA, render_descent

        width = kwargs.pop("width", 640)
        if not 64 <= width <= 4096:
            raise ConfigError(f"synthetic sequence: width must be 64..4096, got {width}")
        s = width / DEFAULT_CAMERA.width
        cam = CameraIntrinsics(
            fx=DEFAULT_CAMERA.fx * s,
            fy=DEFAULT_CAMERA.fy * s,
            cx=(width - 1) / 2,
            cy=(round(DEFAULT_CAMERA.height * s) - 1) / 2,
            width=width,
            height=round(DEFAULT_CAMERA.height * s),
        )
        self.descent = render_descent(camera=cam, **kwargs)
        self.name = self.descent.name
        self.config = {"kind": "synthetic", "width": width, **kwargs}

    def __len__(self) -> int:
        return len(self.descent)

    def __iter__(self):
        return iter(self.descent)

    def truth(self, frame, box) -> dict | None:
        from mlauvv.datasets.synthetic_stereo import truth_at

        x, y, w, h = box
        return truth_at(frame, x + (w - 1) / 2, y + (h - 1) / 2)

    def target_box(self, frame, fraction: float = 0.5):
        """The pad-centred square of ``fraction`` times the pad side, as a box, and inside."""
        from mlauvv.datasets.synthetic_stereo import target_box_in_view

        side = fraction * self.descent.scene.pad_size
        return target_box_in_view(
            self.descent.scene, side, frame.camera, frame.centre, attitude_matrix(*frame.attitude)
        )

    def anchor(self, frame, box) -> Anchor:
        """The ground square seen in ``box`` (its centre's scene point, its width in metres)."""
        x, y, w, h = box
        cam = frame.camera
        u, v = x + (w - 1) / 2, y + (h - 1) / 2
        z = float(frame.depth[min(round(v), cam.height - 1), min(round(u), cam.width - 1)])
        ray = pixel_rays(u, v, cam.fx, cam.fy, cam.cx, cam.cy)
        r_wc = attitude_matrix(*frame.attitude)
        centre = frame.centre + r_wc @ ray * z
        axes = r_wc[:, :2].T.copy()
        axes[:, 2] = 0.0
        axes /= np.linalg.norm(axes, axis=1, keepdims=True)
        return Anchor(centre=centre, side_m=float(w * z / cam.fx), axes=axes)

    def project(self, frame, anchor: Anchor):
        """Box of the level square ``anchor`` in ``frame`` (clipped) and whether it is inside."""
        c, s, (e1, e2) = anchor.centre, anchor.side_m / 2, anchor.axes
        corners = np.array([c + a * s * e1 + b * s * e2 for a in (-1, 1) for b in (-1, 1)])
        uv = project(corners, frame.centre, attitude_matrix(*frame.attitude), frame.camera.K)
        cam = frame.camera
        x0, y0 = np.floor(uv.min(axis=0)).astype(int)
        x1, y1 = np.ceil(uv.max(axis=0)).astype(int)
        inside = x0 >= 0 and y0 >= 0 and x1 < cam.width and y1 < cam.height
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, cam.width - 1), min(y1, cam.height - 1)
        return (int(x0), int(y0), int(max(x1 - x0, 1)), int(max(y1 - y0, 1))), bool(inside)


def open_sequence(spec: str):
    """A landing sequence from a spec string (see the module docstring and ``readers.py``)."""
    # Readers of the ``flights`` space with a ``sequence`` method; plugins are asked first.
    for reader in registries().flights.providers("sequence"):
        if reader.accepts(spec):
            return reader.sequence(spec)
    raise DataError(f"sequence {spec!r}: no such folder (and not a 'synthetic:key=value,...' spec)")


def finite_or_none(v) -> float | None:
    """JSON-friendly float: NaN and infinities become None."""
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None
