"""Rasterise a :class:`~.scene.Scene` at any GSD: albedo image, detail amplitude, label map.

The raster grid covers the world from its north-west corner: pixel ``(col, row)`` has its
centre at local ``x = (col + 0.5) * gsd``, ``y = height_m - (row + 0.5) * gsd``. Procedural
noise is defined on lattices in world metres, so the same world painted at two GSDs shows the
same features.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from mlauvv.datasets.synthetic import _geom as geo
from mlauvv.datasets.synthetic.scene import FieldLook, Scene, car_color
from mlauvv.framework.core.types import LAND_COVER_CLASSES

SHIFT = 4  # fixed-point bits for cv2 drawing: sub-pixel accurate outlines
_ONE = 1 << SHIFT
LABEL_CODES: dict[str, int] = {name: i for i, name in enumerate(LAND_COVER_CLASSES)}
"""Label-map codes: index in :data:`LAND_COVER_CLASSES` (lower code = higher precedence)."""
SMOOTH, ROAD, CROSSROAD, BUILDING = (
    LABEL_CODES[k] for k in ("smooth", "road", "crossroad", "building")
)


@dataclass(frozen=True)
class Grid:
    """A north-up raster over the whole world at ``gsd`` m/px."""

    gsd: float
    width: int
    height: int
    height_m: float

    @classmethod
    def of(cls, scene: Scene, gsd: float) -> Grid:
        cfg = scene.config
        return cls(
            gsd, max(1, round(cfg.width_m / gsd)), max(1, round(cfg.height_m / gsd)), cfg.height_m
        )

    def px(self, pts: np.ndarray) -> np.ndarray:
        """Fixed-point ``int32 (k, 2)`` cv2 coordinates of local points ``(k, 2)``."""
        pts = np.asarray(pts, dtype=float).reshape(-1, 2)
        col = pts[:, 0] / self.gsd - 0.5
        row = (self.height_m - pts[:, 1]) / self.gsd - 0.5
        return np.rint(np.stack([col, row], axis=1) * _ONE).astype(np.int32)

    def thick(self, metres: float) -> int:
        return max(1, round(metres / self.gsd))

    def radius(self, metres: float) -> int:
        return max(1, round(metres / self.gsd * _ONE))


def lattice_noise(seed: int, key: int, cell_m: float, grid: Grid, width_m: float) -> np.ndarray:
    """Smooth zero-mean unit-ish noise ``float32 (H, W)`` defined on a lattice of ``cell_m`` metres.

    Lattice node ``(i, j)`` sits at local ``x = (j + 0.5) * cell``, ``y = height_m - (i + 0.5) * cell``,
    so the field is the same function of world position whatever ``grid.gsd`` is.
    """
    rng = np.random.default_rng([seed, key])
    lat = rng.standard_normal(
        (math.ceil(grid.height_m / cell_m) + 4, math.ceil(width_m / cell_m) + 4)
    ).astype(np.float32)
    s = grid.gsd / cell_m
    m = np.array([[s, 0, 0.5 * s - 0.5], [0, s, 0.5 * s - 0.5]])
    flags = cv2.INTER_CUBIC | cv2.WARP_INVERSE_MAP
    return cv2.warpAffine(
        lat, m, (grid.width, grid.height), flags=flags, borderMode=cv2.BORDER_REFLECT
    )


def _fbm(
    seed: int, keys_cells: list[tuple[int, float, float]], grid: Grid, width_m: float
) -> np.ndarray:
    out = np.zeros((grid.height, grid.width), np.float32)
    for key, cell, weight in keys_cells:
        if cell >= 2 * grid.gsd:  # finer lattices alias; render-time detail replaces them
            layer = lattice_noise(seed, key, cell, grid, width_m)
            layer *= np.float32(weight)  # in place: these rasters are large
            out += layer
    return out


def _field_texture(
    look: FieldLook, sl: tuple[slice, slice], grid: Grid, coarse: np.ndarray, fine: np.ndarray
) -> np.ndarray:
    """``float32 (h, w, 3)`` texture of one field over the bounding-box slices ``sl``."""
    c, f = coarse[sl], fine[sl]
    shade = 1 + look.mottle_amp * (c + 0.5 * f)
    if look.row_amp > 0 and look.row_period > 2 * grid.gsd:
        rows = np.arange(sl[0].start, sl[0].stop, dtype=np.float32)
        cols = np.arange(sl[1].start, sl[1].stop, dtype=np.float32)
        x = (cols + 0.5) * grid.gsd
        y = grid.height_m - (rows + 0.5) * grid.gsd
        a = look.row_angle
        across = (-math.sin(a) * x)[None, :] + (math.cos(a) * y)[:, None]
        wave = np.sin(across * np.float32(2 * math.pi / look.row_period))
        # Rows resolved by only a few pixels would alias: fade them near the Nyquist limit.
        fade = min(1.0, (look.row_period / grid.gsd - 2.0) / 2.0)
        shade += look.row_amp * fade * np.sign(wave) * np.sqrt(np.abs(wave))
    return shade[..., None] * np.asarray(look.color, np.float32)


def _fill(mask_img: np.ndarray, poly: np.ndarray, grid: Grid, value: float | tuple = 1.0) -> None:
    cv2.fillPoly(mask_img, [grid.px(poly)], value, lineType=cv2.LINE_8, shift=SHIFT)


def _region(poly: np.ndarray, grid: Grid) -> tuple[tuple[slice, slice], np.ndarray] | None:
    """Bounding-box slices of ``poly`` on ``grid`` and the bool mask of its pixels there."""
    pts = grid.px(poly) >> SHIFT
    c0, r0 = np.maximum(pts.min(0), 0)
    c1, r1 = np.minimum(pts.max(0) + 2, [grid.width, grid.height])
    if c1 <= c0 or r1 <= r0:
        return None
    mask = np.zeros((int(r1 - r0), int(c1 - c0)), np.uint8)
    # Shift the polygon so that the box's top-left pixel is (0, 0) of a sub-grid.
    local = np.column_stack([poly[:, 0] - c0 * grid.gsd, poly[:, 1] + r0 * grid.gsd])
    _fill(mask, local, Grid(grid.gsd, mask.shape[1], mask.shape[0], grid.height_m), 1)
    return (slice(int(r0), int(r1)), slice(int(c0), int(c1))), mask.astype(bool)


def _road_mask(scene: Scene, grid: Grid, extra_m: float = 0.0) -> np.ndarray:
    mask = np.zeros((grid.height, grid.width), np.uint8)
    for r in scene.roads:
        cv2.polylines(
            mask, [grid.px(r.points)], False, 1, grid.thick(r.width + extra_m), cv2.LINE_8, SHIFT
        )
    return mask.astype(bool)


def paint_labels(scene: Scene, gsd: float) -> np.ndarray:
    """Land-cover label map ``uint8 (H, W)`` with codes :data:`LABEL_CODES`.

    Precedence building > crossroad > road > smooth: a pixel takes the highest class that covers
    it. Crossroad = road surface within each crossing's radius. Fields, trees, water, yards and
    shadows are smooth.
    """
    grid = Grid.of(scene, gsd)
    labels = np.full((grid.height, grid.width), SMOOTH, np.uint8)
    road = _road_mask(scene, grid)
    labels[road] = ROAD
    disks = np.zeros_like(labels)
    for p, radius in scene.crossings:
        cv2.circle(
            disks,
            tuple(int(v) for v in grid.px(p)[0]),
            grid.radius(radius),
            1,
            -1,
            cv2.LINE_8,
            SHIFT,
        )
    labels[road & (disks > 0)] = CROSSROAD
    for b in scene.buildings:
        _fill(labels, b.polygon, grid, BUILDING)
    return labels


def _shadows(scene: Scene, date: str, grid: Grid) -> np.ndarray:
    sun = scene.sun[date]
    mask = np.zeros((grid.height, grid.width), np.float32)
    for b in scene.buildings:
        hull = cv2.convexHull(
            np.vstack([b.polygon, b.polygon + sun.shadow_offset(b.height)]).astype(np.float32)
        )
        _fill(mask, hull.reshape(-1, 2), grid)
    trees = np.zeros_like(mask)
    for x, y, r, h in scene.trees:
        # The crown spans roughly 0.4 h to h above ground: its shadow is the sweep of a disc.
        c0 = grid.px(np.array([x, y]) + sun.shadow_offset(h * 0.45))[0]
        c1 = grid.px(np.array([x, y]) + sun.shadow_offset(h * 0.85))[0]
        cv2.line(
            trees,
            tuple(int(v) for v in c0),
            tuple(int(v) for v in c1),
            1.0,
            grid.thick(1.6 * r),
            cv2.LINE_8,
            SHIFT,
        )
        cv2.circle(trees, tuple(int(v) for v in c1), grid.radius(r), 1.0, -1, cv2.LINE_8, SHIFT)
    # Foliage lets some light through: tree shadows are lighter than building shadows.
    mask = np.maximum(mask, 0.75 * trees)
    return cv2.GaussianBlur(mask, (0, 0), max(0.3, 0.25 / grid.gsd))


def _roof_shade(b, sun) -> tuple[float, float]:
    """Lambert factors of the two roof halves (gable) or of the flat roof (twice)."""
    a, e = math.radians(sun.azimuth), math.radians(sun.elevation)
    s = np.array([math.sin(a) * math.cos(e), math.cos(a) * math.cos(e), math.sin(e)])
    if not b.gable:
        v = float(np.clip(0.45 + 0.75 * s[2], 0.3, 1.3))
        return v, v
    out = []
    p = b.polygon
    for side in (p[0] - p[3], p[3] - p[0]):
        o = side / max(np.hypot(*side), 1e-9)
        pitch = math.radians(30)
        n = np.array([o[0] * math.sin(pitch), o[1] * math.sin(pitch), math.cos(pitch)])
        out.append(float(np.clip(0.45 + 0.75 * (n @ s), 0.25, 1.35)))
    return out[0], out[1]


def _paint_buildings(scene: Scene, date: str, grid: Grid, img: np.ndarray, amp: np.ndarray) -> None:
    sun = scene.sun[date]
    for b in scene.buildings:
        col = np.asarray(b.color)
        ka, kb = _roof_shade(b, sun)
        p = b.polygon
        if b.gable:
            m30, m12 = 0.5 * (p[3] + p[0]), 0.5 * (p[1] + p[2])
            _fill(img, np.array([p[0], p[1], m12, m30]), grid, tuple(col * ka))
            _fill(img, np.array([m30, m12, p[2], p[3]]), grid, tuple(col * kb))
            cv2.line(
                img,
                *(tuple(int(v) for v in q) for q in grid.px(np.array([m30, m12]))),
                tuple(col * 0.6),
                1,
                cv2.LINE_8,
                SHIFT,
            )
        else:
            _fill(img, p, grid, tuple(col * ka))
            cv2.polylines(
                img, [grid.px(p)], True, tuple(col * ka * 0.7), grid.thick(0.5), cv2.LINE_8, SHIFT
            )
            c = p.mean(0)
            u = (p[1] - p[0]) / max(np.hypot(*(p[1] - p[0])), 1e-9)
            ang = math.degrees(math.atan2(u[1], u[0]))
            for k in (-0.25, 0.2):
                box = geo.rotated_rect(c + u * k * np.hypot(*(p[1] - p[0])), 2.0, 1.4, ang)
                _fill(img, box, grid, tuple(np.minimum(col * ka * 1.4 + 30, 250)))
        _fill(amp, p, grid, 4.0)


def paint_world(
    scene: Scene, date: str, gsd: float, noise_seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """Paint the world as seen on ``date`` at ``gsd``.

    Returns ``(image, amp)``: ``image`` uint8 ``(H, W, 3)`` BGR radiance (sunlit albedo with
    shadows), ``amp`` uint8 ``(H, W)``: the std in gray levels of the fine detail the camera adds
    at render time (texture finer than this raster can hold).
    """
    grid = Grid.of(scene, gsd)
    w_m = scene.config.width_m
    coarse = _fbm(noise_seed, [(1, 40.0, 0.55), (2, 14.0, 0.35), (3, 5.0, 0.25)], grid, w_m)
    fine = _fbm(noise_seed, [(4, 2.0, 0.7), (5, 0.8, 0.5)], grid, w_m)
    img = np.zeros((grid.height, grid.width, 3), np.float32)
    amp = np.zeros((grid.height, grid.width), np.float32)
    for fld in scene.fields:
        look = fld.looks[date]
        region = _region(fld.polygon, grid)
        if region is None:
            continue
        sl, m = region
        # copyto with a mask: no gather/scatter of the (large) field boxes.
        np.copyto(img[sl], _field_texture(look, sl, grid, coarse, fine), where=m[..., None])
        amp[sl][m] = look.grain
    wet = (72.0, 66.0, 44.0) if date == "flight" else (88.0, 84.0, 52.0)
    for pond in scene.ponds:
        cv2.polylines(img, [grid.px(pond)], True, (70, 88, 96), grid.thick(2.5), cv2.LINE_8, SHIFT)
        region = _region(pond, grid)
        if region is not None:
            sl, m = region
            img[sl][m] = np.asarray(wet, np.float32) * (1 + 0.03 * coarse[sl][m])[:, None]
            amp[sl][m] = 0.5
    for yard in scene.yards:
        region = _region(yard, grid)
        if region is not None:
            sl, m = region
            tex = 1 + 0.08 * (coarse[sl][m] + fine[sl][m])
            img[sl][m] = np.asarray((122, 132, 138), np.float32) * tex[:, None]
            amp[sl][m] = 6.0
    _paint_roads(scene, date, grid, img, amp, fine)
    shadow = _shadows(scene, date, grid)
    dark = shadow > 0.004  # shadows are sparse: touch only their pixels
    sh = shadow[dark][:, None]
    img[dark] *= (1 - 0.55 * sh) * np.array([1.05, 1.0, 0.95], np.float32)
    amp[dark] *= 1 - 0.5 * sh[:, 0]
    _paint_trees(scene, date, grid, img, amp, fine)
    _paint_buildings(scene, date, grid, img, amp)
    np.clip(img, 0, 255, out=img)
    np.clip(amp, 0, 255, out=amp)
    return img.astype(np.uint8), amp.astype(np.uint8)


def _paint_roads(
    scene: Scene, date: str, grid: Grid, img: np.ndarray, amp: np.ndarray, fine: np.ndarray
) -> None:
    tone = 1.0 if date == "flight" else 1.12
    for r in scene.roads:
        cv2.polylines(
            img,
            [grid.px(r.points)],
            False,
            (128, 140, 148),
            grid.thick(r.width + 1.4),
            cv2.LINE_8,
            SHIFT,
        )
    asphalt = np.zeros((grid.height, grid.width), np.uint8)
    for r in scene.roads:
        g = (82 * tone, 84 * tone, 88 * tone) if r.major else (100 * tone, 106 * tone, 112 * tone)
        cv2.polylines(img, [grid.px(r.points)], False, g, grid.thick(r.width), cv2.LINE_8, SHIFT)
        cv2.polylines(
            asphalt, [grid.px(r.points)], False, 1, grid.thick(r.width), cv2.LINE_8, SHIFT
        )
    on = asphalt.astype(bool)
    img[on] *= (1 + 0.06 * fine[on])[:, None]
    amp[on] = 8.0
    for x, y, length, width, ang in scene.patches:
        shade = 0.8 if (int(x * 7 + y * 3) % 2) else 1.15
        box = geo.rotated_rect(np.array([x, y]), length, width, ang)
        _fill(img, box, grid, tuple(v * shade * tone for v in (82, 84, 88)))
    paint = np.zeros((grid.height, grid.width), np.float32)
    for r in scene.roads:
        if not r.major:
            continue
        s = geo.arc_lengths(r.points)
        d = np.gradient(r.points, axis=0)
        n = (
            np.column_stack([-d[:, 1], d[:, 0]])
            / np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)[:, None]
        )
        for off in (-(r.width / 2 - 0.4), r.width / 2 - 0.4):
            cv2.polylines(paint, [grid.px(r.points + off * n)], False, 1.0, 1, cv2.LINE_8, SHIFT)
        dash = (s % 9.0) < 3.0
        for i in np.flatnonzero(dash[:-1] & dash[1:]):
            a, b = grid.px(r.points[i : i + 2])
            cv2.line(
                paint, tuple(int(v) for v in a), tuple(int(v) for v in b), 1.0, 1, cv2.LINE_8, SHIFT
            )
    # A 0.15 m line covers only part of a pixel: blend by its share of the pixel width.
    strength = min(1.0, 0.15 / grid.gsd) * (0.9 if date == "flight" else 0.6)
    on = paint > 0
    img[on] += (paint[on] * strength)[:, None] * (np.float32(235) - img[on])
    for x, y, ang, ci, length, width in scene.cars.get(date, np.zeros((0, 6))):
        col = np.asarray(car_color(int(ci)))
        _fill(img, geo.rotated_rect(np.array([x, y]), length, width, ang), grid, tuple(col))
        u = np.array([math.cos(math.radians(ang)), math.sin(math.radians(ang))])
        _fill(
            img,
            geo.rotated_rect(np.array([x, y]) + u * 0.6, 1.0, width * 0.85, ang),
            grid,
            (40, 38, 35),
        )


def _paint_trees(
    scene: Scene, date: str, grid: Grid, img: np.ndarray, amp: np.ndarray, fine: np.ndarray
) -> None:
    if not len(scene.trees):
        return
    sun = scene.sun[date]
    a = math.radians(sun.azimuth)
    toward_sun = np.array([math.sin(a), math.cos(a)])
    crowns = np.zeros((grid.height, grid.width), np.uint8)
    season = 1.0 if date == "flight" else 1.12
    for k, (x, y, r, _) in enumerate(scene.trees):
        tint = 0.8 + 0.4 * ((k * 0.618) % 1.0)  # deterministic per-tree variation
        base = np.array([46, 92, 58]) * tint * season
        c = grid.px(np.array([x, y]))[0]
        cv2.circle(
            img, tuple(int(v) for v in c), grid.radius(r), tuple(base), -1, cv2.LINE_8, SHIFT
        )
        hi = grid.px(np.array([x, y]) + toward_sun * 0.35 * r)[0]
        cv2.circle(
            img,
            tuple(int(v) for v in hi),
            grid.radius(0.55 * r),
            tuple(base * 1.3),
            -1,
            cv2.LINE_8,
            SHIFT,
        )
        cv2.circle(crowns, tuple(int(v) for v in c), grid.radius(r), 1, -1, cv2.LINE_8, SHIFT)
    on = crowns.astype(bool)
    img[on] *= (1 + 0.25 * fine[on])[:, None]
    amp[on] = 16.0
