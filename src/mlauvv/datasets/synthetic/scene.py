"""The vector description of a synthetic world and its seeded generator.

A scene is resolution-free: roads are polylines with a width, fields are convex polygons with a
look per *date*, buildings are rotated rectangles with a height, trees are discs with a height,
ponds are polygons. :mod:`.paint` rasterises it at any GSD. Coordinates are local metres
(x east, y north) with the origin at the south-west corner of the world; :class:`WorldConfig`
places that corner in map coordinates.

Two dates exist: ``"flight"`` (what the UAV sees) and ``"reference"`` (the orthophoto, taken
another day). Roads, buildings, trees and ponds persist; field looks, cars and the sun change.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mlauvv.datasets.synthetic import _geom as g
from mlauvv.errors import ConfigError

DATES: tuple[str, ...] = ("flight", "reference")

# BGR albedo palettes (0-255) of plausible farmland materials.
_FIELD_COLORS = np.array(
    [
        (112, 140, 165),  # light bare soil
        (78, 98, 118),  # dark moist soil
        (82, 138, 108),  # pasture
        (70, 150, 98),  # young green crop
        (100, 165, 185),  # dry grass
        (96, 178, 204),  # ripe wheat
        (88, 120, 128),  # stubble
    ],
    dtype=float,
)
_ROOF_COLORS = np.array(
    [(60, 70, 150), (70, 80, 120), (95, 95, 100), (150, 150, 150), (60, 60, 64), (185, 185, 180)],
    dtype=float,
)
_CAR_COLORS = np.array(
    [(235, 235, 235), (30, 30, 30), (40, 40, 190), (180, 180, 180), (150, 80, 30)], dtype=float
)
FIELD_KINDS: tuple[str, ...] = ("smooth", "rows", "mottled", "stubble")


@dataclass(frozen=True)
class WorldConfig:
    """Parameters of a synthetic world (sizes in metres, densities per km²)."""

    width_m: float = 1000.0
    height_m: float = 1000.0
    gsd: float = 0.25
    """GSD (m/px) of the base raster the camera samples (detail is added at render time)."""
    origin: tuple[float, float] = (330000.0, 4544000.0)
    """Map ``(easting, northing)`` of the world's south-west corner (UTM 17N-like)."""
    crs: str = "EPSG:32617"
    road_spacing_m: float = 260.0
    farmsteads_per_km2: float = 14.0
    village: bool = True
    woodlot_fraction: float = 0.07
    ponds_per_km2: float = 2.0
    smooth_fraction: float = 0.4
    """Share of fields that are genuinely smooth (uniform, low-texture) on the flight date."""
    field_change_fraction: float = 0.3
    """Share of fields whose look changes completely between the flight and reference dates."""

    def __post_init__(self) -> None:
        if not (self.width_m >= 50 and self.height_m >= 50):
            raise ConfigError(
                f"world: size must be at least 50 m, got {self.width_m}x{self.height_m}"
            )
        if not (0.02 <= self.gsd <= 5):
            raise ConfigError(f"world: gsd must be in [0.02, 5] m/px, got {self.gsd}")
        if self.road_spacing_m < 40:
            raise ConfigError(f"world: road_spacing_m must be >= 40, got {self.road_spacing_m}")
        for k in ("smooth_fraction", "field_change_fraction", "woodlot_fraction"):
            if not 0 <= getattr(self, k) <= 1:
                raise ConfigError(f"world: {k} must be in [0, 1], got {getattr(self, k)}")


@dataclass(frozen=True)
class Road:
    points: np.ndarray
    """``(k, 2)`` centre line, local metres."""
    width: float
    major: bool


@dataclass(frozen=True)
class FieldLook:
    """How a field looks on one date. Amplitudes are relative to the albedo."""

    kind: str
    color: tuple[float, float, float]
    row_period: float = 0.0
    row_angle: float = 0.0
    """Radians from east of the row direction."""
    row_amp: float = 0.0
    mottle_amp: float = 0.02
    grain: float = 2.0
    """Std (gray levels) of the fine detail added at render time."""


