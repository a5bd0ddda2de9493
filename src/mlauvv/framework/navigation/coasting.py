"""Coasting over a VO gap: the last valid displacement carried on along the heading's turn."""

from __future__ import annotations

import numpy as np

from mlauvv.framework.core.types import Measurement
from mlauvv.framework.navigation.heading import HeadingState, wrap180


def coast_displacement(
    last: tuple[Measurement, float, float],
    h_before: float,
    heading: HeadingState,
    dt: float,
    k: int,
    why: str,
    *,
    sigma_mps: float,
    wind_ratio: float,
) -> Measurement:
    """The last valid displacement carried over a VO gap (constant speed, constant turn
    rate): scaled by the frame interval and laid along the chord of the turn the heading
    state made over this interval (``h_before`` to ``heading.mean``): pointing at the mean
    heading, shortened by ``sinc`` of half the turn (a U-turn's chord is 2/pi of its arc).

    ``last`` is (displacement, heading, interval) of the last valid VO. Less certain with every
    coasted frame ``k`` (``sigma_mps``: :attr:`NavigatorConfig.coast_sigma_mps`), across the
    chord by the heading's own sigma, and along it by how much a wind may change the ground
    speed after the turn since the last valid VO (``wind_ratio``: see
    :attr:`NavigatorConfig.coast_wind_ratio`): at a strip turn a fixed wing flies back into or
    with the wind, and its ground speed halves or doubles.
    """
    meas, last_heading, last_dt = last
    turn_here = wrap180(heading.mean - h_before)
    mid = h_before + turn_here / 2.0
    turn = float(np.deg2rad(wrap180(mid - last_heading)))
    # Headings turn clockwise from north: rotate (east, north) by -turn in math sense.
    c, s = np.cos(turn), np.sin(turn)
    d = meas.position.copy()
    d = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])
    if np.isfinite(dt) and np.isfinite(last_dt) and dt > 0 and last_dt > 0:
        d = d * (dt / last_dt)
    half = np.deg2rad(turn_here) / 2.0
    d = d * (np.sin(half) / half if abs(half) > 1e-9 else 1.0)
    base = meas.covariance if meas.covariance is not None else np.zeros((2, 2))
    step = dt if np.isfinite(dt) and dt > 0 else 1.0
    cov = base + np.eye(2) * k * (sigma_mps * step) ** 2
    length = float(np.hypot(*d))
    if length > 0:
        u = d / length
        across = np.array([-u[1], u[0]])
        s_head = np.deg2rad(min(heading.sigma, 90.0))
        since = np.deg2rad(wrap180(heading.mean - last_heading))
        s_along = length * wind_ratio * 2.0 * abs(np.sin(since / 2.0))
        cov = cov + (length * s_head) ** 2 * np.outer(across, across)
        cov = cov + s_along**2 * np.outer(u, u)
    return Measurement(
        position=d,
        covariance=cov,
        confidence=float("nan"),
        valid=True,
        reason=f"coasting {k}: last valid displacement turned {np.rad2deg(turn):+.1f} deg ({why})",
        source=f"{meas.source}:coast",
        runtime_ms=0.0,
        kind="displacement",
    )
