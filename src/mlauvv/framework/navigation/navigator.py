"""The per-frame adaptive navigation loop.

For every frame: visual odometry from the previous frame -> filter prediction -> features ->
selector picks a pipeline -> absolute fix in a window around the prediction -> gate by
confidence -> filter update -> estimate. A plugin that raises, or returns an invalid
measurement, is contained: the frame goes on with what is valid and the fault is recorded.
Frames stream through: the loop holds the previous frame only, so memory stays flat.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from mlauvv.errors import ConfigError, DataError
from mlauvv.framework.core.registry import Registries, registries
from mlauvv.framework.core.steps import Choice, Fault, Step
from mlauvv.framework.core.types import Flight, Frame, Measurement, ReferenceMap
from mlauvv.framework.evaluation.pipeline import Pipeline
from mlauvv.framework.navigation.choosers import FixedChooser, PipelineChooser, SelectorChooser
from mlauvv.framework.navigation.gating import (
    CHI2_2DOF_999,
    GATE_PREFIX,
    RELOCALIZE_PREFIX,
    fuse_fix,
    innovation_gate,
    ungate,
)

__all__ = [
    "CHI2_2DOF_999",
    "GATE_PREFIX",
    "RELOCALIZE_PREFIX",
    "Choice",
    "Fault",
    "FixedChooser",
    "Navigator",
    "NavigatorConfig",
    "PipelineChooser",
    "SelectorChooser",
    "Step",
    "fuse_fix",
    "innovation_gate",
    "ungate",
]


@dataclass
class NavigatorConfig:
    """Parameters of the loop itself (the plugins carry their own)."""

    window_m: float | None = None
    """Side of the square search window around the prediction (m); None: the pipeline default."""
    min_confidence: float = 0.0
    """Fixes whose confidence is below this are gated out (logged, not fused)."""
    init_sigma_m: float = 5.0
    """Standard deviation of the initial position prior around the last known fix (paper: N(0, 5))."""
    keep_images: bool = False
    coast_frames: int = 60
    """When VO fails, predict for at most this many frames with the last valid displacement,
    turned with the heading prior and scaled by the frame interval (constant velocity in the
    body frame); its covariance grows with every coasted frame."""
    coast_sigma_mps: float = 0.5
    """Velocity uncertainty (m/s per axis) while coasting: the k-th coasted frame adds
    ``k (coast_sigma_mps dt)^2`` to the displacement's variance, so that the summed variance
    grows like a velocity error, linearly in the time since VO was last valid."""
    gate_chi2: float | None = CHI2_2DOF_999
    """Innovation gate on the fixes (see :func:`innovation_gate`); None turns it off."""
    relocalize_after: int | None = 10
    """The filter is taken as lost after this many frames in a row without an accepted fix
    *and* once its 3-sigma radius exceeds half the search window (the window can no longer be
    trusted to hold the drone): the frame is then matched over the whole reference and a valid
    fix re-seeds the filter (None: never). A lone false match of a whole-reference search is
    far likelier than one in a window, hence both conditions."""

    def __post_init__(self) -> None:
        if self.window_m is not None and not (np.isfinite(self.window_m) and self.window_m > 0):
            raise ConfigError(f"navigator: window_m must be positive, got {self.window_m}")
        if not np.isfinite(self.init_sigma_m) or self.init_sigma_m <= 0:
            raise ConfigError("navigator: init_sigma_m must be positive")
        if int(self.coast_frames) != self.coast_frames or self.coast_frames < 0:
            raise ConfigError("navigator: coast_frames must be an integer >= 0")
        if not np.isfinite(self.coast_sigma_mps) or self.coast_sigma_mps < 0:
            raise ConfigError("navigator: coast_sigma_mps must be >= 0")
        if not np.isfinite(self.min_confidence):
            raise ConfigError(
                f"navigator: min_confidence must be finite, got {self.min_confidence}"
            )
        if self.gate_chi2 is not None and not (np.isfinite(self.gate_chi2) and self.gate_chi2 > 0):
            raise ConfigError(
                f"navigator: gate_chi2 must be positive or None, got {self.gate_chi2}"
            )


class Navigator:
    """Runs the adaptive loop over a flight.

    ``fuser`` is a fusers-space object (``initialize(mean, cov, rng=)``, ``predict(displacement)``,
    ``update(fix) -> status``, ``estimate() -> FusionEstimate``); ``vo`` a vo-space estimator.
    The fuser sees exactly ``predict(vo)``, ``update(fix)`` per frame (``update`` only at the
    first), with gated fixes passed as invalid, so that replaying the logged measurements through
    ``fuser.step`` reproduces the estimates.
    """

    def __init__(
        self,
        *,
        chooser: PipelineChooser,
        vo: Any,
        fuser: Any,
        config: NavigatorConfig | None = None,
        regs: Registries | None = None,
        pipeline_params: dict[str, dict[str, Any]] | None = None,
    ):
        self.chooser = chooser
        self.vo = vo
        self.fuser = fuser
        self.config = config or NavigatorConfig()
        self.regs = regs or registries()
        self.pipeline_params = pipeline_params
        self._pipelines: dict[str, Pipeline] = {}
        for name in chooser.candidates:  # fail before flying, not at frame 500
            Pipeline.from_spec(name, self.regs, pipeline_params)

    def pipeline(self, name: str) -> Pipeline:
        if name not in self._pipelines:
            self._pipelines[name] = Pipeline.from_spec(name, self.regs, self.pipeline_params)
        return self._pipelines[name]

    def run(
        self,
        flight: Flight | Iterable[Frame],
        *,
        reference: ReferenceMap | None = None,
        start: np.ndarray | None = None,
        rng: np.random.Generator | None = None,
        on_step: Callable[[Step], None] | None = None,
    ) -> Iterator[Step]:
        """Yield one :class:`Step` per frame.

        ``start`` (the last known position when GNSS was lost) defaults to the first frame's
        truth; ``rng`` drives the fuser (default: seed 0, so runs are reproducible).
        """
        rng = rng if rng is not None else np.random.default_rng(0)
        ref = reference if reference is not None else getattr(flight, "reference", None)
        if ref is None:
            name = getattr(flight, "name", None)
            which = f"flight {name!r}" if name else "the flight"
            raise DataError(
                f"navigator: {which} has no reference map to match frames against "
                "(give its manifest a [reference] image with a world file, or a GeoTIFF)"
            )
        prev: Frame | None = None
        last_vo: tuple[Measurement, float | None, float] | None = None
        coasted = 0
        misses = 0
        candidate: np.ndarray | None = None
        n = 0
        for frame in flight:
            faults: list[Fault] = []
            stage: dict[str, float] = {}
            vo_meas: Measurement | None = None
            vo_raw: Measurement | None = None
            if prev is None:
                mean0 = self._start(frame, start)
                self.start_ = mean0
                self.fuser.initialize(mean0, np.eye(2) * self.config.init_sigma_m**2, rng=rng)
            else:
                vo_meas = self._contain(
                    faults, frame, "vo", self._vo_name, stage, self.vo.estimate, prev, frame
                )
                if vo_meas is None:
                    vo_meas = Measurement.invalid(
                        f"vo plugin raised: {faults[-1].error}",
                        source=self._vo_name,
                        kind="displacement",
                    )
                if vo_meas.valid:
                    last_vo, coasted = (vo_meas, frame.heading, frame.timestamp - prev.timestamp), 0
                elif last_vo is not None and coasted < self.config.coast_frames:
                    coasted += 1
                    vo_raw = vo_meas
                    vo_meas = self._coast(
                        last_vo, frame, frame.timestamp - prev.timestamp, coasted, vo_raw.reason
                    )
                self._timed(stage, "predict", self.fuser.predict, vo_meas)
            predicted = self.fuser.estimate()
            prediction = np.asarray(predicted.mean, dtype=float)
            choice = self._contain(
                faults, frame, "select", "selector", stage, self.chooser.choose, frame
            )
            if choice is None:
                choice = Choice(self.chooser.candidates[0])
                faults[-1] = Fault(
                    frame.index,
                    "select",
                    "selector",
                    faults[-1].error + f"; fell back to {choice.pipeline}",
                )
            lost = self._lost(misses, predicted.covariance)
            fix = self._fix(frame, ref, prediction, choice.pipeline, faults, stage, lost, misses)
            if lost:
                fix, candidate = self._confirm(fix, candidate, vo_meas)
            else:
                candidate = None
            fix = innovation_gate(fix, prediction, predicted.covariance, self.config.gate_chi2)
            misses = 0 if fix.valid else misses + 1
            status = self._timed(
                stage, "update", fuse_fix, self.fuser, fix, rng, self.config.init_sigma_m
            )
            est = self.fuser.estimate()
            step = Step(
                frame=frame.index,
                name=frame.name,
                timestamp=frame.timestamp,
                truth=None if frame.position is None else np.asarray(frame.position, float),
                choice=choice,
                fix=fix,
                vo=vo_meas,
                prediction=prediction,
                estimate=np.asarray(est.mean, float),
                covariance=np.asarray(est.covariance, float),
                ess=float(est.ess),
                fusion_status=str(status),
                stage_ms=stage,
                faults=faults,
                image=frame.image if self.config.keep_images else None,
                vo_raw=vo_raw,
            )
            if on_step is not None:
                on_step(step)
            yield step
            prev = frame
            n += 1
        if n == 0:
            raise DataError("navigator: the flight has no frames")

    def _coast(
        self,
        last: tuple[Measurement, float | None, float],
        frame: Frame,
        dt: float,
        k: int,
        why: str,
    ) -> Measurement:
        """The last valid displacement, turned by the heading change since it and scaled by
        the frame interval, less certain with every coasted frame ``k`` (see
        :attr:`NavigatorConfig.coast_sigma_mps`)."""
        meas, heading, last_dt = last
        d = meas.position.copy()
        turn = 0.0
        if heading is not None and frame.heading is not None:
            turn = float(np.deg2rad(frame.heading - heading))
            # Headings turn clockwise from north: rotate (east, north) by -turn in math sense.
            c, s = np.cos(turn), np.sin(turn)
            d = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])
        if np.isfinite(dt) and np.isfinite(last_dt) and dt > 0 and last_dt > 0:
            d = d * (dt / last_dt)
        base = meas.covariance if meas.covariance is not None else np.zeros((2, 2))
        step = dt if np.isfinite(dt) and dt > 0 else 1.0
        grow = k * (self.config.coast_sigma_mps * step) ** 2
        return Measurement(
            position=d,
            covariance=base + np.eye(2) * grow,
            confidence=float("nan"),
            valid=True,
            reason=f"coasting {k}: last valid displacement turned {np.rad2deg(turn):+.1f} deg "
            f"({why})",
            source=f"{meas.source}:coast",
            runtime_ms=0.0,
            kind="displacement",
        )

    @property
    def _vo_name(self) -> str:
        return getattr(self.vo, "name", "") or type(self.vo).__name__

    def _start(self, frame: Frame, start: np.ndarray | None) -> np.ndarray:
        if start is not None:
            s = np.asarray(start, float).reshape(2)
        elif frame.position is not None:
            s = np.asarray(frame.position, float)
        else:
            raise DataError(
                f"navigator: frame {frame.index} ({frame.name}) has no position to start from; pass start="
            )
        if not np.isfinite(s).all():
            raise DataError(f"navigator: start position {s.tolist()} is not finite")
        return s

    @staticmethod
    def _confirm(
        fix: Measurement, candidate: np.ndarray | None, vo: Measurement | None
    ) -> tuple[Measurement, np.ndarray | None]:
        """A whole-reference fix re-seeds the filter only when the previous frame's one, moved
        by this frame's VO displacement, agrees with it: a lone false match must not win."""
        if fix.status != "relocalised":
            return fix, candidate
        if candidate is not None:
            moved = vo.position if vo is not None and vo.valid else np.zeros(2)
            spread = 0.0
            if vo is not None and vo.valid and vo.covariance is not None:
                spread = float(np.sqrt(max(np.trace(vo.covariance), 0.0)))
            if np.linalg.norm(fix.position - (candidate + moved)) <= max(10.0, 3 * spread):
                return fix, None
        unconfirmed = fix.with_(
            valid=False,
            reason="unconfirmed whole-reference fix: waiting for the next frame to agree",
        )
        return unconfirmed, fix.position.copy()

    def _lost(self, misses: int, covariance: np.ndarray) -> bool:
        if self.config.relocalize_after is None or misses < self.config.relocalize_after:
            return False
        from mlauvv.framework.evaluation.localize import DEFAULT_WINDOW_M

        window = self.config.window_m or DEFAULT_WINDOW_M
        sigma = float(np.sqrt(max(np.linalg.eigvalsh(covariance).max(), 0.0)))
        return 3.0 * sigma > window / 2

    def _fix(self, frame, ref, prediction, name, faults, stage, lost, misses) -> Measurement:
        def locate():
            if lost:  # the filter is lost: search the whole reference
                return self.pipeline(name).locate(frame, ref, prior=None)
            return self.pipeline(name).locate(
                frame, ref, prior=prediction, window_m=self.config.window_m
            )

        fix = self._contain(faults, frame, "fix", name, stage, locate)
        if fix is None:
            return Measurement.invalid(f"pipeline {name} raised: {faults[-1].error}", source=name)
        if (
            fix.valid
            and np.isfinite(fix.confidence)
            and fix.confidence < self.config.min_confidence
        ):
            return fix.with_(
                valid=False,
                reason=f"gated: confidence {fix.confidence:.3g} < {self.config.min_confidence:.3g}",
            )
        if lost and fix.valid:
            return fix.with_(
                status="relocalised",
                reason=f"{RELOCALIZE_PREFIX}: whole-reference search after {misses} frames "
                "without an accepted fix"
            )
        return fix

    @staticmethod
    def _timed(stage: dict[str, float], key: str, fn, *args):
        t0 = time.perf_counter()
        try:
            return fn(*args)
        finally:
            stage[key] = stage.get(key, 0.0) + (time.perf_counter() - t0) * 1e3

    def _contain(self, faults, frame, key, plugin, stage, fn, *args):
        try:
            return self._timed(stage, key, fn, *args)
        except ConfigError:
            # A bad parameter fails on every frame: it is the user's to fix, not a frame's fault.
            raise
        except Exception as exc:  # a faulty plugin must not end the flight; it is logged instead
            faults.append(Fault(frame.index, key, str(plugin), f"{type(exc).__name__}: {exc}"))
            return None
