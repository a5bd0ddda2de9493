"""Fly a flight: the navigator plus bookkeeping for the papers' Table 3 and the trajectory plot.

Only ``(N, 2)`` float arrays and per-frame scalars are kept (about 100 bytes a frame), so a
10,000-frame flight stays in a few MB while its images stream through the navigator.
"""

from __future__ import annotations

import re
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mlauvv.errors import ConfigError, DataError
from mlauvv.framework.core.metrics import ErrorStats
from mlauvv.framework.core.registry import registries
from mlauvv.framework.core.safeio import interrupt_signal
from mlauvv.framework.core.types import Flight, Measurement
from mlauvv.framework.navigation.navigator import (
    CHI2_2DOF_999,
    Fault,
    Navigator,
    NavigatorConfig,
    Step,
    fuse_fix,
    innovation_gate,
    ungate,
)

_NUMBER = re.compile(r"[-+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


def reason_kind(reason: str) -> str:
    """The kind of a fix's reason, for counting: its text before the first ':' with numbers
    as '#', so that 'footprint 912 x 730 m ...' and 'footprint 915 x 731 m ...' are one kind."""
    return _NUMBER.sub("#", reason.split(":")[0]).strip()


@dataclass
class FlightLog:
    """What a run keeps per frame (positions in map metres; NaN where there is none)."""

    truth: list[np.ndarray] = field(default_factory=list)
    estimate: list[np.ndarray] = field(default_factory=list)
    fix: list[np.ndarray] = field(default_factory=list)
    vo: list[np.ndarray] = field(default_factory=list)
    sigma: list[float] = field(default_factory=list)
    pipelines: list[str] = field(default_factory=list)
    stage_ms: Counter = field(default_factory=Counter)
    faults: list[Fault] = field(default_factory=list)
    invalid_reasons: Counter = field(default_factory=Counter)
    vo_measurements: list[Measurement | None] = field(default_factory=list)
    fixes: list[Measurement] = field(default_factory=list)
    wall_s: float = 0.0
    start: np.ndarray | None = None

    def add(self, step: Step) -> None:
        nan2 = np.full(2, np.nan)
        self.truth.append(step.truth if step.truth is not None else nan2)
        self.estimate.append(step.estimate)
        # CV alone is the pipeline's own output, before the filter's innovation gate.
        raw = ungate(step.fix)
        self.fix.append(raw.position if raw.valid else nan2)
        if not step.fix.valid:
            self.invalid_reasons[reason_kind(step.fix.reason)] += 1
        prev = self.vo[-1] if self.vo else None
        d = step.vo.position if (step.vo is not None and step.vo.valid) else np.zeros(2)
        # VO alone: dead reckoning from the start; a frame VO could not match adds nothing.
        origin = self.start if self.start is not None else step.estimate
        self.vo.append(prev + d if self.vo else np.asarray(origin, float).copy())
        self.sigma.append(float(np.sqrt(max(np.trace(step.covariance), 0.0) / 2)))
        self.pipelines.append(step.choice.pipeline)
        self.stage_ms.update(step.stage_ms)
        self.faults.extend(step.faults)
        # Measurements are small; keep them for the in-memory q = 1 re-fusion.
        self.vo_measurements.append(_strip(step.vo))
        self.fixes.append(_strip(step.fix))

    def arrays(self) -> dict[str, np.ndarray]:
        return {
            k: np.asarray(getattr(self, k), dtype=float)
            for k in ("truth", "estimate", "fix", "vo", "sigma")
        }


def _strip(m: Measurement | None) -> Measurement | None:
    if m is None or not m.extras:
        return m
    return m.with_(extras={})


def refuse(
    log: FlightLog,
    *,
    fuser: str,
    params: dict[str, Any],
    seed: int,
    init_sigma_m: float,
    gate_chi2: float | None = CHI2_2DOF_999,
) -> np.ndarray:
    """Re-run fusion over the logged measurements with other fuser parameters (open loop).

    The windows of the fixes were set by the filter that flew; this only changes how the same
    measurements are fused, as ``mlauvv replay`` does from a file. Fixes are re-gated against
    the new filter's own prediction (see :func:`~mlauvv.framework.navigation.navigator.innovation_gate`).
    """
    if log.start is None or not log.fixes:
        raise DataError("re-fusion: the run has no frames")
    return refuse_measurements(
        log.start,
        log.vo_measurements,
        log.fixes,
        fuser=fuser,
        params=params,
        seed=seed,
        init_sigma_m=init_sigma_m,
        gate_chi2=gate_chi2,
    )


def refuse_measurements(
    start: np.ndarray,
    vo: Sequence[Measurement | None],
    fixes: Sequence[Measurement],
    *,
    fuser: str,
    params: dict[str, Any],
    seed: int,
    init_sigma_m: float,
    gate_chi2: float | None = CHI2_2DOF_999,
) -> np.ndarray:
    """``(N, 2)`` estimates of fuser ``fuser(**params)`` fed the navigator's way.

    Same order of calls as :class:`~mlauvv.framework.navigation.navigator.Navigator` (initialize; per
    frame predict, estimate, gate, update, estimate), so the same parameters and seed give the
    flown estimates bit for bit.
    """
    if len(vo) != len(fixes):
        raise DataError(f"re-fusion: {len(vo)} VO measurements for {len(fixes)} fixes")
    f = registries().fusers.create(fuser, **params)
    rng = np.random.default_rng(seed)
    f.initialize(np.asarray(start, float), np.eye(2) * init_sigma_m**2, rng=rng)
    out = np.empty((len(fixes), 2))
    for i, (d, fix) in enumerate(zip(vo, fixes, strict=True)):
        if d is not None:
            f.predict(d)
        pred = f.estimate()
        gated = innovation_gate(ungate(fix), pred.mean, pred.covariance, gate_chi2)
        fuse_fix(f, gated, rng, init_sigma_m)
        out[i] = f.estimate().mean
    return out


@dataclass
class TableRow:
    method: str
    stats: ErrorStats


def navigation_table(log: FlightLog, extra: dict[str, np.ndarray]) -> list[TableRow]:
    """Rows of Table 3: VO alone, CV alone, then each fused trajectory in ``extra``."""
    a = log.arrays()
    rows = [
        TableRow("VO alone", ErrorStats.of(a["vo"], a["truth"])),
        TableRow("CV alone", ErrorStats.of(a["fix"], a["truth"])),
    ]
    rows += [TableRow(name, ErrorStats.of(est, a["truth"])) for name, est in extra.items()]
    return rows


def check_plot_path(path: str | Path, option: str = "--plot") -> Path:
    """``path`` with an image suffix matplotlib can write (checked before any work is done)."""
    from matplotlib.backend_bases import FigureCanvasBase

    p = Path(path)
    kinds = FigureCanvasBase.get_supported_filetypes()
    if p.suffix.lower().lstrip(".") not in kinds:
        raise ConfigError(
            f"{option} {p}: cannot write a plot as {p.suffix or '(no suffix)'}; "
            f"use one of {', '.join('.' + k for k in sorted(kinds))}"
        )
    return p


def plot_trajectory(log: FlightLog, path: str | Path, *, title: str = "", extra=None) -> Path:
    """PNG of truth, VO alone, CV fixes and the fused estimate with its 2-sigma band."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    a = log.arrays()
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(13, 6), gridspec_kw={"width_ratios": [1.3, 1]})
    ax.plot(*a["truth"].T, "k-", lw=2, label="truth (GPS)")
    ax.plot(*a["vo"].T, "-", color="tab:orange", lw=1, label="VO alone")
    ax.plot(*a["fix"].T, ".", color="tab:green", ms=3, label="CV fixes")
    ax.plot(*a["estimate"].T, "-", color="tab:blue", lw=1.5, label="fused estimate")
    for name, est in (extra or {}).items():
        ax.plot(*np.asarray(est).T, "--", lw=1, label=name)
    # 2-sigma circles at a few frames show the filter's own uncertainty.
    for i in np.linspace(0, len(a["estimate"]) - 1, min(25, len(a["estimate"]))).astype(int):
        circ = plt.Circle(a["estimate"][i], 2 * a["sigma"][i], color="tab:blue", alpha=0.12)
        ax.add_patch(circ)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("easting (m)")
    ax.set_ylabel("northing (m)")
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title or "trajectory")
    t = np.arange(len(a["truth"]))
    for key, lab, col in (
        ("vo", "VO alone", "tab:orange"),
        ("fix", "CV", "tab:green"),
        ("estimate", "fused", "tab:blue"),
    ):
        err = np.linalg.norm(a[key] - a["truth"], axis=1)
        ax2.plot(t, err, ".-" if key == "fix" else "-", color=col, ms=2, lw=1, label=lab)
    ax2.plot(t, 2 * a["sigma"], ":", color="tab:blue", lw=1, label="fused 2-sigma")
    ax2.set_xlabel("frame")
    ax2.set_ylabel("position error (m)")
    ax2.set_yscale("symlog", linthresh=1.0)
    ax2.legend(fontsize=8)
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    p = Path(path)
    from mlauvv.framework.core.safeio import atomic_path

    try:
        # Through a temporary file: a failed or interrupted save leaves what was at ``p``.
        with atomic_path(p) as tmp:
            fig.savefig(tmp, dpi=110, format=p.suffix.lstrip(".").lower() or "png")
    finally:
        plt.close(fig)
    return p


@dataclass
class FlyConfig:
    """What ``mlauvv fly`` runs: the plugins, the filter's parameters and the seed."""

    vo: str = "orb"
    vo_params: dict[str, Any] = field(default_factory=dict)
    fuser: str = "nextpf"
    q: float = 2.57
    particles: int = 1000
    seed: int = 0
    navigator: NavigatorConfig = field(default_factory=NavigatorConfig)
    compare_q: float | None = 1.0
    """Also re-fuse the same measurements at this q (the papers' q = 1 row); None skips it."""

    def fuser_params(self, q: float | None = None) -> dict[str, Any]:
        """``q`` and ``n_particles`` for the fuser, keeping those its ``__init__`` takes."""
        import inspect

        factory = registries().fusers[self.fuser].factory
        target = factory.__init__ if inspect.isclass(factory) else factory
        accepted = inspect.signature(target).parameters
        params = {"q": self.q if q is None else q, "n_particles": self.particles}
        return {k: v for k, v in params.items() if k in accepted}


@dataclass
class FlyResult:
    """A flown flight: its log, Table 3 rows and timing."""

    log: FlightLog
    rows: list[TableRow]
    trajectories: dict[str, np.ndarray]
    frames_per_s: float
    frame_rate_hz: float | None
    stage_ms_per_frame: dict[str, float]
    interrupted: int | None = None
    """The signal that stopped the run after a complete frame (None: it ran to the end)."""
    record_path: Path | None = None
    """Where the run log was kept (the target, or beside it when interrupted over a file)."""

    @property
    def realtime_factor(self) -> float | None:
        """How many times faster than the camera (None when the flight has no frame rate)."""
        if not self.frame_rate_hz:
            return None
        return self.frames_per_s / self.frame_rate_hz


def frame_rate(flight: Flight) -> float | None:
    """The camera rate from the frames' timestamps (median interval), if they have any."""
    n = len(flight)
    if n < 2:
        return None
    t = np.array([flight.records[i].timestamp for i in range(min(n, 200))], dtype=float)
    dt = np.diff(t)
    dt = dt[np.isfinite(dt) & (dt > 0)]
    return float(1.0 / np.median(dt)) if dt.size else None


def make_navigator(chooser: Any, config: FlyConfig) -> Navigator:
    """The navigator of ``config`` (plugins from the registries) around ``chooser``."""
    regs = registries()
    return Navigator(
        chooser=chooser,
        vo=regs.vo.create(config.vo, **config.vo_params),
        fuser=regs.fusers.create(config.fuser, **config.fuser_params()),
        config=config.navigator,
        regs=regs,
    )


def run_fly(
    flight: Flight,
    chooser: Any,
    config: FlyConfig,
    *,
    record: str | Path | None = None,
    metadata: dict[str, Any] | None = None,
    progress: Callable[[int], None] | None = None,
) -> FlyResult:
    """Fly ``flight`` with ``chooser`` picking a pipeline per frame; fuse with ``config``.

    ``record``: write the run to this MCAP file (``metadata`` added to the run's own);
    ``progress(i)`` is called after every frame.
    """
    if flight.reference is None:
        raise DataError(
            f"flight {flight.name!r} has no reference map to match frames against (give its "
            "manifest a [reference] image with a world file, or a GeoTIFF)"
        )
    nav = make_navigator(chooser, config)
    if record is None:
        return _fly(nav, flight, config, None, progress)
    from mlauvv.framework.runlog.writer import RunWriter, run_metadata

    md = run_metadata(nav, flight, seed=config.seed, **(metadata or {}))
    with RunWriter(record, metadata=md) as writer:
        result = _fly(nav, flight, config, writer, progress)
    result.record_path = writer.kept
    return result


def _fly(nav: Navigator, flight: Flight, config: FlyConfig, writer, progress) -> FlyResult:
    current: list[Any] = [None]

    def frames():
        for f in flight:
            current[0] = f
            yield f

    def hook(step: Step) -> None:
        if writer is not None:
            i = writer.n_frames
            start = nav.start_ if i == 0 else None
            writer.write_step(i, current[0], step, fuser=nav.fuser, start=start)
        if progress is not None:
            progress(step.frame)

    log = FlightLog()
    t0 = time.perf_counter()
    for step in nav.run(
        frames(), reference=flight.reference, rng=np.random.default_rng(config.seed)
    ):
        if log.start is None:
            log.start = np.asarray(nav.start_, float)
        log.add(step)
        hook(step)
        if interrupt_signal() is not None:
            break  # SIGINT/SIGTERM: this frame is complete and logged; stop here
    log.wall_s = time.perf_counter() - t0
    n = len(log.truth)
    if n == 0:
        raise DataError(f"flight {flight.name!r} has no frames")
    label = f"{config.fuser} q={config.q:g}" if config.fuser == "nextpf" else config.fuser
    trajectories = {label: np.asarray(log.estimate, float)}
    if config.compare_q is not None and config.fuser == "nextpf" and config.compare_q != config.q:
        trajectories = {
            f"nextpf q={config.compare_q:g} (re-fused)": refuse(
                log,
                fuser="nextpf",
                params=config.fuser_params(config.compare_q),
                seed=config.seed,
                init_sigma_m=config.navigator.init_sigma_m,
                gate_chi2=config.navigator.gate_chi2,
            ),
            **trajectories,
        }
    return FlyResult(
        log=log,
        rows=navigation_table(log, trajectories),
        trajectories=trajectories,
        frames_per_s=n / log.wall_s if log.wall_s > 0 else float("inf"),
        frame_rate_hz=frame_rate(flight),
        stage_ms_per_frame={k: v / n for k, v in sorted(log.stage_ms.items())},
        interrupted=interrupt_signal(),
    )
