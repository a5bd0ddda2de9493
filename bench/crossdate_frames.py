"""Fix-level test cases for the robust-matching benches: synthetic-world and NAIP cross-date frames.

Not a benchmark itself: ``bench_robust.py`` and ``calibrate_fix_covariance.py`` import it.

* :func:`synthetic_cases`: frames of ``render_flight(seed)`` (the synthetic world; its reference
  is painted on another date), every ``stride``-th frame.
* :func:`naip_cases`: nadir frames rendered from the NAIP 2010 orthophoto (5 m/px, upsampled to
  the frame GSD, plus sensor noise) at random positions and headings, located against the NAIP
  2020 orthophoto: the same place ten years later. Until the overmap renderer is on main this
  is the cross-date pair (``../shared/data/naip`` or ``$MLAUVV_DATA/naip``).

Each case holds the frame, the reference, and a seeded heading prior (truth + N(0, std)) and
position prior (truth + uniform on a disk), so that every pipeline sees the same priors.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from mlauvv.framework.core.geometry import image_to_ground
from mlauvv.framework.core.types import CameraIntrinsics, Frame, FrameRecord, ReferenceMap

NAIP_OLD = "m_4709963_se_14_1_20100629.tif"
NAIP_NEW = "m_4709963_se_14_1_20200831.tif"


@dataclass(frozen=True)
class Case:
    frame: Frame
    """The frame; its record's heading is the (noisy) heading prior, position the truth."""
    reference: ReferenceMap
    prior: tuple[float, float]
    true_heading: float
    heading_std: float
    window_m: float
    tag: str


def data_dir() -> Path | None:
    env = os.environ.get("MLAUVV_DATA")
    here = Path(__file__).resolve().parents[1]
    for cand in ([Path(env)] if env else []) + [here.parent / "shared" / "data"]:
        if (cand / "naip" / NAIP_OLD).is_file():
            return cand
    return None


def _priors(rng, pos, heading, heading_std, offset_m):
    r = offset_m * math.sqrt(rng.random())
    a = 2 * math.pi * rng.random()
    prior = (pos[0] + r * math.cos(a), pos[1] + r * math.sin(a))
    return prior, (heading + heading_std * rng.standard_normal()) % 360.0


def synthetic_cases(
    seed: int, *, stride: int = 20, heading_std: float = 10.0, offset_m: float = 20.0,
    window_m: float = 200.0, limit: int | None = None,
) -> Iterator[Case]:  # fmt: skip
    from mlauvv.datasets.synthetic import render_flight

    flight = render_flight(seed=seed)
    idx = list(range(0, len(flight), stride))[:limit]
    for i in idx:
        frame = flight[i]
        rec = frame.record
        rng = np.random.default_rng([seed, i, 77])
        prior, h_prior = _priors(rng, rec.position, rec.heading, heading_std, offset_m)
        noisy = Frame(dataclasses.replace(rec, heading=h_prior), frame.image)
        yield Case(noisy, flight.reference, prior, rec.heading, heading_std, window_m,
                   f"synthetic seed {seed}")  # fmt: skip


def naip_camera(altitude: float, gsd: float = 2.5) -> CameraIntrinsics:
    f = altitude / gsd
    return CameraIntrinsics(fx=f, fy=f, cx=179.5, cy=143.5, width=360, height=288)


def naip_cases(
    seed: int, n: int, *, altitude: float = 600.0, heading_std: float = 10.0,
    offset_m: float = 100.0, noise: float = 4.0, root: Path | None = None,
    same_date: bool = False,
) -> Iterator[Case]:  # fmt: skip
    """``n`` frames from NAIP 2010 located against NAIP 2020 (window: frame box + 2 offsets).

    ``same_date``: against the 2010 image itself (a same-date control).
    """
    root = root or data_dir()
    if root is None:
        raise FileNotFoundError("NAIP data not found: set MLAUVV_DATA or place ../shared/data")
    old = ReferenceMap.from_file(root / "naip" / NAIP_OLD)
    new = old if same_date else ReferenceMap.from_file(root / "naip" / NAIP_NEW)
    cam = naip_camera(altitude)
    gsd = cam.gsd(altitude)
    radius = 0.5 * math.hypot(cam.width, cam.height) * gsd
    e0, n0, e1, n1 = (max(a, b) if i < 2 else min(a, b)
                      for i, (a, b) in enumerate(zip(old.extent(), new.extent(), strict=True)))  # fmt: skip
    rng = np.random.default_rng([seed, 2010])
    u, v = np.meshgrid(np.arange(cam.width), np.arange(cam.height))
    window = 2 * radius + 2 * offset_m + 20.0
    for i in range(n):
        pos = (rng.uniform(e0 + radius, e1 - radius), rng.uniform(n0 + radius, n1 - radius))
        heading = float(rng.uniform(0, 360))
        de, dn = image_to_ground(u - cam.cx, v - cam.cy, heading, gsd)
        col, row = old.map_to_pixel(pos[0] + de, pos[1] + dn)
        img = cv2.remap(old.gray, col.astype(np.float32), row.astype(np.float32),
                        cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)  # fmt: skip
        img = np.clip(img + rng.normal(0, noise, img.shape), 0, 255).astype(np.uint8)
        prior, h_prior = _priors(rng, pos, heading, heading_std, offset_m)
        rec = FrameRecord(
            i, float(i), cam, altitude, heading=h_prior, position=pos, name=f"naip{i}"
        )
        pair = "2010 vs 2010" if same_date else "2010 vs 2020"
        yield Case(Frame(rec, img), new, prior, heading, heading_std, window,
                   f"NAIP {pair}, {altitude:.0f} m, seed {seed}")  # fmt: skip


def heading_error(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)
