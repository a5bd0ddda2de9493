"""The role of each registry space as a :class:`typing.Protocol`, with the role's result types.

A plugin plays a role by having the methods below; it need not inherit from anything
(``isinstance(obj, Matcher)`` checks the method names at run time, as the registry does).
The result types live here, in core, so that the navigation, selection and evaluation code
that consumes them does not import the built-in implementations in ``plugins/``.

==========  ==========================  ==========================================
space       protocol                    role methods
==========  ==========================  ==========================================
filters     :class:`ImageFilter`        ``apply(gray) -> gray``
edges       :class:`EdgeExtractor`      ``extract(gray) -> edge map``
matchers    :class:`Matcher`            ``match(template, search, *, mask) -> MatchResult``
vo          :class:`VisualOdometry`     ``estimate(prev, cur) -> Measurement``
features    :class:`FeatureExtractor`   ``extract(gray) -> (n,) float64``, ``feature_names``
selectors   :class:`Selector`           ``fit(X, y)``, ``predict(X)``
fusers      :class:`Fuser`              ``initialize``, ``predict``, ``update``, ``estimate``, ``step``
landing     :class:`StereoDistance`,    ``estimate(left, right, *, rig, ...)``,
            :class:`SafeAreaFinder`,    ``detect(left, right, *, rig, ...)``,
            :class:`BoxTracker`         ``start(image, box)``, ``track(image, box=None)``
flights     :class:`FlightReader`,      ``accepts(spec)``, ``source(spec) -> FlightSource``,
            :class:`PoseReader`,        ``accepts(path)``, ``read_poses(path)``,
            :class:`SequenceReader`     ``accepts(spec)``, ``sequence(spec)``
==========  ==========================  ==========================================
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from mlauvv.errors import InputError
from mlauvv.framework.core.base import Algorithm
from mlauvv.framework.core.types import Frame, Measurement

if TYPE_CHECKING:
    from pathlib import Path

    from mlauvv.framework.core.stereo_geometry import StereoRig


# -- result types ------------------------------------------------------------------------


@dataclass(frozen=True)
class MatchResult:
    """Outcome of one template match (see the module docstring for the conventions).

    ``position`` is ``(x, y)`` float, NaN when ``valid`` is False; ``score`` is the peak value of
    the surface (NCC in [-1, 1]; phase correlation peak height); ``confidence`` the PSR.
    """

    position: tuple[float, float]
    score: float
    confidence: float
    runtime_ms: float
    valid: bool = True
    reason: str = ""
    extras: dict[str, Any] = field(default_factory=dict)
    covariance: np.ndarray | None = None
    """2x2 covariance of ``position`` in search pixels squared, for matchers that model it
    (the robust ones); None leaves it to :mod:`mlauvv.framework.evaluation.localize`."""

    @classmethod
    def invalid(cls, reason: str, *, runtime_ms: float = float("nan")) -> MatchResult:
        nan = float("nan")
        return cls((nan, nan), nan, nan, runtime_ms, valid=False, reason=reason)


CHI2_2DOF_95 = 5.991464547107979  # chi-square quantile (2 dof, p = 0.95) for credible ellipses


@dataclass(frozen=True)
class FusionEstimate:
    """A fuser's belief after a step.

    ``mean``: ``(2,)`` float64 map metres; ``covariance``: ``(2, 2)`` m^2; ``ess``: effective
    sample size (``n_particles`` for non-particle fusers); ``status``: what the last step did
    (``"updated"``, ``"no-fix: <reason>"``, ``"fix-outside-support"``, ``"reinitialised"``,
    ``"initialised"``); ``resampled``: whether the last update resampled.
    """

    mean: np.ndarray
    covariance: np.ndarray
    ess: float
    n_particles: int
    status: str = ""
    resampled: bool = False
    extras: dict[str, Any] = field(default_factory=dict)

    def ellipse(self, probability: float = 0.95) -> tuple[float, float, float]:
        """Credible ellipse of a Gaussian with this mean and covariance.

        Returns ``(semi_major_m, semi_minor_m, angle_deg)``, the angle of the major axis
        counter-clockwise from east. Only 0.95 is tabulated exactly; other probabilities use
        the 2-dof chi-square quantile ``-2 log(1 - p)``.
        """
        if not 0 < probability < 1:
            raise InputError(f"ellipse: probability must be in (0, 1), got {probability}")
        k2 = -2.0 * math.log(1.0 - probability)
        vals, vecs = np.linalg.eigh(0.5 * (self.covariance + self.covariance.T))
        vals = np.clip(vals, 0.0, None)
        major = vecs[:, 1]
        return (
            float(math.sqrt(k2 * vals[1])),
            float(math.sqrt(k2 * vals[0])),
            float(math.degrees(math.atan2(major[1], major[0]))),
        )

    def as_measurement(self, source: str) -> Measurement:
        """The estimate as an absolute :class:`Measurement` (for logging and metrics)."""
        return Measurement(
            position=self.mean.copy(),
            covariance=self.covariance.copy(),
            confidence=float(self.ess / max(self.n_particles, 1)),
            source=source,
            kind="absolute",
        )


class FuserBase(Algorithm):
    """Shared plumbing: input checks and the canonical ``step`` used by navigator and replay."""

    def _require_init(self) -> None:
        if not getattr(self, "initialised_", False):
            raise InputError(f"fuser {self.name!r}: call initialize(position, covariance, rng=)")

    @staticmethod
    def _check_kind(m: Measurement, kind: str, who: str) -> None:
        if not isinstance(m, Measurement):
            raise InputError(f"{who}: expected a Measurement, got {type(m).__name__}")
        if m.kind != kind:
            raise InputError(f"{who}: expected a {kind!r} measurement, got {m.kind!r}")

    def step(self, displacement: Measurement | None, fix: Measurement | None) -> FusionEstimate:
        """One frame: ``predict(displacement)`` if given, ``update(fix)`` if given, then
        ``estimate()``. This order is the contract replay relies on."""
        if displacement is not None:
            self.predict(displacement)
        status = "no-fix: none given"
        if fix is not None:
            status = self.update(fix)
        est = self.estimate()
        return FusionEstimate(
            mean=est.mean,
            covariance=est.covariance,
            ess=est.ess,
            n_particles=est.n_particles,
            status=status,
            resampled=bool(getattr(self, "last_resampled_", False)),
            extras=est.extras,
        )

    # Subclasses implement these.
    def initialize(self, position, covariance=None, *, rng: np.random.Generator) -> None:
        raise NotImplementedError

    def predict(self, displacement: Measurement) -> None:
        raise NotImplementedError

    def update(self, fix: Measurement) -> str:
        raise NotImplementedError

    def estimate(self) -> FusionEstimate:
        raise NotImplementedError

    def summary(self, *, max_particles: int = 0) -> dict[str, Any]:
        """JSON-ready summary of the belief (for the MCAP ``/fusion/state`` topic)."""
        est = self.estimate()
        return {
            "mean": est.mean.tolist(),
            "covariance": est.covariance.tolist(),
            "ess": est.ess,
            "n_particles": est.n_particles,
            "ellipse95": list(est.ellipse(0.95)),
        }


# -- one protocol per space --------------------------------------------------------------


@runtime_checkable
class ImageFilter(Protocol):
    """``filters``: ``(H, W)`` uint8 gray -> ``(H, W)`` uint8 gray."""

    def apply(self, image: np.ndarray) -> np.ndarray: ...


@runtime_checkable
class EdgeExtractor(Protocol):
    """``edges``: ``(H, W)`` uint8 gray -> ``(H, W)`` uint8 edge map in {0, 1} (a class with
    ``output_kind = "gray"`` returns the gray image instead, e.g. ``none``)."""

    def extract(self, image: np.ndarray) -> np.ndarray: ...


@runtime_checkable
class Matcher(Protocol):
    """``matchers``: where a template lies in a search image (see ``plugins/matchers.py``;
    gray-input ones declare ``input_kind = "gray"``, see ``plugins/robust_matchers.py``)."""

    def match(
        self, template: np.ndarray, search: np.ndarray, *, mask: np.ndarray | None = None
    ) -> MatchResult: ...


@runtime_checkable
class VisualOdometry(Protocol):
    """``vo``: a ``Measurement(kind="displacement")`` in map metres from ``prev`` to ``cur``."""

    def estimate(self, prev: Frame, cur: Frame) -> Measurement: ...


@runtime_checkable
class FeatureExtractor(Protocol):
    """``features``: gray frame -> ``(len(feature_names),)`` float64."""

    feature_names: Sequence[str]

    def extract(self, image: np.ndarray) -> np.ndarray: ...


@runtime_checkable
class Selector(Protocol):
    """``selectors``: a scikit-learn classifier from features ``(n, d)`` to pipeline names."""

    def fit(self, X: Any, y: Any) -> Any: ...

    def predict(self, X: Any) -> np.ndarray: ...


@runtime_checkable
class Fuser(Protocol):
    """``fusers``: one object per flight; :class:`FuserBase` gives ``step`` and ``summary``."""

    def initialize(
        self, position: Any, covariance: Any = None, *, rng: np.random.Generator
    ) -> None: ...

    def predict(self, displacement: Measurement) -> None: ...

    def update(self, fix: Measurement) -> str: ...

    def estimate(self) -> FusionEstimate: ...

    def step(self, displacement: Measurement | None, fix: Measurement | None) -> FusionEstimate: ...


@runtime_checkable
class StereoDistance(Protocol):
    """``landing`` (distance): distance to a box of a rectified stereo pair."""

    def estimate(
        self, left: np.ndarray, right: np.ndarray, *, rig: StereoRig, **kwargs: Any
    ) -> Any: ...


@runtime_checkable
class SafeAreaFinder(Protocol):
    """``landing`` (safe areas): ranked flat, level boxes of a stereo pair, best first."""

    def detect(
        self, left: np.ndarray, right: np.ndarray, *, rig: StereoRig, **kwargs: Any
    ) -> list[Any]: ...


@runtime_checkable
class BoxTracker(Protocol):
    """``landing`` (tracking): learn a box in one image, follow it through the next ones."""

    def start(self, image: np.ndarray, box: tuple[int, int, int, int]) -> Any: ...

    def track(self, image: np.ndarray, box: tuple[int, int, int, int] | None = None) -> Any: ...


@runtime_checkable
class FlightReader(Protocol):
    """``flights`` (sources): a flight spec (``synthetic:...``, a folder, a bag...) -> a
    picklable :class:`~mlauvv.datasets.flightsource.FlightSource` whose ``open()`` gives the
    Flight. ``accepts(spec)`` says cheaply whether the spec is this reader's; the first reader
    that accepts wins, plugins before built-ins (see ``datasets/readers.py``)."""

    def accepts(self, spec: str | Path) -> bool: ...

    def source(self, spec: str | Path) -> Any: ...


@runtime_checkable
class PoseReader(Protocol):
    """``flights`` (pose logs): a log file -> per-frame ``SourcePose`` rows and a description;
    ``suffixes`` are the file suffixes to look for in a folder being imported."""

    suffixes: Sequence[str]

    def accepts(self, spec: str | Path) -> bool: ...

    def read_poses(self, path: str | Path) -> tuple[list[Any], str]: ...


@runtime_checkable
class SequenceReader(Protocol):
    """``flights`` (landing): a spec -> a landing sequence of stereo frames (``mlauvv land``)."""

    def accepts(self, spec: str | Path) -> bool: ...

    def sequence(self, spec: str | Path) -> Any: ...


ROLES: dict[str, tuple[type, ...]] = {
    "filters": (ImageFilter,),
    "edges": (EdgeExtractor,),
    "matchers": (Matcher,),
    "vo": (VisualOdometry,),
    "features": (FeatureExtractor,),
    "selectors": (Selector,),
    "fusers": (Fuser,),
    "landing": (StereoDistance, SafeAreaFinder, BoxTracker),
    "flights": (FlightReader, PoseReader, SequenceReader),
}
"""The protocols of each space (a landing or flights plugin plays one of three)."""
