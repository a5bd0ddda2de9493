"""Parameters of the navigation loop itself (the plugins carry their own)."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

from mlauvv.errors import ConfigError
from mlauvv.framework.navigation.gating import CHI2_2DOF_999


@dataclass
class NavigatorConfig:
    """Parameters of the loop itself (the plugins carry their own)."""

    window_m: float | None = None
    """Side of the square search window (m), overriding the window from the state (None: the
    frame's footprint at the reference GSD, over the headings its uncertainty allows, plus
    ``window_k_sigma`` sigma of the predicted position each side; see ``windows``)."""
    window_k_sigma: float = 3.0
    """Sigmas of the predicted position (and heading) the search window allows each side."""
    window_margin: float = 2.0
    """Margin each side of the footprint, in footprints, added to the k sigma: a window that
    hugs the prediction makes every peak in it, true or false, pass the innovation gate, while
    a false peak in a wider window mostly lands outside the gate. On ``synthetic:0`` (1,443
    frames, the flight this was chosen on) the fused mean error was 5.09 m with 1 footprint,
    4.07 m with 1.5 and 3.71 m with 2 (a 200 m window gave 3.71 m); see the report for a
    held-out seed."""
    min_confidence: float = 0.0
    """Fixes whose confidence is below this are refused (logged invalid, not fused)."""
    fix_min_margin: float = 0.0
    """The same bar for a fix in a window from the state (0: none, the default). On Seneca
    30 of the 47 tracked fixes more than 50 m off had a relative margin below 0.02, and 6 of
    the 47 within 20 m, yet 0.02 left the fused mean as it was (67.3 against 67.9 m) and on a
    NAIP lawnmower render not tuned on (seed 10) it refused two fixes that mattered (fused
    mean 133.5 -> 142.4 m), so it is off by default."""
    reloc_min_margin: float = 0.05
    """A whole-reference fix whose peak stands less than this share above the best peak
    elsewhere (``gating.relative_margin``: 1 - second/first) is refused as ambiguous, not
    kept as a candidate. On Seneca's textureless fields the false whole-reference matches had
    a relative margin of 0.002-0.035 (10th-90th percentile) and the true ones 0.10-0.36; the
    ratio does not depend on the dataset's PSR scale (0 turns it off)."""
    reloc_unique_margin: float = 0.2
    """A whole-reference fix whose relative margin reaches this re-seeds the filter alone,
    without waiting for the next frame (Lowe's ratio test: a match whose second-best is below
    0.8 of the best is unique). On Seneca no false whole-reference match reached 0.07; the
    lone true ones between ambiguous frames reach 0.22-0.56 (inf: always confirm)."""
    init_sigma_m: float = 5.0
    """Standard deviation of the initial position prior around the last known fix (paper: N(0, 5))."""
    heading_prior_sigma_deg: float = 30.0
    """1-sigma error of the frames' heading priors (compass, GPS track): the heading state
    starts from the first prior with it and takes every later prior as a measurement, with a
    noise adapted to how far the priors turn out to be from the state (at most this sigma).
    Generous by default: priors from a GPS track are off by 11 deg (median) on Seneca."""
    recover_heading_with_priors: bool = True
    """Recover the heading from the images (``heading.HeadingState.recovering``) also on a
    flight with heading priors, once their frame-to-frame changes show them to be white noise
    (median disagreement with VO's turns beyond 20 deg; a flight without priors always
    does). A GPS track (Seneca: 11 deg) or a compass stays with the plain rules; False: every
    flight with priors does."""
    vo_heading_sigma_deg: float = 0.2
    """1-sigma error of VO's rotation between two frames (heading state's process noise;
    ORB on the synthetic world measures 0.07 deg)."""
    track_baseline: float = 1.0
    """Least distance between two accepted fixes, in footprints (the smaller side), for the
    heading the track shows between them (see ``track.TrackHeading``)."""
    scale_sigma: float = 0.0
    """Relative uncertainty of the altitude prior (0.1 = 10 %): fixes try scales within it
    and the window grows by it."""
    keep_images: bool = False
    coast_frames: int = 60
    """When VO fails, predict for at most this many frames with the last valid displacement,
    turned with the heading state and scaled by the frame interval (constant velocity in the
    body frame); its covariance grows with every coasted frame."""
    coast_sigma_mps: float = 0.5
    """Velocity uncertainty (m/s per axis) while coasting: the k-th coasted frame adds
    ``k (coast_sigma_mps dt)^2`` to the displacement's variance, so that the summed variance
    grows like a velocity error, linearly in the time since VO was last valid."""
    coast_wind_ratio: float = 0.5
    """Wind speed, as a share of the last valid ground speed, that a coasted displacement
    allows for at 1 sigma: after turning by ``a`` since the last valid VO the ground speed may
    be off by ``2 sin(a/2)`` times that wind (all of it after a U-turn at the default). A
    constant-airspeed turn changes the ground velocity by the wind's rotation, not only by the
    airspeed's."""
    coast_heading_sigma_dps: float = 2.0
    """Heading uncertainty growth (deg/s) while VO cannot measure the rotation (a strip turn),
    on top of half the turn rate VO last measured (``heading.HeadingState.turn_model``)."""
    gate_chi2: float | None = CHI2_2DOF_999
    """Innovation gate on the fixes (see ``gating.innovation_gate``); None turns it off."""
    relocalize_after: int | None = 10
    """The filter is lost when its prediction leaves the reference, when the window its
    uncertainty asks for outgrows the reference, or after this many frames in a row without an
    accepted fix once its 3-sigma radius exceeds the frame's footprint: the frame is then
    matched over the whole reference and a fix confirmed by the next frame re-seeds the filter
    (None: never). A lone false match of a whole-reference search is far likelier than one in
    a window, hence the confirmation."""

    def __post_init__(self) -> None:
        if self.window_m is not None and not (math.isfinite(self.window_m) and self.window_m > 0):
            raise ConfigError(f"navigator: window_m must be positive, got {self.window_m}")
        for key in (
            "init_sigma_m",
            "window_k_sigma",
            "heading_prior_sigma_deg",
            "vo_heading_sigma_deg",
            "track_baseline",
        ):
            v = getattr(self, key)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"navigator: {key} must be positive, got {v}")
        for key in (
            "window_margin",
            "reloc_min_margin",
            "fix_min_margin",
            "scale_sigma",
            "coast_sigma_mps",
            "coast_wind_ratio",
            "coast_heading_sigma_dps",
        ):
            v = getattr(self, key)
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"navigator: {key} must be >= 0, got {v}")
        if math.isnan(self.reloc_unique_margin) or self.reloc_unique_margin <= 0:
            raise ConfigError(
                "navigator: reloc_unique_margin must be > 0 (inf: always confirm), "
                f"got {self.reloc_unique_margin}"
            )
        if int(self.coast_frames) != self.coast_frames or self.coast_frames < 0:
            raise ConfigError("navigator: coast_frames must be an integer >= 0")
        if not math.isfinite(self.min_confidence):
            raise ConfigError(
                f"navigator: min_confidence must be finite, got {self.min_confidence}"
            )
        if self.gate_chi2 is not None and not (
            math.isfinite(self.gate_chi2) and self.gate_chi2 > 0
        ):
            raise ConfigError(
                f"navigator: gate_chi2 must be positive or None, got {self.gate_chi2}"
            )
        if self.relocalize_after is not None and (
            int(self.relocalize_after) != self.relocalize_after or self.relocalize_after < 1
        ):
            raise ConfigError("navigator: relocalize_after must be an integer >= 1 or None")


