"""A synthetic world with height, seen by a rectified stereo rig during a descent.

The scene is a height map on a regular ground grid (flat landing pads, boxes, trees as domes,
ramps) with an albedo map and a band-limited fractal texture evaluated at any ground point, so
that detail exists at every altitude. Views are ray-cast exactly against the height map (level
marching, then bisection), so occlusions and parallax are geometric, not warped.

Everything is deterministic per seed. Ground truth per frame: the left depth map, a safe-area
mask (flat, level, clear over the UAV footprint plus margin), the landing target's box in the
left image, its range, height and horizontal displacement.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from mlauvv.errors import ConfigError
from mlauvv.framework.types import CameraIntrinsics
from mlauvv.plugins.landing.geometry import attitude_matrix, pixel_rays, project

DEFAULT_CAMERA = CameraIntrinsics(fx=550.0, fy=550.0, cx=319.5, cy=239.5, width=640, height=480)
"""A 640x480 camera with a 60-degree horizontal field of view (a typical low-cost module)."""


@dataclass(frozen=True, eq=False)
class StereoScene:
    """Height map ``height`` (N, N) float32 m on a grid of ``cell`` m starting at ``origin``.

    ``albedo`` (N, N) float32 in [0, 1]; ``safe`` (N, N) bool; ``target`` the (x, y) centre of
    the landing pad, whose level is ``target_z``; ``tiles`` the fractal texture octaves.
    """

    height: np.ndarray
    albedo: np.ndarray
    safe: np.ndarray
    cell: float
    origin: tuple[float, float]
    target: tuple[float, float]
    target_z: float
    pad_size: float
    tiles: tuple[np.ndarray, ...]
    periods: tuple[float, ...]
    shade: np.ndarray

    def grid(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Float32 grid (col, row) of world points, for ``cv2.remap``."""
        return (
            ((x - self.origin[0]) / self.cell).astype(np.float32),
            ((y - self.origin[1]) / self.cell).astype(np.float32),
        )


def _sample(img: np.ndarray, col: np.ndarray, row: np.ndarray, nearest: bool = False) -> np.ndarray:
    return cv2.remap(
        img,
        col,
        row,
        cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REPLICATE,
    )


