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
from collections import deque
from dataclasses import dataclass, field

SEARCH_ABOVE_DEG = 30.0
"""A fix searches headings when 3 sigma of the heading exceeds this: edge matching tolerates
a few degrees, and on the synthetic world the best confidence over headings is 5-15 deg off
often enough that searching at every frame made the heading worse (9 deg mean error over 250
frames of seed 0, against 0.6 deg without)."""
MATCH_TOLERANCE_DEG = 3.0
"""Heading error (1 sigma) a fix is assumed to tolerate without searching: turns that nothing
measured beyond it make the next fix search (see :attr:`HeadingState.needs_search`)."""
RECOVER_SEARCH_SIGMA_DEG = 5.0
"""While recovering (:attr:`HeadingState.recovering`) a fix searches the heading whenever its
sigma exceeds this: nothing else measures the heading there (the priors are noise), and a state
9 deg off with a sigma of 9.3 deg (3 sigma short of :data:`SEARCH_ABOVE_DEG`) flew 200 frames of
synthetic seed 45 on false fixes 40-110 m off without ever searching."""
JITTER_DEG = 20.0
"""Median disagreement (deg, absolute) of the priors' frame-to-frame changes with the turns
VO measured beyond which the priors are white noise (see :attr:`HeadingState.recovering`)."""
JITTER_FRAMES = 10
"""Frame pairs before the priors' jitter is judged (see :attr:`HeadingState.recovering`)."""
JITTER_WINDOW = 100
"""The latest frame pairs whose median judges it."""
DOUBT_AFTER_MISSES = 3
"""Fixes refused in a row after which the heading is put in doubt (:meth:`HeadingState.doubt`)."""
PLAUSIBLE_TURN_DPS = 30.0
"""How fast (deg/s, 1 sigma) a drone may turn while VO cannot see it, against which the
priors' change over the gap is weighed (the synthetic flights turn at up to 100 deg/s for a
frame; a fixed wing banked 30 deg at 20 m/s turns at 16 deg/s)."""
TURN_MEMORY_S = 1.0
"""Time constant (s) with which an unmeasured turn rate decays to straight flight."""
TURN_RATE_DOUBT = 0.5
"""1-sigma of an unmeasured turn rate as a share of the last measured one."""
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
OFFSET_MIN_FRAMES = 10
"""The priors' running mean is not trusted before this many frames (see ``_watch_offset``)."""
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
    offset: float = 0.0
    """Running mean of the priors' innovations (prior - state), see :meth:`_watch_offset`."""
    offset_w2: float = 0.0
    """Sum of the squared weights of that mean (its variance is ``prior_var * offset_w2``)."""
    offset_n: int = 0
    doubted: int = 0
    """How often the priors' mean put the state in doubt (see :meth:`_watch_offset`)."""
    jitter_abs: deque[float] = field(default_factory=lambda: deque(maxlen=JITTER_WINDOW))
    """|change of the priors - turn VO measured| (deg) of the latest frame pairs."""
    jitter: float = 0.0
    """Their median (deg), once there are :data:`JITTER_FRAMES` of them (see :attr:`recovering`)."""
    has_priors: bool = True
    """False for a flight that started without a heading prior."""
    recover_with_priors: bool = True
    """Recover the heading from the images also when the flight has priors, once their
    changes show them to be noise (see :attr:`recovering`)."""
    refused: float | None = None
    """The last searched heading the gate refused, relative to the state (deg)."""
    recheck: bool = False
    """The next fix searches the heading whatever the sigma (set by :meth:`doubt`)."""
    rate_dps: float = 0.0
    """The last turn rate VO measured (deg/s), decaying while VO cannot (:meth:`turn_model`)."""
    unmeasured_var: float = 0.0
    """Variance added by turns nothing measured (VO failed: :meth:`coast`) since a fix last
    measured the heading; see :attr:`needs_search`."""

    @property
    def sigma(self) -> float:
        return math.sqrt(self.var)

    @property
    def recovering(self) -> bool:
        """Is the heading to be recovered from the images (no priors, or priors that are
        white noise)? The evidence is how the priors' frame-to-frame changes disagree with the
        turns VO measured: their *median* absolute difference over the latest
        :data:`JITTER_WINDOW` pairs (after :data:`JITTER_FRAMES`) beyond :data:`JITTER_DEG`.
        Priors with 30 deg of white noise change by 42 deg (1 sigma) of noise a frame: median
        28 deg on synthetic seed 45. A GPS track is smooth: on the real Seneca flight it
        disagrees with VO by a median of 11 deg (VO sees the camera turn by +-10-15 deg,
        alternating from frame to frame, which the track does not follow; at most 13 deg over
        any 100 pairs there), though by 31 deg RMS, from the few pairs at strip turns (track
        lag, VO's false 150-170 deg rotations); an RMS test cannot tell the two apart, the
        median can. A 3 deg compass: 3 deg. Then the recovery of this module
        takes over (the position-consistent heading search, the priors' running mean,
        doubts after refused fixes, the turn model over VO gaps); otherwise the plain rules run,
        bit for bit as before this module's recovery (with :attr:`recover_with_priors` False:
        always, for a flight with priors). A flight without priors always recovers."""
        if not self.has_priors:
            return True
        return self.recover_with_priors and self.jitter > JITTER_DEG

    @property
    def sensor(self) -> bool:
        """Are the priors' changes taken as the turns VO did not measure (the plain rule)?
        Only once their jitter is judged and found low (:attr:`recovering`), or without
        :attr:`recover_with_priors`: before that, priors are weighed with their configured
        noise (:meth:`prior_turn`). On synthetic seed 45 VO failed on 7 of the first 12
        frames (textureless ground) and the plain rule turned the state by 30 deg-noise
        priors' changes of -39, +26 and +49 deg before the jitter could be judged."""
        if not self.has_priors or self.recovering:
            return False
        return not self.recover_with_priors or len(self.jitter_abs) >= JITTER_FRAMES

    def prior_jitter(self, prior_change: float | None, vo_turn: float) -> None:
        """Account one frame pair whose turn VO measured against the priors' change."""
        if prior_change is None or not math.isfinite(prior_change) or not math.isfinite(vo_turn):
            return
        self.jitter_abs.append(abs(wrap180(prior_change - vo_turn)))
        if len(self.jitter_abs) >= JITTER_FRAMES:
            self.jitter = float(sorted(self.jitter_abs)[len(self.jitter_abs) // 2])

    @property
    def search_sigma(self) -> float:
        """The sigma a fix searches the heading with: the state's, at least a third of
        :data:`SEARCH_ABOVE_DEG` (and a little) after :meth:`doubt`."""
        return max(self.sigma, SEARCH_ABOVE_DEG / 3.0 * 1.05) if self.recheck else self.sigma

    @property
    def needs_search(self) -> bool:
        """Should the next fix search the heading? When 3 sigma exceeds
        :data:`SEARCH_ABOVE_DEG`, or when turns that nothing measured exceed what matching
        tolerates (:data:`MATCH_TOLERANCE_DEG`): at a sharp turn VO loses a frame or two
        (synthetic seed 42: 23 deg in one frame), the state coasts with a sigma just short of
        the first threshold and, left alone, stays 22 deg off for 100 frames."""
        return (
            self.recheck
            or 3.0 * self.sigma > SEARCH_ABOVE_DEG
            or math.sqrt(self.unmeasured_var) > MATCH_TOLERANCE_DEG
            or (self.recovering and self.sigma > RECOVER_SEARCH_SIGMA_DEG)
        )

    @property
    def known(self) -> bool:
        return self.sigma < UNKNOWN_SIGMA_DEG

    @classmethod
    def start(
        cls, prior_deg: float | None, prior_sigma_deg: float, *, recover_with_priors: bool = True
    ) -> HeadingState:
        """From a heading prior (None or NaN: unknown)."""
        r = min(prior_sigma_deg, UNKNOWN_SIGMA_DEG) ** 2
        if prior_deg is None or not math.isfinite(prior_deg):
            return cls(
                prior_var=r,
                prior_max_var=r,
                has_priors=False,
                recover_with_priors=recover_with_priors,
            )
        return cls(
            float(prior_deg) % 360.0,
            r,
            prior_var=r,
            prior_max_var=r,
            recover_with_priors=recover_with_priors,
        )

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
            if self.recovering and self._watch_offset(wrap180(prior_deg - self.mean)):
                return False  # widened for the images to decide, not to take this prior
        if self.var <= self.prior_var:
            return False
        return self.update(prior_deg, math.sqrt(self.prior_var))

    def _watch_offset(self, innovation: float) -> bool:
        """Doubt the state when the priors, on average, lie off it by more than their mean
        can be off by chance.

        Each prior is too noisy to be fused (30 deg of white noise against a state held to a
        degree), but their running mean (memory :data:`PRIOR_MEMORY`, about 40 frames) is not:
        it is off by ``sqrt(prior_var * w2)`` (5 deg for 30 deg priors) plus the state's own
        sigma. A mean beyond 3 of those says the state is wrong (seen on synthetic seed 42: a
        strip turn VO could not follow left the heading 26 deg off, with a sigma of 1 deg, for
        the last 100 frames). The state is then *widened* to the offset, not moved to the
        priors: a GPS track's crab angle is a true offset of the priors, so the images decide,
        through the heading search a fix makes once 3 sigma exceeds ``SEARCH_ABOVE_DEG``;
        smaller offsets, which would not make it search, are left to the track, VO and the
        priors' own update.
        """
        a = max(PRIOR_MEMORY, 1.0 / (self.offset_n + 1))
        self.offset = (1 - a) * self.offset + a * innovation
        self.offset_w2 = (1 - a) ** 2 * self.offset_w2 + a * a
        self.offset_n += 1
        if self.offset_n < OFFSET_MIN_FRAMES:
            return False
        chance = self.prior_var * self.offset_w2 + self.var
        search = (SEARCH_ABOVE_DEG / 3.0) ** 2  # a smaller offset would not make a fix search
        if self.offset**2 > 9.0 * chance and self.offset**2 > max(self.var, search):
            self.var = min(self.offset**2, UNKNOWN_SIGMA_DEG**2)
            self.doubted += 1
            self._restart_offset()
            return True
        return False

    def _restart_offset(self) -> None:
        self.offset, self.offset_w2, self.offset_n = 0.0, 0.0, 0

    def turn_model(self, dt: float, floor_dps: float) -> tuple[float, float]:
        """``(turn, variance)`` the motion model expects over ``dt`` seconds that VO did not
        measure: the last measured turn rate, decaying with :data:`TURN_MEMORY_S` (a turn
        lasts seconds), uncertain by ``floor_dps`` (a turn starting unseen) plus
        :data:`TURN_RATE_DOUBT` of that rate (a turn may end or tighten). So a drone flying
        straight through a textureless stretch keeps its heading to a fraction of a degree a
        frame, and one that VO saw turning at 86 deg/s before losing it (synthetic seed 42, a
        23 deg turn in one frame) turns on, uncertain enough for the next fix to search."""
        decay = math.exp(-dt / TURN_MEMORY_S)
        turn = self.rate_dps * TURN_MEMORY_S * (1.0 - decay)
        sigma = (max(floor_dps, 0.0) + TURN_RATE_DOUBT * abs(self.rate_dps)) * dt
        return turn, sigma * sigma

    def prior_turn(
        self,
        turn_deg: float | None,
        model_turn: float,
        model_var: float,
        dt: float,
        floor_var: float = 0.0,
    ) -> tuple[float, float, float]:
        """``(turn, variance, unmeasured)`` of a turn VO did not measure over ``dt`` seconds:
        the change of the priors, weighted against how far a drone may turn unseen
        (:data:`PLAUSIBLE_TURN_DPS`), and the motion model's (:meth:`turn_model`) for the
        rest. Priors precise against that (a 1 deg compass, a GPS track over 5 s) give the
        turn as before, with the variance ``floor_var`` as before; priors with 30 deg of white noise, whose
        change is noise of 42 deg, barely move it (taken at face value they turned the state
        by tens of degrees at every frame VO lost, seen on synthetic seed 43), and the
        model's variance counts as ``unmeasured`` (see :attr:`needs_search`)."""
        has_turn = turn_deg is not None and math.isfinite(turn_deg)
        if self.sensor:  # a heading sensor: its change is the turn, as it always was
            return (wrap180(turn_deg) if has_turn else 0.0), max(floor_var, 0.0), 0.0  # type: ignore[arg-type]
        gain = 0.0
        if turn_deg is not None and math.isfinite(turn_deg):
            q = min(PLAUSIBLE_TURN_DPS * max(dt, 0.0), UNKNOWN_SIGMA_DEG) ** 2
            gain = q / (q + 2.0 * self.prior_var) if q > 0 else 0.0
            turn = model_turn + gain * wrap180(turn_deg - model_turn)
        else:
            turn = model_turn
        unseen = (1.0 - gain) * max(model_var, 0.0)
        return turn, unseen + gain * max(floor_var, 0.0), unseen

    def turned(self, turn_deg: float, dt: float, var_deg2: float) -> None:
        """:meth:`predict` with a turn VO measured over ``dt`` seconds (its rate is kept for
        :meth:`turn_model`)."""
        self.predict(turn_deg, var_deg2)
        if dt > 0 and math.isfinite(turn_deg):
            self.rate_dps = float(turn_deg) / dt

    def coast(
        self, turn_deg: float, var_deg2: float, dt: float = 0.0, unmeasured: float | None = None
    ) -> None:
        """:meth:`predict` with a turn VO did not measure: ``unmeasured`` of its variance (all
        of it when None) counts towards :attr:`needs_search` until a fix measures the heading
        (:meth:`measured`); the turn rate decays as :meth:`turn_model` assumed."""
        self.predict(turn_deg, var_deg2)
        self.unmeasured_var += max(float(var_deg2 if unmeasured is None else unmeasured), 0.0)
        if dt > 0:
            self.rate_dps *= math.exp(-dt / TURN_MEMORY_S)

    def doubt(self) -> None:
        """Make the next fix search at least +-:data:`SEARCH_ABOVE_DEG` (:attr:`search_sigma`),
        leaving the state as it is: :data:`DOUBT_AFTER_MISSES` fixes in a row refused (gated or
        failed) is what a heading off by tens of degrees looks like (a template turned that far
        matches nowhere near the prediction). Seen on synthetic seed 42: VO lost the one frame
        of a 20 deg turn, the state coasted straight with a sigma of 9 deg and stayed 26 deg off
        for the last 100 frames, its fixes gated 120-145 m away. What the search finds must
        still pass the state's own gate (:meth:`update`), so a confident state is not turned by
        one search over a textureless field (widening the state instead made the real Seneca
        flight worse)."""
        self.recheck = True
        self.doubted += 1

    def measured(self) -> None:
        """A fix measured the heading: the turns that nothing measured are accounted for."""
        self.unmeasured_var = 0.0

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
        self.offset -= gain * innovation  # the priors' innovations are against the new mean
        return True

    def reset(self, measured_deg: float, sigma_deg: float) -> None:
        """Re-seed from a relocalisation fix (the old belief is worth nothing)."""
        self.mean, self.var = float(measured_deg) % 360.0, float(sigma_deg) ** 2
        self._restart_offset()