def navigator_config(
    params: dict[str, Any], *, option: str = "--nav-param", **given: Any
) -> NavigatorConfig:
    """A :class:`NavigatorConfig` from ``given`` (a command's own options) plus ``params``
    (``NAME=VALUE`` pairs already converted by the CLI), each name and value checked against
    the field's type so that a typo or a wrong type is one line, not a silent default."""
    defaults = NavigatorConfig()
    optional = {f.name for f in fields(NavigatorConfig) if "None" in str(f.type)}
    names = [f.name for f in fields(NavigatorConfig)]
    out = dict(given)
    for key, value in params.items():
        if key not in names:
            raise ConfigError(
                f"{option} {key}: no such navigator parameter (known: {', '.join(names)})"
            )
        if key in given:
            raise ConfigError(f"{option} {key}: given by its own option of this command")
        default = getattr(defaults, key)
        if isinstance(value, str) and value.lower() == "none" and key in optional:
            out[key] = None
        elif isinstance(default, bool):
            if not isinstance(value, bool):
                raise ConfigError(f"{option} {key}={value}: expected true or false")
            out[key] = value
        elif isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{option} {key}={value}: expected a number")
        elif isinstance(default, int):
            if value != int(value):
                raise ConfigError(f"{option} {key}={value}: expected an integer")
            out[key] = int(value)
        else:
            out[key] = float(value)
    return NavigatorConfig(**out)
