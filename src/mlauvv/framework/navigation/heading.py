"""Heading as estimated state: a one-dimensional Kalman filter on the circle.

Position lives in the fuser's particles; the heading beside it in this small filter, because
every source that informs it (VO's rotation between frames, a compass or GPS-track prior, the
heading a fix found) is close to Gaussian and arrives once a frame, and because the papers'
fusers are 2-D. Angles are degrees clockwise from north (README convention); innovations are
wrapped to (-180, 180] so that 359 -> 1 is a 2 deg turn.

A flight without a heading column starts *unknown*: sigma :data:`UNKNOWN_SIGMA_DEG`, which tells
the fix to search all headings, until a fix reports the heading it found.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

UNKNOWN_SIGMA_DEG = 180.0
"""Sigma of a heading about which nothing is known (a fix then searches all 360 deg)."""


def wrap180(angle_deg: float) -> float:
    """``angle_deg`` wrapped to (-180, 180]."""
    a = math.fmod(float(angle_deg) + 180.0, 360.0)
    if a <= 0:
        a += 360.0
    return a - 180.0


PRIOR_MEMORY = 0.05
"""Weight of the newest prior innovation in the running estimate of the priors' own noise."""
DISAGREE_FRAMES = 5
"""Priors beyond 3 sigma of the state this many frames in a row reset the heading to them."""
PRIOR_FLOOR_DEG = 0.5
"""The priors are never trusted to better than this (deg, 1-sigma)."""


@dataclass
class HeadingState:
    """Mean (deg, in [0, 360)) and variance (deg^2) of the heading.

    ``prior_var`` is the running estimate of the heading priors' error variance: it starts at
    the configured (generous) sigma and follows the priors' innovations (``E[v^2] = P + R``,
    so ``R ~ mean(v^2) - P``; a Sage-Husa style adaptive noise), between
    :data:`PRIOR_FLOOR_DEG` and the configured sigma. So a 1 deg compass is used as one, and a
    GPS track off by tens of degrees is not trusted more than the configuration says.
    """

    mean: float = 0.0
    var: float = UNKNOWN_SIGMA_DEG**2
    prior_var: float = UNKNOWN_SIGMA_DEG**2
    prior_max_var: float = UNKNOWN_SIGMA_DEG**2
    disagree: int = 0
    """Frames in a row whose prior lay beyond 3 sigma of the state (see :meth:`update_prior`)."""

    @property
    def sigma(self) -> float:
        return math.sqrt(self.var)

    @property
    def known(self) -> bool:
        return self.sigma < UNKNOWN_SIGMA_DEG

    @classmethod
    def start(cls, prior_deg: float | None, prior_sigma_deg: float) -> HeadingState:
        """From a heading prior (None or NaN: unknown)."""
        r = min(prior_sigma_deg, UNKNOWN_SIGMA_DEG) ** 2
        if prior_deg is None or not math.isfinite(prior_deg):
            return cls(prior_var=r, prior_max_var=r)
        return cls(float(prior_deg) % 360.0, r, prior_var=r, prior_max_var=r)

    def update_prior(self, prior_deg: float | None) -> bool:
        """Take a frame's heading prior, with the adapted prior noise, where it says more than
        the state: a prior's error is not white (a compass bias, a GPS track's crab angle
        lasting a whole strip), so fusing it every frame would pull a state that fixes and VO
        hold to within a degree towards a bias of tens (measured: 0.2 deg a frame, for a 30
        deg-off prior)."""
        if prior_deg is None or not math.isfinite(prior_deg):
            return False
        if self.known:
            v2 = wrap180(prior_deg - self.mean) ** 2
            # Priors that keep contradicting the state beyond 3 sigma of both (at their
            # configured, generous noise) mean the state is wrong, e.g. turned half-way round
            # by a false fix at a strip turn: start again from the prior.
            self.disagree = self.disagree + 1 if v2 > 9.0 * (self.var + self.prior_max_var) else 0
            if self.disagree >= DISAGREE_FRAMES:
                self.reset(prior_deg, math.sqrt(self.prior_max_var))
                self.disagree = 0
                return True
            est = (1 - PRIOR_MEMORY) * self.prior_var + PRIOR_MEMORY * max(v2 - self.var, 0.0)
            self.prior_var = min(max(est, PRIOR_FLOOR_DEG**2), self.prior_max_var)
        if self.var <= self.prior_var:
            return False
        return self.update(prior_deg, math.sqrt(self.prior_var))

    def predict(self, turn_deg: float, var_deg2: float) -> None:
        """Turn by ``turn_deg`` (clockwise) with added variance ``var_deg2`` (capped at unknown)."""
        self.mean = (self.mean + float(turn_deg)) % 360.0
        self.var = min(self.var + max(float(var_deg2), 0.0), UNKNOWN_SIGMA_DEG**2)

    def update(self, measured_deg: float, sigma_deg: float, gate_sigmas: float = 3.0) -> bool:
        """Kalman update with a heading measurement; False (and no change) when it is not
        finite or lies more than ``gate_sigmas`` combined sigmas away (a wrong match)."""
        if not (math.isfinite(measured_deg) and math.isfinite(sigma_deg) and sigma_deg > 0):
            return False
        r = sigma_deg**2
        innovation = wrap180(measured_deg - self.mean)
        if self.known and innovation**2 > gate_sigmas**2 * (self.var + r):
            return False
        gain = self.var / (self.var + r)
        self.mean = (self.mean + gain * innovation) % 360.0
        self.var = (1.0 - gain) * self.var
        return True

    def reset(self, measured_deg: float, sigma_deg: float) -> None:
        """Re-seed from a relocalisation fix (the old belief is worth nothing)."""
        self.mean, self.var = float(measured_deg) % 360.0, float(sigma_deg) ** 2