@dataclass(frozen=True)
class Field:
    polygon: np.ndarray
    looks: dict[str, FieldLook]


@dataclass(frozen=True)
class Building:
    polygon: np.ndarray
    """``(4, 2)`` corners; the ridge of a gable roof runs along edge 0-1."""
    height: float
    gable: bool
    color: tuple[float, float, float]


@dataclass(frozen=True)
class Sun:
    azimuth: float
    """Degrees clockwise from north."""
    elevation: float

    def shadow_offset(self, height: float) -> np.ndarray:
        """Ground offset ``(dx, dy)`` metres of the shadow of a point ``height`` above ground."""
        a = math.radians(self.azimuth)
        length = height / math.tan(math.radians(self.elevation))
        return np.array([-math.sin(a), -math.cos(a)]) * length


@dataclass
class Scene:
    """Everything that is in the world, resolution-free."""

    config: WorldConfig
    roads: list[Road] = field(default_factory=list)
    crossings: list[tuple[np.ndarray, float]] = field(default_factory=list)
    """``(point (2,), radius m)`` of every road crossing: the crossroad areas."""
    fields: list[Field] = field(default_factory=list)
    buildings: list[Building] = field(default_factory=list)
    trees: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    """``(n, 4)``: x, y, crown radius, height."""
    ponds: list[np.ndarray] = field(default_factory=list)
    yards: list[np.ndarray] = field(default_factory=list)
    """Gravel yard and driveway polygons."""
    patches: np.ndarray = field(default_factory=lambda: np.zeros((0, 5)))
    """Road repair patches ``(n, 5)``: x, y, length, width, angle_deg."""
    cars: dict[str, np.ndarray] = field(default_factory=dict)
    """Per date, ``(n, 6)``: x, y, angle_deg, color index, length, width."""
    sun: dict[str, Sun] = field(default_factory=dict)


def _road_lines(rng: np.random.Generator, cfg: WorldConfig) -> list[Road]:
    w, h = cfg.width_m, cfg.height_m
    roads = []
    for axis, extent, other in ((0, w, h), (1, h, w)):
        k = max(1, round(extent / cfg.road_spacing_m))
        for i in range(k):
            pos = (i + 0.5 + rng.uniform(-0.25, 0.25)) * extent / k
            tilt = math.tan(rng.normal(0, 0.08))
            s = np.linspace(-30, other + 30, max(3, int(other / 90) + 2))
            lat = pos + (s - other / 2) * tilt + rng.normal(0, 5, s.size)
            pts = np.stack([lat, s] if axis == 0 else [s, lat], axis=1)
            major = bool(rng.random() < 0.5)
            width = rng.uniform(6.5, 8.0) if major else rng.uniform(4.0, 5.5)
            roads.append(Road(g.chaikin(pts, 3), width, major))
    if min(w, h) > 400 and rng.random() < 0.6:
        a = np.array([-30.0, rng.uniform(0.1, 0.5) * h])
        b = np.array([rng.uniform(0.5, 0.9) * w, h + 30])
        ctrl = np.linspace(a, b, 6) + rng.normal(0, 6, (6, 2))
        roads.append(Road(g.chaikin(ctrl, 3), rng.uniform(6.5, 8.0), True))
    return roads


def _crossings(roads: list[Road]) -> list[tuple[np.ndarray, float]]:
    out = []
    for i in range(len(roads)):
        for j in range(i + 1, len(roads)):
            for p in g.polyline_intersections(roads[i].points, roads[j].points):
                out.append((p, 0.75 * (roads[i].width + roads[j].width)))
    return out


