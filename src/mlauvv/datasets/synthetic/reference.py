"""The reference orthophoto: the same world "from another date", georeferenced north-up.

Another sun (shadows fall elsewhere), other field looks and cars (:mod:`.scene`), then a
global tint/gamma/haze change, blur, noise, and a small misregistration: the image content is
displaced by ``misregistration`` metres relative to its (exactly known) georeference, as real
orthophotos are. A world feature at true map point ``(e, n)`` appears in the reference at pixel
``reference.map_to_pixel(e + dx, n + dy)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from mlauvv.datasets.synthetic.world import WorldRaster
from mlauvv.errors import ConfigError
from mlauvv.framework.core.types import ReferenceMap


@dataclass(frozen=True)
class ReferenceStyle:
    """How the reference differs from the flight-date world."""

    gsd: float = 0.5
    blur_m: float = 0.35
    """Optical blur sigma in metres (on top of the anti-aliasing of the downsampling)."""
    noise_std: float = 3.0
    misregistration_m: float = 1.0
    """Typical size (m) of the content shift; its direction and exact size are seeded."""
    color: bool = False

    def __post_init__(self) -> None:
        if not (0.05 <= self.gsd <= 20):
            raise ConfigError(f"reference: gsd must be in [0.05, 20] m/px, got {self.gsd}")
        if self.blur_m < 0 or self.noise_std < 0 or self.misregistration_m < 0:
            raise ConfigError("reference: blur_m, noise_std and misregistration_m must be >= 0")


def render_reference(
    raster: WorldRaster,
    size_m: tuple[float, float],
    style: ReferenceStyle,
    rng: np.random.Generator,
    *,
    shift: tuple[float, float] = (0.0, 0.0),
    crs: str | None = None,
    source: str | None = None,
) -> ReferenceMap:
    """Render the reference from ``raster`` (the world painted on the reference date).

    ``size_m`` is the world's ``(width, height)`` in metres; ``shift = (dx, dy)`` metres (east,
    north) displaces the content against the georeference (see :func:`draw_misregistration`);
    ``rng`` draws the photometric changes and the noise.
    """
    dx, dy = shift
    img = (raster.image if style.color else raster.gray).astype(np.float32) / 255.0
    # Another date, another camera: gamma, gain per channel (tint), haze (lifted blacks).
    gamma = rng.uniform(0.8, 1.25)
    gain = rng.uniform(0.85, 1.15) * (rng.uniform(0.9, 1.1, 3) if style.color else np.ones(1))
    haze = rng.uniform(0.0, 0.08)
    img = np.power(img, np.float32(gamma)) * gain.astype(np.float32)
    img = img * np.float32(1 - haze) + np.float32(haze)
    scale = style.gsd / raster.gsd
    sigma_px = math.hypot(style.blur_m / raster.gsd, 0.45 * scale if scale > 1 else 0.0)
    if sigma_px > 0.05:
        img = cv2.GaussianBlur(img, (0, 0), sigma_px)
    w, h = max(1, round(size_m[0] / style.gsd)), max(1, round(size_m[1] / style.gsd))
    g, gb = style.gsd, raster.gsd
    # Reference pixel (c, r) shows the world at map (e - dx, n - dy), e/n being its centre.
    m = np.array(
        [[g / gb, 0.0, (0.5 * g - dx) / gb - 0.5], [0.0, g / gb, (0.5 * g + dy) / gb - 0.5]]
    )
    out = cv2.warpAffine(
        img, m, (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REFLECT
    )
    out *= 255.0
    if style.noise_std > 0:
        out += rng.standard_normal(out.shape, dtype=np.float32) * np.float32(style.noise_std)
    image = np.clip(out + 0.5, 0, 255).astype(np.uint8)
    transform = (g, 0.0, 0.0, -g, raster.west + g / 2, raster.north - g / 2)
    return ReferenceMap(image, transform, crs=crs, source=source)


def draw_misregistration(style: ReferenceStyle, rng: np.random.Generator) -> tuple[float, float]:
    """A content shift ``(dx, dy)`` in metres: seeded direction, size 0.6-1.4 x the style's."""
    ang = rng.uniform(0, 2 * math.pi)
    mag = style.misregistration_m * rng.uniform(0.6, 1.4)
    return (mag * math.cos(ang), mag * math.sin(ang))
