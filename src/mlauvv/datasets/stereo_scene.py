"""The synthetic world with height: a height map with pads, boxes, trees and ramps, its texture,
and exact ray-casting of a pinhole view against it.

The texture is a band-limited fractal evaluated at any ground point, so detail exists at every
altitude; views are ray-cast (level marching, then bisection), so occlusions and parallax are
geometric, not warped. Deterministic per ``rng``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from mlauvv.errors import ConfigError
from mlauvv.framework.core.stereo_geometry import pixel_rays
from mlauvv.framework.core.types import CameraIntrinsics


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


def sample_grid(
    img: np.ndarray, col: np.ndarray, row: np.ndarray, nearest: bool = False
) -> np.ndarray:
    """Bilinear (or nearest) samples of a scene grid at float (col, row) maps."""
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
    for z32 in np.arange(top, -level_step, -level_step, dtype=np.float32):
        z = max(float(z32), 0.0)
        col, row = scene.grid(centre[0] + (cz - z) * rx, centre[1] + (cz - z) * ry)
        new = (~hit) & (sample_grid(scene.height, col, row) >= z)
        z_lo[new] = z
        hit |= new
        z_hi[~hit] = z
        if hit.all():
            break
    for _ in range(7):
        zm = 0.5 * (z_lo + z_hi)
        col, row = scene.grid(centre[0] + (cz - zm) * rx, centre[1] + (cz - zm) * ry)
        above = sample_grid(scene.height, col, row) >= zm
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
    img = (
        sample_grid(scene.albedo, col, row)
        * sample_grid(scene.shade, col, row)
        * (0.65 + 0.3 * tex)
    )
    img = cv2.GaussianBlur(img * 255.0, (0, 0), 0.6)
    img = img + rng.normal(0, noise, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8), depth, gx, gy