def _field_look(rng: np.random.Generator, kind: str, poly: np.ndarray) -> FieldLook:
    color = _FIELD_COLORS[rng.integers(len(_FIELD_COLORS))] * rng.uniform(0.92, 1.08, 3)
    color = 0.7 * color + 0.3 * color.mean()  # aerial colours are muted by haze
    col = tuple(float(c) for c in np.clip(color, 20, 235))
    along = g.principal_angle(poly) + (0 if rng.random() < 0.7 else math.pi / 2)
    along += math.radians(rng.normal(0, 1.5))
    if kind == "smooth":
        return FieldLook("smooth", col, mottle_amp=rng.uniform(0.01, 0.03), grain=1.5)
    if kind == "rows":
        return FieldLook(
            "rows",
            col,
            row_period=rng.uniform(0.75, 2.5),
            row_angle=along,
            row_amp=rng.uniform(0.1, 0.22),
            mottle_amp=rng.uniform(0.03, 0.07),
            grain=5.0,
        )
    if kind == "mottled":
        return FieldLook("mottled", col, mottle_amp=rng.uniform(0.1, 0.18), grain=7.0)
    return FieldLook(
        "stubble",
        col,
        row_period=rng.uniform(3.0, 8.0),
        row_angle=along,
        row_amp=rng.uniform(0.04, 0.08),
        mottle_amp=rng.uniform(0.05, 0.1),
        grain=6.0,
    )


def _random_kind(rng: np.random.Generator, smooth_fraction: float) -> str:
    if rng.random() < smooth_fraction:
        return "smooth"
    return str(rng.choice(FIELD_KINDS[1:], p=[0.45, 0.3, 0.25]))


def _fields(rng: np.random.Generator, cfg: WorldConfig) -> list[Field]:
    m = 5.0
    todo = [
        np.array(
            [
                [-m, -m],
                [cfg.width_m + m, -m],
                [cfg.width_m + m, cfg.height_m + m],
                [-m, cfg.height_m + m],
            ]
        )
    ]
    done = []
    while todo:
        poly = todo.pop()
        area = g.polygon_area(poly)
        if area < rng.uniform(4000, 20000):
            done.append(poly)
            continue
        ang = g.principal_angle(poly)
        if rng.random() < 0.75:  # farmland is mostly surveyed on a grid: snap most splits to it
            ang = round(ang / (math.pi / 2)) * (math.pi / 2)
        ang += math.radians(rng.normal(0, 5))
        normal = np.array([math.cos(ang), math.sin(ang)])
        extent = np.ptp((poly - poly.mean(0)) @ normal)
        point = poly.mean(0) + normal * rng.uniform(-0.2, 0.2) * extent
        pieces = g.split_convex(poly, point, normal)
        (done if len(pieces) == 1 else todo).extend(pieces)
    out = []
    for poly in done:
        kind = _random_kind(rng, cfg.smooth_fraction)
        flight = _field_look(rng, kind, poly)
        if rng.random() < cfg.field_change_fraction:
            ref = _field_look(rng, _random_kind(rng, 0.5), poly)
        else:
            jitter = np.clip(np.array(flight.color) * rng.uniform(0.88, 1.12, 3), 20, 235)
            ref = FieldLook(
                flight.kind,
                tuple(float(c) for c in jitter),
                flight.row_period,
                flight.row_angle,
                flight.row_amp * rng.uniform(0.6, 1.2),
                flight.mottle_amp * rng.uniform(0.7, 1.3),
                flight.grain,
            )
        out.append(Field(poly, {"flight": flight, "reference": ref}))
    return out


def _near_roads(pts: np.ndarray, roads: list[Road], clearance: np.ndarray | float) -> np.ndarray:
    """Bool ``(n,)``: is each point closer than ``clearance`` to the edge of some road?"""
    bad = np.zeros(len(pts), bool)
    for r in roads:
        bad |= g.point_polyline_distance(pts, r.points) < r.width / 2 + clearance
    return bad


