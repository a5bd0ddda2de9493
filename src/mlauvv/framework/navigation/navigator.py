"""The per-frame adaptive navigation loop.

For every frame: visual odometry from the previous frame (with the heading the navigator
believes) -> position and heading prediction -> features -> selector picks a pipeline ->
absolute fix in a window from the state (or over the whole reference when lost) -> gates ->
filter update, heading update from the fix -> estimate. A plugin that raises, or returns an invalid
measurement, is contained: the frame goes on with what is valid and the fault is recorded.
Frames stream through: the loop holds the previous frame only, so memory stays flat.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import replace
from typing import Any

import numpy as np

from mlauvv.errors import ConfigError, DataError
from mlauvv.framework.core.registry import Registries, registries
from mlauvv.framework.core.steps import Choice, Fault, Step
from mlauvv.framework.core.types import Flight, Frame, Measurement, ReferenceMap
from mlauvv.framework.evaluation.pipeline import Pipeline
from mlauvv.framework.navigation.chains import FixChain
from mlauvv.framework.navigation.choosers import (
    FallbackChooser,
    FixedChooser,
    PipelineChooser,
    SelectorChooser,
)
from mlauvv.framework.navigation.coasting import coast_displacement
from mlauvv.framework.navigation.config import NavigatorConfig
from mlauvv.framework.navigation.fixes import Candidate, confirm, request_fix, with_heading
from mlauvv.framework.navigation.gating import (
    CHI2_2DOF_999,
    GATE_PREFIX,
    RELOCALIZE_PREFIX,
    accept_fix,
    fuse_fix,
    innovation_gate,
    ungate,
)
from mlauvv.framework.navigation.heading import (
    DOUBT_AFTER_MISSES,
    HeadingState,
    wrap180,
)
from mlauvv.framework.navigation.loop_helpers import (
    SteadyPriors,
    check_footprint,
    check_reference_texture,
    correct_heading,
    finite,
    keep_on_reference,
    start_position,
    variance,
    widen_by_heading,
)
from mlauvv.framework.navigation.track import TrackHeading
from mlauvv.framework.navigation.windows import (
    footprint_m,
    footprint_side_m,
    lost_reason,
    position_sigma_m,
    reach_sigma,
    window_side_m,
)

__all__ = [
    "CHI2_2DOF_999",
    "GATE_PREFIX",
    "RELOCALIZE_PREFIX",
    "Choice",
    "FallbackChooser",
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


class Navigator:
    """Runs the adaptive loop over a flight.

    ``fuser`` is a fusers-space object (``initialize(mean, cov, rng=)``, ``predict(displacement)``,
    ``update(fix) -> status``, ``estimate() -> FusionEstimate``); ``vo`` a vo-space estimator.
    The fuser sees exactly ``predict(vo)``, ``update(fix)`` per frame (``update`` only at the
    first), with gated fixes passed as invalid, so that replaying the logged measurements through
    ``fuser.step`` reproduces the estimates. The heading is a separate filter
    (:class:`~mlauvv.framework.navigation.heading.HeadingState`): VO and the fixes are given
    frames whose heading is the navigator's estimate, not the raw prior.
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
        cfg = self.config
        rng = rng if rng is not None else np.random.default_rng(0)
        ref = reference if reference is not None else getattr(flight, "reference", None)
        if ref is None:
            name = getattr(flight, "name", None)
            which = f"flight {name!r}" if name else "the flight"
            raise DataError(
                f"navigator: {which} has no reference map to match frames against "
                "(give its manifest a [reference] image with a world file, or a GeoTIFF)"
            )
        check_reference_texture(ref)
        prev: Frame | None = None
        heading = HeadingState()
        track = TrackHeading(0.0)
        steady = SteadyPriors()
        chain = FixChain()
        on_map = True
        last_vo: tuple[Measurement, float, float] | None = None
        coasted = misses = n = 0
        candidate: Candidate | None = None
        h_before = heading.mean
        for frame in flight:
            faults: list[Fault] = []
            stage: dict[str, float] = {}
            vo_meas: Measurement | None = None
            vo_link: Measurement | None = None
            vo_raw: Measurement | None = None
            if prev is None:
                check_footprint(frame, ref)
                mean0 = start_position(frame, start)
                self.start_ = mean0
                self.fuser.initialize(mean0, np.eye(2) * cfg.init_sigma_m**2, rng=rng)
                on_map = bool(ref.contains(*mean0))  # else it may still be flying towards it
                heading = HeadingState.start(
                    frame.heading,
                    cfg.heading_prior_sigma_deg,
                    recover_with_priors=cfg.recover_heading_with_priors,
                )
                w, h = footprint_m(frame.camera, frame.altitude)
                track = TrackHeading(cfg.track_baseline * min(w, h))
            else:
                dt = frame.timestamp - prev.timestamp
                h_before = heading.mean
                vo_meas = self._vo(prev, frame, heading, faults, stage)
                if vo_meas.valid:
                    last_vo, coasted = (vo_meas, heading.mean, dt), 0
                    track.add_vo(vo_meas.position, variance(vo_meas))
                elif last_vo is not None and coasted < cfg.coast_frames:
                    coasted += 1
                    vo_raw = vo_meas
                    vo_meas = coast_displacement(
                        last_vo,
                        h_before,
                        heading,
                        dt,
                        coasted,
                        vo_raw.reason,
                        sigma_mps=cfg.coast_sigma_mps,
                        wind_ratio=cfg.coast_wind_ratio,
                    )
                if vo_raw is not None or not vo_meas.valid:
                    track.restart()  # the chain of VO between fixes is broken
                vo_link = vo_meas  # what links two fixes is where VO says it moved
                if vo_meas.valid:  # measured too: a wrong heading flies it off the map as well
                    vo_meas = keep_on_reference(
                        vo_meas, self.fuser.estimate().mean, ref, bring_back=on_map
                    )
                self._timed(stage, "predict", self.fuser.predict, vo_meas)
                heading.update_prior(frame.heading)
                steady.check(heading, frame.heading)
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
            sigma = position_sigma_m(predicted.covariance)
            k = cfg.window_k_sigma
            fp = footprint_side_m(
                frame.camera,
                frame.altitude,
                heading.mean,
                heading.sigma,
                k=k,
                scale_sigma=cfg.scale_sigma,
            )
            if cfg.window_m is not None:
                window = float(cfg.window_m)
            else:
                window = window_side_m(fp, sigma, ref, k=k, margin=cfg.window_margin)[0]
            lost = lost_reason(
                prediction,
                sigma,
                ref,
                misses=misses,
                relocalize_after=cfg.relocalize_after,
                window_m=window,
                k=k,
            )
            reach = k * reach_sigma(sigma, frame.altitude)
            fix = self._fix(
                frame, ref, prediction, choice.pipeline, faults, stage, lost, window, heading, reach
            )
            if lost is not None:
                fix, candidate = confirm(
                    fix,
                    candidate,
                    vo_link,
                    h_before,
                    min_margin=cfg.reloc_min_margin,
                    unique_margin=cfg.reloc_unique_margin,
                )
            else:
                candidate = None
            fix = innovation_gate(fix, prediction, predicted.covariance, cfg.gate_chi2)
            for name in choice.fallbacks if lost is None else ():
                if fix.valid:
                    break
                fix = self._fix(
                    frame, ref, prediction, name, faults, stage, lost, window, heading, reach
                )
                fix = innovation_gate(fix, prediction, predicted.covariance, cfg.gate_chi2)
                choice = replace(choice, pipeline=name)  # the log names the fix's pipeline
            if lost is None:
                fix = chain.check(fix, vo_link, prediction, predicted.covariance)
            else:
                chain.reset()
            misses = 0 if fix.valid else misses + 1
            heading.recheck = False  # one search per doubt
            if misses == DOUBT_AFTER_MISSES and lost is None and heading.recovering:
                heading.doubt()  # a wrong heading makes every fix miss: the next one searches
            status = self._timed(stage, "update", fuse_fix, self.fuser, fix, rng, cfg.init_sigma_m)
            measured = vo_raw is None and vo_meas is not None and vo_meas.valid
            correct_heading(heading, track, fix, measured)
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
                image=frame.image if cfg.keep_images else None,
                vo_raw=vo_raw,
                heading_deg=heading.mean,
                heading_sigma_deg=heading.sigma,
                window_m=float("nan") if lost is not None else window,
            )
            if on_step is not None:
                on_step(step)
            yield step
            prev = frame
            n += 1
        if n == 0:
            raise DataError("navigator: the flight has no frames")

    def _vo(self, prev: Frame, frame: Frame, heading: HeadingState, faults, stage) -> Measurement:
        """VO between the frames as the navigator believes them; turns the heading state by the
        rotation it measured (or, when it fails, by the priors' change, with growing variance)."""
        cfg = self.config
        dt = frame.timestamp - prev.timestamp
        step = dt if np.isfinite(dt) and dt > 0 else 1.0
        prior_change = None
        if finite(prev.heading) and finite(frame.heading):
            prior_change = wrap180(frame.heading - prev.heading)
        floor_var = (cfg.coast_heading_sigma_dps * step) ** 2
        turn_prior, turn_var, unseen = heading.prior_turn(
            prior_change, *heading.turn_model(step, cfg.coast_heading_sigma_dps), step, floor_var
        )
        pair = (with_heading(prev, heading.mean), with_heading(frame, heading.mean + turn_prior))
        meas = self._contain(faults, frame, "vo", self._vo_name, stage, self.vo.estimate, *pair)
        if meas is None:
            meas = Measurement.invalid(
                f"vo plugin raised: {faults[-1].error}", source=self._vo_name, kind="displacement"
            )
        if meas.valid:
            w, h = footprint_m(prev.camera, prev.altitude)
            dist = float(np.hypot(*meas.position))
            if dist > min(w, h):  # the frames cannot share any ground: a false match
                meas = meas.with_(
                    valid=False,
                    reason=f"no overlap: a {dist:.0f} m displacement exceeds the "
                    f"{min(w, h):.0f} m footprint",
                )
        if meas.valid:
            turn = meas.extras.get("dheading_deg")
            if finite(turn):
                heading.prior_jitter(prior_change, turn)
                heading.turned(turn, step, cfg.vo_heading_sigma_deg**2)
            elif heading.recovering:
                heading.coast(turn_prior, turn_var, step, unseen)
            else:
                heading.predict(turn_prior, cfg.vo_heading_sigma_deg**2)
            return widen_by_heading(meas, heading.sigma)
        heading.coast(turn_prior, turn_var, step, unseen)
        return meas

    @property
    def _vo_name(self) -> str:
        return getattr(self.vo, "name", "") or type(self.vo).__name__

    def _fix(self, frame, ref, prediction, name, faults, stage, lost, window, heading, reach):
        cfg = self.config

        def locate():
            return request_fix(
                self.pipeline(name),
                frame,
                ref,
                None if lost is not None else prediction,  # lost: search the whole reference
                window_m=window,
                heading_deg=heading.mean,
                heading_sigma_deg=heading.search_sigma,
                scale_sigma=cfg.scale_sigma,
                reach_m=reach,
                search=heading.needs_search,
            )

        fix = self._contain(faults, frame, "fix", name, stage, locate)
        if fix is None:
            return Measurement.invalid(f"pipeline {name} raised: {faults[-1].error}", source=name)
        return accept_fix(
            fix,
            lost,
            min_confidence=cfg.min_confidence,
            min_margin=cfg.fix_min_margin if lost is None else cfg.reloc_min_margin,
        )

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