def make_scene(
    rng: np.random.Generator,
    *,
    extent: float = 24.0,
    cell: float = 0.02,
    pad_size: float = 2.5,
    footprint: float = 0.5,
    margin: float = 0.25,
) -> StereoScene:
    """Random scene of ``extent`` x ``extent`` m: target pad at the centre, obstacles around it."""
    n = round(extent / cell)
    yy, xx = (np.mgrid[0:n, 0:n].astype(np.float32) + 0.5) * cell - extent / 2
    # Gentle ground undulation of a few cm, as on real grass.
    low = cv2.resize(
        rng.normal(0, 1, (12, 12)).astype(np.float32), (n, n), interpolation=cv2.INTER_CUBIC
    )
    h = 0.01 * (low - low.min())
    albedo = np.full((n, n), 0.45, np.float32) + 0.05 * low / (np.abs(low).max() + 1e-6)

    pads = [(0.0, 0.0)]
    for _ in range(2):
        ang = rng.uniform(0, 2 * math.pi)
        dist = rng.uniform(3.6, 5.0)
        pads.append((dist * math.cos(ang), dist * math.sin(ang)))

    def clear_of_pads(x: float, y: float, r: float) -> bool:
        return all(max(abs(x - px), abs(y - py)) > pad_size / 2 + r + 0.3 for px, py in pads)

    def random_spot(r: float) -> tuple[float, float]:
        for _ in range(200):
            # Obstacles crowd the target area, where the camera looks during the descent.
            x, y = rng.uniform(-6.0, 6.0, size=2)
            if clear_of_pads(x, y, r):
                return float(x), float(y)
        raise ConfigError("synthetic stereo scene: no room left for obstacles")

    # Ramps first (they are terrain), then boxes and trees on top.
    for _ in range(2):
        cx_, cy_ = random_spot(2.0)
        ang = rng.uniform(0, math.pi)
        slope = math.tan(math.radians(rng.uniform(10, 20)))
        along = (xx - cx_) * math.cos(ang) + (yy - cy_) * math.sin(ang)
        across = -(xx - cx_) * math.sin(ang) + (yy - cy_) * math.cos(ang)
        inside = (np.abs(along) < 1.6) & (np.abs(across) < 1.2)
        h = np.where(inside, np.maximum(h, slope * (along + 1.6)), h)
        albedo = np.where(inside, 0.58, albedo)
    for _ in range(int(rng.integers(9, 14))):
        sx, sy = rng.uniform(0.3, 1.2, size=2)
        bx, by = random_spot(max(sx, sy))
        inside = (np.abs(xx - bx) < sx / 2) & (np.abs(yy - by) < sy / 2)
        h = np.where(inside, np.maximum(h, rng.uniform(0.2, 1.0)), h)
        albedo = np.where(inside, rng.uniform(0.25, 0.85), albedo)
    for _ in range(int(rng.integers(5, 9))):
        radius = rng.uniform(0.6, 1.4)
        tx, ty = random_spot(radius)
        r2 = ((xx - tx) ** 2 + (yy - ty) ** 2) / radius**2
        dome = rng.uniform(2.0, 3.5) * np.sqrt(np.clip(1 - r2, 0, None))
        h = np.maximum(h, dome)
        albedo = np.where(r2 < 1, 0.22 + 0.08 * np.sqrt(np.clip(1 - r2, 0, None)), albedo)
    pad_levels = []
    for px, py in pads:
        # Pads are level and flush with the surrounding ground (no step at their edge).
        inside = (np.abs(xx - px) < pad_size / 2) & (np.abs(yy - py) < pad_size / 2)
        level_z = float(h[inside].mean())
        pad_levels.append(level_z)
        h = np.where(inside, level_z, h)
        albedo = np.where(inside, 0.72, albedo)
    h = h.astype(np.float32)

    # Safe: level (slope < 5 deg) and flat (height range < 5 cm) over footprint + margin.
    # The slope is taken over ~20 cm so that a mm step at a pad's edge is no "steep slope".
    gy, gx = np.gradient(cv2.GaussianBlur(h, (0, 0), 0.1 / cell), cell)
    level = np.hypot(gx, gy) < math.tan(math.radians(5.0))
    k = max(3, round((footprint + 2 * margin) / cell) | 1)
    kernel = np.ones((k, k), np.uint8)
    spread = cv2.dilate(h, kernel) - cv2.erode(h, kernel)
    level_all = cv2.erode(level.astype(np.uint8), kernel).astype(bool)
    safe = (spread < 0.05) & level_all

    # Lambert shading from the height gradient (sun to the south-east), so box sides differ.
    normal_z = 1.0 / np.sqrt(1 + gx**2 + gy**2)
    shade = np.clip((0.8 - 0.15 * gx + 0.15 * gy) * normal_z, 0.2, 1.2).astype(np.float32)
    octaves = 11
    tiles = tuple(_periodic_tile(rng) for _ in range(octaves))
    periods = tuple(6.0 / 2**i for i in range(octaves))
    return StereoScene(
        height=h,
        albedo=albedo.astype(np.float32),
        safe=safe,
        cell=cell,
        origin=(-extent / 2, -extent / 2),
        target=(0.0, 0.0),
        target_z=pad_levels[0],
        pad_size=pad_size,
        tiles=tiles,
        periods=periods,
        shade=shade,
    )


def _periodic_tile(rng: np.random.Generator, size: int = 64) -> np.ndarray:
    """A smooth random (size, size) float32 tile that wraps seamlessly, unit variance."""
    big = np.tile(rng.normal(0, 1, (size, size)).astype(np.float32), (3, 3))
    tile = cv2.GaussianBlur(big, (0, 0), 0.8)[size : 2 * size, size : 2 * size]
    return (tile - tile.mean()) / (tile.std() + 1e-6)


