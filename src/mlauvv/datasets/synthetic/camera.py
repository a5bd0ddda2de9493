"""Camera frames rendered from a :class:`~.world.WorldRaster` (a synthetic world or any
north-up orthophoto wrapped as one, see :mod:`mlauvv.datasets.overmap`).

Geometry follows :mod:`mlauvv.framework.core.geometry` exactly for a nadir view: a ground point at
offset ``(de, dn)`` from the camera's ground position appears at image offset
``ground_to_image(de, dn, heading, gsd)`` from the principal point ``(cx, cy)``. With roll or
pitch the frame is the exact pinhole homography of :mod:`.projection` instead.

Per frame: one warp of the base raster (affine when nadir, perspective when tilted; from a
pyramid level when the frame's GSD is much coarser than the raster's, so that it does not
alias), plus fine procedural detail (two tileable band-limited noise textures anchored to the
ground, so consecutive frames agree) scaled by the raster's detail-amplitude layer; then optical
blur, motion blur, vignetting, exposure gain and sensor noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import numpy as np

from mlauvv.datasets.synthetic.projection import frame_to_ground_homography, ground_to_raster
from mlauvv.errors import ConfigError
from mlauvv.framework.core.geometry import image_to_ground
from mlauvv.framework.core.types import CameraIntrinsics

if TYPE_CHECKING:  # world.py imports this module (footprints): the raster is only a type here
    from mlauvv.datasets.synthetic.world import WorldRaster

_DETAIL_GSD = 0.08  # m/px of the detail textures
_DETAIL_SIZES = (256, 199)  # tile sizes (px); co-prime so the sum repeats only every ~4 km
_TILED_GSD_RATIO = 2.0  # frame GSD / detail GSD up to which a frame fits the repeated tiles
_DETAIL_MAX_GSD = 0.6  # m/px: coarser frames cannot resolve the detail (periods <= 1.2 m) at all
_PYRAMID_RATIO = 2.0  # frame GSD / raster GSD from which a coarser pyramid level is sampled


def frame_to_raster_matrix(
    position: tuple[float, float],
    heading: float,
    gsd: float,
    camera: CameraIntrinsics,
    raster_gsd: float,
    west: float,
    north: float,
) -> np.ndarray:
    """``2x3`` affine taking frame pixel ``(u, v)`` to raster pixel ``(col, row)``.

    Built from :func:`image_to_ground` (linear in the pixel offsets) at three points.
    """
    du = np.array([0.0, 1.0, 0.0]) - camera.cx
    dv = np.array([0.0, 0.0, 1.0]) - camera.cy
    de, dn = image_to_ground(du, dv, heading, gsd)
    col = (position[0] + de - west) / raster_gsd - 0.5
    row = (north - (position[1] + dn)) / raster_gsd - 0.5
    return np.array(
        [[col[1] - col[0], col[2] - col[0], col[0]], [row[1] - row[0], row[2] - row[0], row[0]]]
    )


def _detail_texture(rng: np.random.Generator, size: int) -> np.ndarray:
    """Tileable ``float32 (size, size)`` noise, unit std, periods between 0.25 and 1.2 m."""
    spec = np.fft.fft2(rng.standard_normal((size, size)))
    f = np.fft.fftfreq(size, d=_DETAIL_GSD)
    radius = np.hypot(f[:, None], f[None, :])
    band = (radius >= 1 / 1.2) & (radius <= 1 / 0.25)
    tex = np.real(np.fft.ifft2(spec * band)).astype(np.float32)
    return tex / max(float(tex.std()), 1e-9)


@dataclass(frozen=True)
class CameraEffects:
    """Photometric effects of the UAV camera."""

    noise_std: float = 2.0
    """Sensor noise std in gray levels."""
    blur_sigma: tuple[float, float] = (0.3, 0.8)
    """Per-frame optical blur sigma (px), drawn uniformly in this range."""
    vignetting: float = 0.25
    """Relative darkening at the image corners."""
    detail: bool = True
    """Add the fine ground detail that the base raster is too coarse to hold."""
    color: bool = False
    """BGR frames when True, gray otherwise."""
    motion_blur_px: tuple[float, float] = (0.0, 0.0)
    """Per-frame length (px) of the linear smear along the image motion, drawn uniformly in
    this range (the ground moving during the exposure, plus vibration)."""

    def __post_init__(self) -> None:
        lo, hi = self.blur_sigma
        if not (0 <= lo <= hi <= 10):
            raise ConfigError(
                f"camera: blur_sigma must be 0 <= lo <= hi <= 10, got {self.blur_sigma}"
            )
        if not (0 <= self.noise_std <= 50):
            raise ConfigError(f"camera: noise_std must be in [0, 50], got {self.noise_std}")
        if not (0 <= self.vignetting < 1):
            raise ConfigError(f"camera: vignetting must be in [0, 1), got {self.vignetting}")
        lo, hi = self.motion_blur_px
        if not (0 <= lo <= hi <= 50):
            raise ConfigError(
                f"camera: motion_blur_px must be 0 <= lo <= hi <= 50, got {self.motion_blur_px}"
            )


def motion_kernel(length: float, angle_deg: float) -> np.ndarray:
    """Normalised ``float32`` line kernel of ``length`` px along ``angle_deg`` (clockwise from
    the image up direction), anti-aliased by supersampling the segment."""
    half = length / 2.0
    r = math.ceil(half) + 1
    size = 2 * r + 1
    k = np.zeros((size, size), np.float32)
    a = math.radians(angle_deg)
    dx, dy = math.sin(a), -math.cos(a)
    for t in np.linspace(-half, half, max(2, int(8 * length) + 1)):
        x, y = r + t * dx, r + t * dy
        x0, y0 = math.floor(x), math.floor(y)
        fx, fy = x - x0, y - y0
        k[y0, x0] += (1 - fx) * (1 - fy)
        k[y0, x0 + 1] += fx * (1 - fy)
        k[y0 + 1, x0] += (1 - fx) * fy
        k[y0 + 1, x0 + 1] += fx * fy
    return k / k.sum()


class FrameRenderer:
    """Renders frames of ``camera`` over ``raster``; all randomness comes from the caller's rng."""

    def __init__(
        self,
        raster: WorldRaster,
        camera: CameraIntrinsics,
        effects: CameraEffects,
        *,
        detail_seed: int = 0,
    ):
        self.raster, self.camera, self.effects = raster, camera, effects
        self._src = raster.image if effects.color else raster.gray
        h, w = camera.height, camera.width
        v, u = np.mgrid[0:h, 0:w].astype(np.float32)
        r2 = ((u - camera.cx) ** 2 + (v - camera.cy) ** 2) / ((w / 2) ** 2 + (h / 2) ** 2)
        self._vignette = (1 - effects.vignetting * r2).astype(np.float32)
        if effects.color:
            self._vignette = self._vignette[..., None]
        trng = np.random.default_rng(detail_seed)
        self._textures = [_detail_texture(trng, n) for n in _DETAIL_SIZES]
        # warpAffine is ~6x slower with BORDER_WRAP (and any border) than inside the source, so
        # each tile is repeated to hold a whole frame; frames that do not fit fall back to WRAP.
        reach = 1.05 * math.hypot(camera.width, camera.height) * _TILED_GSD_RATIO
        self._tiled = [np.tile(t, (math.ceil(reach / t.shape[0]) + 1,) * 2) for t in self._textures]
        self._pyramid = [(self._src, raster.amp)]
        # A bank of sensor noise, cropped at a random offset per frame: far cheaper than fresh draws.
        self._bank = trng.standard_normal((h + 97, w + 131)).astype(np.float32)

    def matrix(self, position: tuple[float, float], heading: float, altitude: float) -> np.ndarray:
        """Frame pixel -> raster pixel affine for a nadir camera at ``altitude`` m over ``position``."""
        r = self.raster
        return frame_to_raster_matrix(
            position, heading, self.camera.gsd(altitude), self.camera, r.gsd, r.west, r.north
        )

    def homography(
        self,
        position: tuple[float, float],
        heading: float,
        altitude: float,
        *,
        pitch: float = 0.0,
        roll: float = 0.0,
        raster_gsd: float | None = None,
        west: float | None = None,
        north: float | None = None,
    ) -> np.ndarray:
        """``3x3`` frame pixel -> raster pixel homography (see :mod:`.projection`)."""
        r = self.raster
        g = frame_to_ground_homography(
            position, heading, altitude, self.camera, pitch=pitch, roll=roll
        )
        return (
            ground_to_raster(
                r.gsd if raster_gsd is None else raster_gsd,
                r.west if west is None else west,
                r.north if north is None else north,
            )
            @ g
        )

    def _level(self, altitude: float) -> tuple[int, np.ndarray, np.ndarray]:
        """``(k, src, amp)``: the pyramid level ``k`` whose GSD the frame's does not undersample."""
        ratio = self.camera.gsd(altitude) / self.raster.gsd
        k = 0
        while ratio >= _PYRAMID_RATIO * 2**k and min(self._src.shape[:2]) >= 2 ** (k + 4):
            k += 1
        while len(self._pyramid) <= k:  # built on first need, kept for later frames
            src, amp = self._pyramid[-1]
            self._pyramid.append((cv2.pyrDown(src), cv2.pyrDown(amp)))
        return (k, *self._pyramid[k])

    def _detail(self, m: np.ndarray) -> np.ndarray:
        """Sum of the detail textures, anchored to map metres, ``float32 (H, W)``.

        ``m`` maps frame pixels to detail-texture pixels (origin at map (0, 0)); ``2x3`` or ``3x3``.
        """
        cam = self.camera
        out = np.zeros((cam.height, cam.width), np.float32)
        w, h = cam.width - 1, cam.height - 1
        m3 = np.vstack([m, [0, 0, 1]]) if m.shape == (2, 3) else m
        c = m3 @ np.array([[0, w, 0, w], [0, 0, h, h], [1, 1, 1, 1]], float)
        corners = c[:2] / c[2]
        for tex, tiled in zip(self._textures, self._tiled, strict=True):
            n = tex.shape[0]
            mt = m3.copy()
            # Periodic texture: shift by whole tiles so that the frame starts in the first tile
            # (small coordinates also keep warpAffine's fixed-point maths exact).
            shift = np.eye(3)
            shift[:2, 2] = -np.floor(corners.min(axis=1) / n) * n
            mt = shift @ mt
            span = corners.max(axis=1) - corners.min(axis=1)
            fits = bool(np.all(span + n + 1 < tiled.shape[0]))
            out += _warp(
                tiled if fits else tex,
                mt if m.shape == (3, 3) else mt[:2],
                (cam.width, cam.height),
                cv2.BORDER_CONSTANT if fits else cv2.BORDER_WRAP,
            )
        return out * np.float32(1 / math.sqrt(len(self._textures)))

    def render(
        self,
        position: tuple[float, float],
        heading: float,
        altitude: float,
        *,
        exposure: float = 1.0,
        pitch: float = 0.0,
        roll: float = 0.0,
        motion_angle_deg: float = 0.0,
        rng: np.random.Generator,
    ) -> np.ndarray:
        """One frame: ``uint8 (H, W)`` gray, or ``(H, W, 3)`` BGR when ``effects.color``.

        ``altitude`` is the true height above ground, ``pitch``/``roll`` the true attitude
        (degrees, see :mod:`.projection`); ``motion_angle_deg`` is the direction of the image
        motion (clockwise from image up) along which the motion blur smears.
        """
        cam, fx = self.camera, self.effects
        size = (cam.width, cam.height)
        tilted = pitch != 0.0 or roll != 0.0
        k, src, amp_src = self._level(altitude)
        if tilted:
            m = self.homography(position, heading, altitude, pitch=pitch, roll=roll)
        else:  # the nadir affine is the same map, and keeps the nadir frames as they were
            m = np.vstack([self.matrix(position, heading, altitude), [0, 0, 1]])
        if k:  # level-k pixel centres: (col + 0.5) / 2^k - 0.5
            s = 2.0**-k
            m = np.array([[s, 0, 0.5 * s - 0.5], [0, s, 0.5 * s - 0.5], [0, 0, 1]]) @ m
        m = m if tilted else m[:2]
        img = _warp(src, m, size, cv2.BORDER_REFLECT).astype(np.float32)
        if fx.detail and cam.gsd(altitude) <= _DETAIL_MAX_GSD:
            amp = _warp(amp_src, m, size, cv2.BORDER_REFLECT)
            if tilted:
                dm = self.homography(
                    position,
                    heading,
                    altitude,
                    pitch=pitch,
                    roll=roll,
                    raster_gsd=_DETAIL_GSD,
                    west=0.0,
                    north=0.0,
                )
            else:
                dm = frame_to_raster_matrix(
                    position, heading, cam.gsd(altitude), cam, _DETAIL_GSD, 0.0, 0.0
                )
            d = amp.astype(np.float32) * self._detail(dm)
            img += d[..., None] if fx.color else d
        sigma = rng.uniform(*fx.blur_sigma)
        if sigma > 0.05:
            img = cv2.GaussianBlur(img, (0, 0), sigma)
        if fx.motion_blur_px[1] > 0:  # drawn only when enabled: older flights keep their frames
            length = rng.uniform(*fx.motion_blur_px)
            if length > 0.25:
                img = cv2.filter2D(
                    img, -1, motion_kernel(length, motion_angle_deg), borderType=cv2.BORDER_REFLECT
                )
        img *= self._vignette * np.float32(exposure)
        if fx.noise_std > 0:
            bh, bw = self._bank.shape
            oy, ox = rng.integers(0, bh - cam.height + 1), rng.integers(0, bw - cam.width + 1)
            crop = self._bank[oy : oy + cam.height, ox : ox + cam.width]
            if fx.color:
                oy2, ox2 = rng.integers(0, bh - cam.height + 1), rng.integers(0, bw - cam.width + 1)
                crop = np.stack(
                    [
                        crop,
                        self._bank[oy2 : oy2 + cam.height, ox2 : ox2 + cam.width],
                        crop[::-1, ::-1],
                    ],
                    axis=2,
                )
            img += np.float32(fx.noise_std) * crop
        np.clip(img + 0.5, 0, 255, out=img)
        return img.astype(np.uint8)


def _warp(src: np.ndarray, m: np.ndarray, size: tuple[int, int], border: int) -> np.ndarray:
    """Inverse-map warp of ``src`` by a ``2x3`` affine or a ``3x3`` homography."""
    flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
    if m.shape == (3, 3):
        return cv2.warpPerspective(src, m, size, flags=flags, borderMode=border)
    return cv2.warpAffine(src, m, size, flags=flags, borderMode=border)
