"""A synthetic world with height, seen by a rectified stereo rig during a descent.

The scene (:mod:`mlauvv.datasets.stereo_scene`) is a height map on a regular ground grid (flat
landing pads, boxes, trees as domes, ramps) with an albedo map and a band-limited fractal
texture; views are ray-cast exactly against it. Here: the rig, pairs, descents and truth.

Everything is deterministic per seed. Ground truth per frame: the left depth map, a safe-area
mask (flat, level, clear over the UAV footprint plus margin), the landing target's box in the
left image, its range, height and horizontal displacement.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np

from mlauvv.datasets.stereo_scene import StereoScene, make_scene, render_view, sample_grid
from mlauvv.errors import ConfigError
from mlauvv.framework.core.stereo_geometry import attitude_matrix, pixel_rays, project
from mlauvv.framework.core.types import CameraIntrinsics

__all__ = [  # the scene and the renderer are re-exported: one import for stereo data
    "DEFAULT_CAMERA",
    "StereoDescent",
    "StereoFrame",
    "StereoScene",
    "make_scene",
    "render_descent",
    "render_pair",
    "render_view",
    "target_box_in_view",
    "truth_at",
]

DEFAULT_CAMERA = CameraIntrinsics(fx=550.0, fy=550.0, cx=319.5, cy=239.5, width=640, height=480)
"""A 640x480 camera with a 60-degree horizontal field of view (a typical low-cost module)."""


@dataclass(frozen=True, eq=False)
class StereoFrame:
    """One rectified stereo pair with its pose and ground truth.

    ``left``/``right`` uint8 (H, W); ``depth`` float32 (H, W) left depth along the optical axis;
    ``safe`` bool (H, W); ``target_box`` (x, y, w, h) int pixels of the target square (clipped);
    ``target_range`` m from the left camera centre to the target centre; ``target_height`` m
    above the pad; ``target_horizontal`` m; ``target_offset`` (d_east, d_north) m;
    ``attitude`` (roll, pitch, yaw) deg; ``centre`` (3,) world position of the left camera.
    """

    index: int
    timestamp: float
    left: np.ndarray
    right: np.ndarray
    camera: CameraIntrinsics
    baseline: float
    attitude: tuple[float, float, float]
    centre: np.ndarray
    altitude: float
    depth: np.ndarray
    safe: np.ndarray
    target_box: tuple[int, int, int, int]
    target_centre_px: tuple[float, float]
    target_range: float
    target_height: float
    target_horizontal: float
    target_offset: tuple[float, float]
    target_visible: bool
    extras: dict = field(default_factory=dict)


def target_box_in_view(
    scene: StereoScene, side: float, camera: CameraIntrinsics, centre: np.ndarray, r_wc: np.ndarray
) -> tuple[tuple[int, int, int, int], bool]:
    """Image box of the target square of ``side`` m (clipped) and whether it lies wholly inside."""
    tx, ty = scene.target
    s = side / 2
    corners = np.array(
        [
            [tx - s, ty - s, scene.target_z],
            [tx + s, ty - s, scene.target_z],
            [tx + s, ty + s, scene.target_z],
            [tx - s, ty + s, scene.target_z],
        ]
    )
    uv = project(corners, centre, r_wc, camera.K)
    x0, y0 = np.floor(uv.min(axis=0)).astype(int)
    x1, y1 = np.ceil(uv.max(axis=0)).astype(int)
    inside = x0 >= 0 and y0 >= 0 and x1 < camera.width and y1 < camera.height
    x0, y0 = max(x0, 0), max(y0, 0)
    x1, y1 = min(x1, camera.width - 1), min(y1, camera.height - 1)
    return (int(x0), int(y0), int(max(x1 - x0, 0)), int(max(y1 - y0, 0))), bool(inside)


def render_pair(
    scene: StereoScene,
    *,
    camera: CameraIntrinsics,
    baseline: float,
    centre: np.ndarray,
    attitude: tuple[float, float, float],
    rng: np.random.Generator,
    index: int = 0,
    timestamp: float = 0.0,
    target_side: float | None = None,
    noise: float = 2.0,
) -> StereoFrame:
    """Render the rectified pair seen from left-camera position ``centre`` (3,) m."""
    if not (baseline > 0 and math.isfinite(baseline)):
        raise ConfigError(f"synthetic stereo: baseline must be positive, got {baseline!r}")
    centre = np.asarray(centre, dtype=float)
    r_wc = attitude_matrix(*attitude)
    left, depth, gx, gy = render_view(scene, camera, centre, r_wc, rng, noise=noise)
    right, _, _, _ = render_view(
        scene, camera, centre + r_wc[:, 0] * baseline, r_wc, rng, noise=noise
    )
    col, row = scene.grid(gx, gy)
    safe = sample_grid(scene.safe.astype(np.uint8), col, row, nearest=True).astype(bool)
    side = scene.pad_size if target_side is None else target_side
    box, visible = target_box_in_view(scene, side, camera, centre, r_wc)
    tgt = np.array([scene.target[0], scene.target[1], scene.target_z])
    uv = project(tgt[None], centre, r_wc, camera.K)[0]
    off = tgt - centre
    return StereoFrame(
        index=index,
        timestamp=timestamp,
        left=left,
        right=right,
        camera=camera,
        baseline=float(baseline),
        attitude=(float(attitude[0]), float(attitude[1]), float(attitude[2])),
        centre=centre,
        altitude=float(centre[2]),
        depth=depth,
        safe=safe,
        target_box=box,
        target_centre_px=(float(uv[0]), float(uv[1])),
        target_range=float(np.linalg.norm(off)),
        target_height=float(-off[2]),
        target_horizontal=float(np.hypot(off[0], off[1])),
        target_offset=(float(off[0]), float(off[1])),
        target_visible=visible,
    )


class StereoDescent(Sequence[StereoFrame]):
    """A lazy descent towards the target pad: frame ``i`` is rendered on access (deterministic).

    The left camera moves on a straight line from ``start_height`` m, ``offset`` m away from the
    target horizontally, to ``end_height`` m above it; heights shrink geometrically (constant
    relative approach speed, as a controller landing on a distance estimate would fly).
    Attitude wobbles by up to ``tilt_deg``. ``cell`` is the height-map resolution (m); the
    texture is continuous, so a coarser grid only coarsens obstacle edges (tests use 0.04).
    """

    def __init__(
        self,
        *,
        seed: int = 0,
        n_frames: int = 40,
        baseline: float = 0.1,
        camera: CameraIntrinsics = DEFAULT_CAMERA,
        start_height: float = 6.0,
        end_height: float = 0.6,
        offset: float = 1.5,
        tilt_deg: float = 3.0,
        fps: float = 10.0,
        cell: float = 0.02,
    ) -> None:
        if n_frames < 1:
            raise ConfigError(f"synthetic descent: n_frames must be >= 1, got {n_frames}")
        if not (0 < end_height <= start_height):
            raise ConfigError("synthetic descent: need 0 < end_height <= start_height")
        if not (baseline > 0 and math.isfinite(baseline)):
            raise ConfigError(f"synthetic descent: baseline must be positive, got {baseline!r}")
        self.seed, self.n_frames, self.baseline, self.camera = seed, n_frames, baseline, camera
        self.fps = fps
        rng = np.random.default_rng(seed)
        self.scene = make_scene(rng, cell=cell)
        ang = rng.uniform(0, 2 * math.pi)
        frac = (
            np.geomspace(start_height, end_height, n_frames)
            if n_frames > 1
            else np.array([start_height])
        )
        t = (start_height - frac) / max(start_height - end_height, 1e-9)
        self.heights = frac + self.scene.target_z
        self.xy = np.stack([(1 - t) * offset * math.cos(ang), (1 - t) * offset * math.sin(ang)], 1)
        self.yaw = float(rng.uniform(0, 360))
        self.attitudes = rng.uniform(-tilt_deg, tilt_deg, size=(n_frames, 2))
        self.name = f"synthetic-stereo-seed{seed}"

    def __len__(self) -> int:
        return self.n_frames

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(len(self)))]
        if not -len(self) <= i < len(self):
            raise IndexError(f"{self.name}: frame {i} out of range 0..{len(self) - 1}")
        i = i % len(self)
        centre = np.array([self.xy[i, 0], self.xy[i, 1], self.heights[i]])
        roll, pitch = self.attitudes[i]
        return render_pair(
            self.scene,
            camera=self.camera,
            baseline=self.baseline,
            centre=centre,
            attitude=(float(roll), float(pitch), self.yaw),
            rng=np.random.default_rng([self.seed, i]),
            index=i,
            timestamp=i / self.fps,
        )

    def __iter__(self) -> Iterator[StereoFrame]:
        for i in range(len(self)):
            yield self[i]


def render_descent(*, seed: int = 0, n_frames: int = 40, **kwargs) -> StereoDescent:
    """A synthetic stereo descent (see :class:`StereoDescent`)."""
    return StereoDescent(seed=seed, n_frames=n_frames, **kwargs)


def truth_at(frame: StereoFrame, u: float, v: float) -> dict[str, float]:
    """Ground truth for the scene point seen at left pixel ``(u, v)`` (e.g. a box centre).

    Returns ``range`` (m, camera centre to the point), ``height`` (m, camera above the point),
    ``horizontal`` (m), ``east``/``north`` (m, point minus camera) and ``depth`` (m, optical
    axis), read from the frame's depth map at the nearest pixel.
    """
    cam = frame.camera
    col = int(min(max(round(u), 0), cam.width - 1))
    row = int(min(max(round(v), 0), cam.height - 1))
    z = float(frame.depth[row, col])
    ray = pixel_rays(float(u), float(v), cam.fx, cam.fy, cam.cx, cam.cy)
    off = attitude_matrix(*frame.attitude) @ ray * z
    return {
        "range": float(np.linalg.norm(off)),
        "height": float(-off[2]),
        "horizontal": float(np.hypot(off[0], off[1])),
        "east": float(off[0]),
        "north": float(off[1]),
        "depth": z,
    }
