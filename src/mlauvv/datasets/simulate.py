"""Seeded synthetic measurement sequences for fusers: truth, VO displacements, absolute fixes.

This is the fusion problem without the vision: a smooth truth trajectory, VO displacements
with noise and a small systematic scale/heading bias (so that dead reckoning drifts, as real VO
does), and absolute fixes with Gaussian noise plus occasional gross outliers (template matching
that locks onto the wrong place), some of them missing. Used by tests, benches and demos.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mlauvv.errors import ConfigError
from mlauvv.framework.core.types import Measurement


@dataclass(frozen=True)
class SimStep:
    """One frame: ``truth`` ``(2,)`` map metres; ``displacement`` from the previous frame
    (``None`` for the first frame); ``fix`` the absolute measurement (valid or not)."""

    index: int
    timestamp: float
    truth: np.ndarray
    displacement: Measurement | None
    fix: Measurement


def simulate_sequence(
    *,
    n_frames: int = 200,
    seed: int = 0,
    dt: float = 1.0,
    speed: float = 3.0,
    origin: tuple[float, float] = (500_000.0, 4_500_000.0),
    vo_sigma: float = 0.3,
    vo_scale_bias: float = 0.03,
    vo_heading_bias_deg: float = 1.0,
    fix_sigma: float = 4.0,
    outlier_rate: float = 0.1,
    outlier_sigma: float = 40.0,
    missing_rate: float = 0.1,
) -> list[SimStep]:
    """A deterministic (per ``seed``) sequence of ``n_frames`` :class:`SimStep`.

    The truth flies at ``speed`` m/s on a gently turning path; VO displacements get a scale
    error ``vo_scale_bias``, a rotation ``vo_heading_bias_deg`` and N(0, vo_sigma^2) noise;
    fixes get N(0, fix_sigma^2), with probability ``outlier_rate`` an extra
    N(0, outlier_sigma^2) error and with probability ``missing_rate`` no fix at all.
    """
    if n_frames < 1:
        raise ConfigError(f"simulate_sequence: n_frames must be >= 1, got {n_frames}")
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames) * dt
    heading = 0.3 + 0.8 * np.sin(2 * math.pi * t / max(60.0 * dt, n_frames * dt / 2))
    step = speed * dt * np.column_stack([np.sin(heading), np.cos(heading)])
    truth = np.asarray(origin, dtype=float) + np.vstack([[0.0, 0.0], np.cumsum(step[1:], axis=0)])
    b = math.radians(vo_heading_bias_deg)
    rot = np.array([[math.cos(b), math.sin(b)], [-math.sin(b), math.cos(b)]])
    vo_cov = np.eye(2) * vo_sigma**2
    fix_cov = np.eye(2) * fix_sigma**2
    out: list[SimStep] = []
    for i in range(n_frames):
        disp = None
        if i > 0:
            d = (1.0 + vo_scale_bias) * (rot @ (truth[i] - truth[i - 1]))
            d = d + rng.normal(0.0, vo_sigma, 2)
            disp = Measurement(
                position=d, covariance=vo_cov, confidence=1.0, source="sim-vo", kind="displacement"
            )
        noise = rng.normal(0.0, fix_sigma, 2)
        if rng.random() < outlier_rate:
            noise = noise + rng.normal(0.0, outlier_sigma, 2)
        if rng.random() < missing_rate:
            fix = Measurement.invalid("simulated: no match", source="sim-cv")
        else:
            fix = Measurement(
                position=truth[i] + noise, covariance=fix_cov, confidence=1.0, source="sim-cv"
            )
        out.append(SimStep(i, float(t[i]), truth[i].copy(), disp, fix))
    return out