class _Placer:
    """Places buildings without overlaps or road conflicts."""

    def __init__(self, scene: Scene, rng: np.random.Generator):
        self.scene, self.rng = scene, rng
        self.discs: list[tuple[np.ndarray, float]] = []

    def free(self, center: np.ndarray, radius: float) -> bool:
        cfg = self.scene.config
        if not (
            radius < center[0] < cfg.width_m - radius and radius < center[1] < cfg.height_m - radius
        ):
            return False
        if any(np.hypot(*(center - c)) < radius + r for c, r in self.discs):
            return False
        return not _near_roads(center[None], self.scene.roads, radius + 2.0)[0]

    def building(
        self,
        center: np.ndarray,
        length: float,
        width: float,
        angle: float,
        height: float,
        gable: bool,
    ) -> bool:
        radius = 0.5 * math.hypot(length, width) + 1.5
        if not self.free(center, radius):
            return False
        color = _ROOF_COLORS[self.rng.integers(len(_ROOF_COLORS))] * self.rng.uniform(0.9, 1.1, 3)
        poly = g.rotated_rect(center, length, width, angle)
        self.scene.buildings.append(Building(poly, height, gable, tuple(float(c) for c in color)))
        self.discs.append((center, radius))
        return True


def _road_point(rng: np.random.Generator, road: Road) -> tuple[np.ndarray, np.ndarray]:
    """A random point on a road and the unit tangent there."""
    s = g.arc_lengths(road.points)
    t = rng.uniform(0.05, 0.95) * s[-1]
    i = int(np.clip(np.searchsorted(s, t) - 1, 0, len(s) - 2))
    d = road.points[i + 1] - road.points[i]
    d = d / max(np.hypot(*d), 1e-9)
    return road.points[i] + d * (t - s[i]), d


def _farmstead(scene: Scene, placer: _Placer, rng: np.random.Generator) -> bool:
    """Try to place a farmstead (buildings, yard, driveway) beside a random road."""
    road = scene.roads[rng.integers(len(scene.roads))]
    p, d = _road_point(rng, road)
    if any(np.hypot(*(p - c)) < 30 for c, _ in scene.crossings):
        return False
    nrm = np.array([-d[1], d[0]]) * rng.choice([-1.0, 1.0])
    ang = math.degrees(math.atan2(d[1], d[0]))
    yard = p + nrm * (road.width / 2 + rng.uniform(22, 32))
    placed = []
    kinds = [(11, 9, 7, True)] + [
        (rng.uniform(18, 34), rng.uniform(11, 17), rng.uniform(6, 9), bool(rng.random() < 0.5))
        if rng.random() < 0.6
        else (rng.uniform(6, 10), rng.uniform(4, 6), rng.uniform(3, 4), False)
        for _ in range(int(rng.integers(1, 5)))
    ]
    for length, width, height, gable in kinds:
        for _ in range(12):
            c = yard + d * rng.uniform(-25, 25) + nrm * rng.uniform(-12, 14)
            a = ang + (90.0 if rng.random() < 0.3 else 0.0) + rng.normal(0, 2)
            if placer.building(c, length, width, a, height, gable):
                placed.append(c)
                break
    if placed:
        pts = np.array(placed)
        lo = pts @ d
        hi = pts @ nrm
        corners = [
            d * a + nrm * b
            for a in (lo.min() - 10, lo.max() + 10)
            for b in (hi.min() - 7, hi.max() + 7)
        ]
        scene.yards.append(np.array([corners[0], corners[1], corners[3], corners[2]]))
        drive_len = float((yard - p) @ nrm)
        scene.yards.append(g.rotated_rect(p + nrm * drive_len / 2, 3.5, abs(drive_len), ang + 90))
    return bool(placed)