LENGTH_TOLERANCE = 0.1
"""Largest relative difference between the distance VO flew and the one the fixes show."""
TRACK_FLOOR_DEG = 2.0
"""A track heading is never taken as better than this (fix covariances are optimistic)."""


@dataclass
class TrackHeading:
    """The heading seen from the track: accepted fixes against VO integrated between them.

    VO's displacements are turned into map axes with the state's heading; if that heading is
    off by ``delta``, their sum between two accepted fixes points ``delta`` away from the line
    between the fixes. Over a baseline of ``min_baseline_m`` or more this measures the heading
    without any rotation search in the fix (a fix 1 m off over a 30 m baseline: 2 deg). A frame
    that VO could not measure breaks the chain; a relocalisation restarts it.
    """

    min_baseline_m: float
    anchor: tuple[float, float] | None = None
    anchor_var: float = 0.0
    moved: tuple[float, float] = (0.0, 0.0)
    moved_var: float = 0.0
    pending: float | None = None
    """A track heading the state refused as too far off, waiting for the next to agree."""

    def restart(self, position=None, var: float = 0.0) -> None:
        self.anchor = None if position is None else (float(position[0]), float(position[1]))
        self.anchor_var, self.moved, self.moved_var = float(var), (0.0, 0.0), 0.0

    def add_vo(self, displacement, var: float) -> None:
        """A valid VO displacement (map metres, turned with the state's heading)."""
        self.moved = (
            self.moved[0] + float(displacement[0]),
            self.moved[1] + float(displacement[1]),
        )
        self.moved_var += max(float(var), 0.0)

    def add_fix(self, position, var: float) -> tuple[float, float] | None:
        """An accepted fix: ``(delta_deg, sigma_deg)`` of the heading error when the baseline
        since the anchor is long enough (the fix then becomes the anchor), else None."""
        if self.anchor is None:
            self.restart(position, var)
            return None
        fe, fn = float(position[0]) - self.anchor[0], float(position[1]) - self.anchor[1]
        base = math.hypot(fe, fn)
        spread = math.sqrt(self.anchor_var + max(float(var), 0.0) + self.moved_var)
        vo_len = math.hypot(*self.moved)
        if base < max(self.min_baseline_m, 8.0 * spread):
            return None
        if abs(vo_len / base - 1.0) > LENGTH_TOLERANCE:
            # VO and the fixes disagree on the distance flown: one of the fixes is a false
            # match that passed the gate (seen on the synthetic world: 20-30 m off). Skip.
            self.restart(position, var)
            return None
        # Bearings clockwise from north: atan2(east, north).
        delta = wrap180(math.degrees(math.atan2(fe, fn) - math.atan2(*self.moved)))
        sigma = max(math.degrees(spread / base), TRACK_FLOOR_DEG)
        self.restart(position, var)
        return delta, sigma
