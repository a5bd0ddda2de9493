"""What the navigation loop produces per frame: the chooser's decision, contained faults, steps.

Plain data, shared by the navigator that makes them and the run log that writes and reads them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mlauvv.framework.core.types import Measurement


@dataclass(frozen=True)
class Choice:
    """A selector's decision for one frame."""

    pipeline: str
    features: np.ndarray | None = None
    feature_names: tuple[str, ...] = ()
    probabilities: dict[str, float] = field(default_factory=dict)
    runtime_ms: float = 0.0
    fallbacks: tuple[str, ...] = ()
    """Pipelines to run, in order, on this frame while the fix so far is invalid (refused by a
    gate, no match); ``pipeline`` is then the one whose fix the frame used."""


@dataclass(frozen=True)
class Fault:
    """A contained plugin failure."""

    frame: int
    stage: str
    plugin: str
    error: str


@dataclass
class Step:
    """Everything the navigator knows after one frame (what the recorder logs)."""

    frame: int
    name: str
    timestamp: float
    truth: np.ndarray | None
    choice: Choice
    fix: Measurement
    vo: Measurement | None
    prediction: np.ndarray
    estimate: np.ndarray
    covariance: np.ndarray
    ess: float
    fusion_status: str
    stage_ms: dict[str, float]
    faults: list[Fault]
    image: np.ndarray | None = None
    vo_raw: Measurement | None = None
    """The VO plugin's own output when ``vo`` is a coasting substitute for it (else None)."""
    heading_deg: float = float("nan")
    """The navigator's heading estimate after the frame (deg clockwise from north)."""
    heading_sigma_deg: float = float("nan")
    """Its 1-sigma (180: unknown)."""
    window_m: float = float("nan")
    """Side of the search window the fix was asked for (NaN: the whole reference)."""