def _village(scene: Scene, placer: _Placer, rng: np.random.Generator) -> None:
    cfg = scene.config
    center = np.array([cfg.width_m, cfg.height_m]) * rng.uniform(0.3, 0.7, 2)
    if scene.crossings:
        dists = [np.hypot(*(c - center)) for c, _ in scene.crossings]
        center = scene.crossings[int(np.argmin(dists))][0]
    for road in scene.roads:
        if g.point_polyline_distance(center[None], road.points)[0] > 5:
            continue
        pts = road.points
        for i in range(len(pts) - 1):
            mid = 0.5 * (pts[i] + pts[i + 1])
            if np.hypot(*(mid - center)) > 140:
                continue
            d = pts[i + 1] - pts[i]
            seg = np.hypot(*d)
            d = d / max(seg, 1e-9)
            nrm = np.array([-d[1], d[0]])
            ang = math.degrees(math.atan2(d[1], d[0]))
            for t in np.arange(0, seg, rng.uniform(18, 26)):
                for side in (-1.0, 1.0):
                    if rng.random() < 0.8:
                        length, width = rng.uniform(9, 15), rng.uniform(7, 10)
                        c = (
                            pts[i]
                            + d * t
                            + side * nrm * (road.width / 2 + rng.uniform(9, 14) + width / 2)
                        )
                        placer.building(
                            c,
                            length,
                            width,
                            ang + rng.normal(0, 2),
                            rng.uniform(5, 8),
                            rng.random() < 0.8,
                        )


def _trees(scene: Scene, rng: np.random.Generator) -> np.ndarray:
    cfg = scene.config
    trees = []
    area_total = cfg.width_m * cfg.height_m
    order = rng.permutation(len(scene.fields))
    wood = 0.0
    for i in order:
        if wood >= cfg.woodlot_fraction * area_total:
            break
        poly = scene.fields[i].polygon
        area = g.polygon_area(poly)
        if area > 0.5 * cfg.woodlot_fraction * area_total + 5000:
            continue
        wood += area
        lo, hi = poly.min(0), poly.max(0)
        n = int(area / 16)
        pts = lo + rng.random((n, 2)) * (hi - lo)
        inside = g.points_in_convex(pts, poly)
        pts = pts[inside]
        trees.append(
            np.column_stack([pts, rng.uniform(2.0, 4.0, len(pts)), rng.uniform(8, 16, len(pts))])
        )
    for road in scene.roads:
        if rng.random() < 0.35:
            s = g.arc_lengths(road.points)
            side = rng.choice([-1.0, 1.0])
            for t in np.arange(rng.uniform(0, 10), s[-1], rng.uniform(8, 14)):
                i = int(np.clip(np.searchsorted(s, t) - 1, 0, len(s) - 2))
                d = road.points[i + 1] - road.points[i]
                d = d / max(np.hypot(*d), 1e-9)
                p = (
                    road.points[i]
                    + d * (t - s[i])
                    + side * np.array([-d[1], d[0]]) * (road.width / 2 + 5)
                )
                trees.append(np.array([[*p, rng.uniform(2.5, 4.0), rng.uniform(8, 14)]]))
    for b in scene.buildings:
        if rng.random() < 0.5:
            c = b.polygon.mean(0) + rng.normal(0, 14, 2)
            trees.append(np.array([[*c, rng.uniform(2.5, 4.5), rng.uniform(8, 14)]]))
    if not trees:
        return np.zeros((0, 4))
    t = np.vstack(trees)
    keep = ~_near_roads(t[:, :2], scene.roads, t[:, 2] + 0.5)
    for b in scene.buildings:
        c = b.polygon.mean(0)
        keep &= (
            np.hypot(*(t[:, :2] - c).T) > 0.5 * np.hypot(*(b.polygon[2] - b.polygon[0])) + t[:, 2]
        )
    for pond in scene.ponds:
        c = pond.mean(0)
        keep &= np.hypot(*(t[:, :2] - c).T) > np.max(np.hypot(*(pond - c).T)) + t[:, 2]
    return t[keep]