def _texture(scene: StereoScene, x: np.ndarray, y: np.ndarray, finest: float) -> np.ndarray:
    """Fractal texture in about [-1, 1] at world points; octaves finer than ``finest`` m are cut."""
    out = np.zeros(x.shape, np.float32)
    total = 0.0
    for i, (tile, period) in enumerate(zip(scene.tiles, scene.periods, strict=True)):
        cellsize = period / 64
        if cellsize < finest:
            break
        amp = 0.8**i
        # Offsets per octave keep the octaves from sharing a grid origin (visible seams).
        col = (x / cellsize + 17.3 * i).astype(np.float32)
        row = (y / cellsize + 5.1 * i).astype(np.float32)
        out += amp * cv2.remap(tile, col, row, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
        total += amp
    return out / max(total, 1e-6) * 2.0


def render_view(
    scene: StereoScene,
    camera: CameraIntrinsics,
    centre: np.ndarray,
    r_wc: np.ndarray,
    rng: np.random.Generator,
    *,
    noise: float = 2.0,
    level_step: float = 0.08,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Ray-cast one view: ``(image uint8 (H,W), depth float32 (H,W), ground x, ground y)``."""
    u, v = np.meshgrid(np.arange(camera.width, dtype=float), np.arange(camera.height, dtype=float))
    rays = pixel_rays(u, v, camera.fx, camera.fy, camera.cx, camera.cy) @ r_wc.T
    if np.any(rays[..., 2] >= -1e-3):
        raise ConfigError("synthetic stereo: camera tilted so far that rays miss the ground")
    rx = (rays[..., 0] / -rays[..., 2]).astype(np.float32)
    ry = (rays[..., 1] / -rays[..., 2]).astype(np.float32)
    cz = float(centre[2])
    top = min(float(scene.height.max()), cz - 0.02)
    z_hi = np.full(rx.shape, cz, np.float32)
    z_lo = np.zeros(rx.shape, np.float32)
    hit = np.zeros(rx.shape, bool)
    # March down in levels: the first level at which the terrain is above the ray brackets it.
    for z in np.arange(top, -level_step, -level_step, dtype=np.float32):
        z = max(float(z), 0.0)
        col, row = scene.grid(centre[0] + (cz - z) * rx, centre[1] + (cz - z) * ry)
        new = (~hit) & (_sample(scene.height, col, row) >= z)
        z_lo[new] = z
        hit |= new
        z_hi[~hit] = z
        if hit.all():
            break
    for _ in range(7):
        zm = 0.5 * (z_lo + z_hi)
        col, row = scene.grid(centre[0] + (cz - zm) * rx, centre[1] + (cz - zm) * ry)
        above = _sample(scene.height, col, row) >= zm
        z_lo = np.where(above, zm, z_lo)
        z_hi = np.where(above, z_hi, zm)
    zg = 0.5 * (z_lo + z_hi)
    gx = centre[0] + (cz - zg) * rx
    gy = centre[1] + (cz - zg) * ry
    # Rays have camera z = 1, so the depth along the optical axis is the ray parameter.
    depth = ((cz - zg) / -rays[..., 2]).astype(np.float32)
    col, row = scene.grid(gx, gy)
    gsd = float(np.median(depth)) / camera.fx
    tex = _texture(scene, gx, gy, finest=0.5 * gsd)
    img = _sample(scene.albedo, col, row) * _sample(scene.shade, col, row) * (0.65 + 0.3 * tex)
    img = cv2.GaussianBlur(img * 255.0, (0, 0), 0.6)
    img = img + rng.normal(0, noise, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8), depth, gx, gy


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
    safe = _sample(scene.safe.astype(np.uint8), col, row, nearest=True).astype(bool)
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
        attitude=tuple(float(a) for a in attitude),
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

    def __getitem__(self, i):  # type: ignore[override]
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