def _ponds(scene: Scene, placer: _Placer, rng: np.random.Generator) -> None:
    cfg = scene.config
    n = rng.poisson(cfg.ponds_per_km2 * cfg.width_m * cfg.height_m / 1e6)
    for _ in range(int(n)):
        r = rng.uniform(12, 35)
        for _ in range(20):
            c = rng.uniform([r, r], [cfg.width_m - r, cfg.height_m - r])
            if placer.free(c, r * 1.2 + 3):
                ang = np.linspace(0, 2 * math.pi, 28, endpoint=False)
                wob = (
                    1
                    + 0.12 * np.sin(2 * ang + rng.uniform(0, 6))
                    + 0.07 * np.sin(3 * ang + rng.uniform(0, 6))
                )
                scene.ponds.append(
                    c
                    + np.column_stack([np.cos(ang), np.sin(ang)])
                    * (r * wob)[:, None]
                    * [1.0, rng.uniform(0.6, 1.0)]
                )
                placer.discs.append((c, r * 1.2))
                break


def _road_extras(scene: Scene, rng: np.random.Generator) -> None:
    patches, cars = [], {d: [] for d in DATES}
    for road in scene.roads:
        s = g.arc_lengths(road.points)
        for t in rng.uniform(0, s[-1], rng.poisson(s[-1] / 70)):
            p, d = _road_point_at(road, s, t)
            off = rng.uniform(-0.25, 0.25) * road.width
            patches.append(
                [
                    *(p + off * np.array([-d[1], d[0]])),
                    rng.uniform(2, 9),
                    rng.uniform(1, road.width / 2),
                    math.degrees(math.atan2(d[1], d[0])),
                ]
            )
        for date in DATES:
            for t in rng.uniform(0, s[-1], rng.poisson(s[-1] / 120)):
                p, d = _road_point_at(road, s, t)
                lane = rng.choice([-1.0, 1.0]) * road.width / 4
                cars[date].append(
                    [
                        *(p + lane * np.array([-d[1], d[0]])),
                        math.degrees(math.atan2(d[1], d[0])),
                        rng.integers(len(_CAR_COLORS)),
                        rng.uniform(4.0, 5.0),
                        rng.uniform(1.7, 1.9),
                    ]
                )
    scene.patches = np.array(patches).reshape(-1, 5)
    scene.cars = {d: np.array(v).reshape(-1, 6) for d, v in cars.items()}


def _road_point_at(road: Road, s: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    i = int(np.clip(np.searchsorted(s, t) - 1, 0, len(s) - 2))
    d = road.points[i + 1] - road.points[i]
    d = d / max(np.hypot(*d), 1e-9)
    return road.points[i] + d * (t - s[i]), d


def car_color(index: int) -> tuple[float, float, float]:
    return tuple(float(c) for c in _CAR_COLORS[int(index) % len(_CAR_COLORS)])


def generate_scene(rng: np.random.Generator, config: WorldConfig) -> Scene:
    """Generate a scene from ``rng`` (all randomness comes from it, in a fixed order)."""
    scene = Scene(config)
    scene.roads = _road_lines(rng, config)
    scene.crossings = _crossings(scene.roads)
    scene.fields = _fields(rng, config)
    placer = _Placer(scene, rng)
    if config.village and min(config.width_m, config.height_m) >= 300:
        _village(scene, placer, rng)
    area_km2 = config.width_m * config.height_m / 1e6
    for _ in range(max(1, round(config.farmsteads_per_km2 * area_km2 * rng.uniform(0.7, 1.3)))):
        for _attempt in range(10):
            if _farmstead(scene, placer, rng):
                break
    _ponds(scene, placer, rng)
    scene.trees = _trees(scene, rng)
    _road_extras(scene, rng)
    az = rng.uniform(120, 240)
    scene.sun = {
        "flight": Sun(az, rng.uniform(35, 60)),
        "reference": Sun(
            (az + rng.choice([-1, 1]) * rng.uniform(40, 90)) % 360, rng.uniform(28, 60)
        ),
    }
    return scene
