"""``mlauvv fly``: navigate a flight, print the papers' Table 3, plot, and log the run to MCAP."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import typer
from rich.table import Table

from mlauvv.cli import app, console
from mlauvv.cli.options import parse_params
from mlauvv.cli.progress import progress_bar
from mlauvv.datasets.flightsource import parse_flight_source
from mlauvv.errors import ConfigError, DataError
from mlauvv.framework.core import safeio
from mlauvv.framework.core.registry import registries
from mlauvv.framework.core.types import Flight
from mlauvv.framework.core.validate import check_particles
from mlauvv.framework.evaluation.localize import ROBUST_DEFAULT_PIPELINE
from mlauvv.framework.navigation.config import navigator_config
from mlauvv.framework.navigation.fly import (
    FlyConfig,
    FlyResult,
    check_plot_path,
    plot_trajectory,
    run_fly,
)
from mlauvv.framework.navigation.navigator import (
    CHI2_2DOF_999,
    FallbackChooser,
    FixedChooser,
    SelectorChooser,
)

# The appearance-robust pipeline: frames and references from other dates are the normal case.
DEFAULT_PIPELINE = ROBUST_DEFAULT_PIPELINE


def make_chooser(selector: str | None, table: Path | None = None) -> Any:
    """``selector`` is a model file, ``single-best`` (needs ``table``), or a pipeline spec."""
    regs = registries()
    if selector is None:
        selector = DEFAULT_PIPELINE
    if selector == "single-best":
        if table is None:
            raise ConfigError(
                "--selector single-best needs --table TABLE (a performance table of a training "
                "flight, from 'mlauvv evaluate'): the single best is chosen on training data"
            )
        from mlauvv.framework.evaluation.performance import PerformanceTable
        from mlauvv.selectors.evaluation import single_best
        from mlauvv.selectors.targets import SelectionData

        data = SelectionData.from_table(PerformanceTable.load_csv(table))
        return FixedChooser(single_best(data))
    if "," in selector and not Path(selector).exists():
        specs = [p.strip() for p in selector.split(",")]
        if not all("+" in p for p in specs) or len(set(specs)) < len(specs):
            raise ConfigError(
                f"--selector {selector!r}: a fallback schedule is distinct pipeline specs "
                f"separated by commas, such as '{DEFAULT_PIPELINE},none+sobel+ncc'"
            )
        return FallbackChooser(specs)
    if "+" in selector and not Path(selector).exists():
        return FixedChooser(selector)
    path = Path(selector)
    if not path.exists():
        raise ConfigError(
            f"--selector {selector!r}: not a model file, 'single-best' or a pipeline spec "
            f"such as {DEFAULT_PIPELINE!r} (registered selectors are trained with 'mlauvv train')"
        )
    from mlauvv.selectors.persistence import load_model

    return SelectorChooser.from_model(load_model(path, regs=regs), regs=regs)


def describe_chooser(chooser: Any) -> dict[str, Any]:
    """What picked the pipelines, for the run's metadata."""
    if isinstance(chooser, FixedChooser):
        return {"kind": "fixed", "pipeline": chooser.pipeline}
    if isinstance(chooser, FallbackChooser):
        return {"kind": "fallback", "pipelines": list(chooser.pipelines)}
    sel = getattr(chooser, "selector", None)
    return {
        "kind": "selector",
        "estimator": type(sel).__name__,
        "params": sel.get_params() if hasattr(sel, "get_params") else {},
        "candidates": list(chooser.candidates),
    }


def table3(result: FlyResult, title: str) -> Table:
    """Table 3 of the NExt-PF paper for one flight: error statistics per estimator."""
    t = Table(title=title, title_justify="left")
    for name in ("estimator", "mean (m)", "median (m)", "max (m)", "RMSE (m)", "frames"):
        t.add_column(name, justify="left" if name == "estimator" else "right")
    for row in result.rows:
        s = row.stats

        def f(v: float) -> str:
            return "-" if math.isnan(v) else f"{v:.2f}"

        t.add_row(row.method, f(s.mean), f(s.median), f(s.max), f(s.rmse), f"{s.count}")
    return t


def print_result(result: FlyResult, flight: Flight) -> None:
    console.print(table3(result, f"Position error, {flight.name} ({len(result.log.truth)} frames)"))
    by = {r.method: r.stats.mean for r in result.rows}
    fused = result.rows[-1]
    for ref in ("VO alone", "CV alone"):
        if by.get(ref) and not math.isnan(by[ref]) and not math.isnan(fused.stats.mean):
            console.print(
                f"{fused.method} / {ref}: {fused.stats.mean / by[ref]:.2f} "
                f"[dim](papers: {'0.42' if ref == 'VO alone' else '0.64'})[/]"
            )
    stages = ", ".join(f"{k} {v:.2f}" for k, v in result.stage_ms_per_frame.items())
    rt = result.realtime_factor
    rate = f"; camera {result.frame_rate_hz:.1f} Hz, real-time factor {rt:.1f}" if rt else ""
    console.print(f"{result.frames_per_s:.1f} frames/s{rate}; ms per frame: {stages}")
    log = result.log
    if log.invalid_reasons:
        top = ", ".join(f"{k} ({v})" for k, v in log.invalid_reasons.most_common(4))
        console.print(
            f"[dim]frames without a CV fix: {sum(log.invalid_reasons.values())}: {top}[/]"
        )
    if log.faults:
        console.print(
            f"[yellow]{len(log.faults)} contained plugin faults[/], first: frame "
            f"{log.faults[0].frame} {log.faults[0].stage} {log.faults[0].plugin}: "
            f"{log.faults[0].error}"
        )


def fly_and_report(
    flight: Flight,
    chooser: Any,
    config: FlyConfig,
    *,
    out: Path | None,
    plot: Path | None,
    show_progress: bool = True,
    source_text: str | None = None,
    as_json: bool = False,
) -> FlyResult:
    """Fly with a progress bar, record to ``out`` when given, print Table 3, plot.

    ``as_json``: no bar and no text; one JSON document (:func:`fly_json`) on stdout instead.
    """
    with progress_bar("flying", eta=True, disable=not show_progress or as_json) as bar:
        task = bar.add_task("fly", total=len(flight))
        result = run_fly(
            flight,
            chooser,
            config,
            record=out,
            metadata={
                "selector": describe_chooser(chooser),
                "config": config,
                **({"flight_source": source_text} if source_text else {}),
            },
            progress=lambda _i: bar.advance(task),
        )
    if plot is not None:
        if result.interrupted and plot.exists():
            plot = safeio.partial_path(plot)  # the plot of a complete run stays
        plot_trajectory(result.log, plot, title=flight.name, extra=None)
    if as_json:
        from mlauvv.cli.jsonout import emit

        emit("fly", fly_json(result, flight, out=result.record_path or out, plot=plot))
    else:
        print_result(result, flight)
        if plot is not None:
            console.print(f"trajectory plot: {plot}")
        if out is not None and not result.interrupted:
            console.print(f"run log: {out}")
    if result.interrupted:
        n = len(result.log.truth)
        kept = []
        if out is not None:
            kept.append(f"run log {result.record_path or out} ({n} complete frames, readable)")
        if plot is not None:
            kept.append(f"plot {plot}")
        raise safeio.Interrupted(
            result.interrupted,
            f"stopped after frame {n} of {len(flight)}; kept "
            + (" and ".join(kept) if kept else "nothing (no --out)"),
        )
    check_not_all_faulted(result, out=result.record_path or out)
    return result


def check_not_all_faulted(result: FlyResult, *, out: Path | None) -> None:
    """Exit 2 (a :class:`DataError`) when every frame faulted: such a run computed nothing.

    Faults are contained per frame so that one bad frame does not stop a flight; when all of
    them fault (a reference the pipeline cannot use, a broken plugin) the table is all dead
    reckoning and exit 0 would read as success.
    """
    log = result.log
    n = len(log.truth)
    if not n or len({f.frame for f in log.faults}) < n:
        return
    first = log.faults[0]
    why = " ".join(first.error.split())
    why = why if len(why) <= 200 else why[:197] + "..."
    where = f"; the run log {out} is kept for inspection" if out is not None else ""
    raise DataError(
        f"fly: every frame ({n}) faulted, no result (first: frame {first.frame} {first.stage} "
        f"{first.plugin}: {why}){where}"
    )


def fly_json(result: FlyResult, flight: Flight, *, out: Path | None, plot: Path | None) -> dict:
    """The ``mlauvv.fly/1`` document (docs/cli-json.md)."""
    from mlauvv.cli.jsonout import stats

    log = result.log
    by = {r.method: r.stats.mean for r in result.rows}
    fused = result.rows[-1]
    return {
        "flight": flight.name,
        "frames": len(log.truth),
        "fused": fused.method,
        "table3": [stats(r.method, r.stats) for r in result.rows],
        "ratio_to_vo": fused.stats.mean / by["VO alone"] if by.get("VO alone") else None,
        "ratio_to_cv": fused.stats.mean / by["CV alone"] if by.get("CV alone") else None,
        "frames_per_s": result.frames_per_s,
        "frame_rate_hz": result.frame_rate_hz,
        "realtime_factor": result.realtime_factor,
        "stage_ms_per_frame": result.stage_ms_per_frame,
        "frames_without_fix": dict(log.invalid_reasons),
        "faults": [
            {"frame": f.frame, "stage": f.stage, "plugin": f.plugin, "error": f.error}
            for f in log.faults
        ],
        "run_log": None if out is None else str(out),
        "plot": None if plot is None else str(plot),
    }


def fly_inputs(flight: Flight, selector: str | None, table: Path | None) -> list[Path]:
    """The files a fly run reads (outputs must not be one of them)."""
    from mlauvv.datasets.folder import flight_files

    files = flight_files(flight)
    if table is not None:
        files.append(Path(table))
    if selector is not None and Path(selector).is_file():
        files.append(Path(selector))
    return files


@app.command("fly")
def fly(
    flight: str = typer.Argument(
        ..., help="Flight folder (or its flight.toml), or synthetic:SEED[:PRESET[:N_FRAMES]]."
    ),
    selector: str = typer.Option(
        None,
        help=f"A selector model file, 'single-best' (with --table), a pipeline such as "
        f"'{DEFAULT_PIPELINE}' (the default), or a fallback schedule 'A,B,...': B runs on a "
        "frame only when A's fix is refused or missing, and so on.",
    ),
    table: Path = typer.Option(None, help="Performance table of a training flight (single-best)."),
    q: float = typer.Option(2.57, help="Tsallis q of the NExt-PF likelihood, in [0, 3)."),
    particles: int = typer.Option(1000, help="Number of particles."),
    vo: str = typer.Option("orb", help="Visual odometry estimator (registry 'vo')."),
    vo_param: list[str] = typer.Option(
        None, "--vo-param", help="VO parameter NAME=VALUE (repeatable), e.g. min_inliers=8."
    ),
    fuser: str = typer.Option("nextpf", help="Fuser (registry 'fusers')."),
    seed: int = typer.Option(0, min=0, help="Seed of the filter's random numbers."),
    window_m: float = typer.Option(
        None,
        help="Search window side (m), overriding the window from the state (the frame's "
        "footprint plus a footprint and 3 sigma of the prediction each side).",
    ),
    heading_sigma: float = typer.Option(
        30.0, help="1-sigma error of the heading priors (deg); the heading state starts with it."
    ),
    min_confidence: float = typer.Option(0.0, help="Fixes with lower confidence are gated out."),
    nav_param: list[str] = typer.Option(
        None,
        "--nav-param",
        help="Navigator parameter NAME=VALUE (repeatable; NavigatorConfig's fields, "
        "docs/navigation.md), e.g. recover_heading_with_priors=false.",
    ),
    gate_chi2: float = typer.Option(
        CHI2_2DOF_999,
        help="Innovation gate: reject fixes whose squared Mahalanobis distance to the "
        "prediction exceeds this (0: off, the papers' filter).",
    ),
    out: Path = typer.Option(None, help="Write the run to this MCAP file."),
    plot: Path = typer.Option(None, help="Trajectory plot (PNG); default: beside --out."),
    as_json: bool = typer.Option(False, "--json", help="One JSON document (docs/cli-json.md)."),
    force: bool = typer.Option(False, "--force", help="Replace an existing --out / --plot."),
) -> None:
    """Navigate a flight frame by frame and print the papers' Table 3 for it."""
    if not (math.isfinite(gate_chi2) and gate_chi2 >= 0):
        raise ConfigError(f"--gate-chi2 must be >= 0 (0: no gate), got {gate_chi2}")
    check_particles(particles, "--particles", error=ConfigError)
    if plot is not None:
        check_plot_path(plot)
    source = parse_flight_source(flight)
    fl = source.open()
    chooser = make_chooser(selector, table)
    config = FlyConfig(
        vo=vo,
        vo_params=parse_params(vo_param, "--vo-param"),
        fuser=fuser,
        q=q,
        particles=particles,
        seed=seed,
        navigator=navigator_config(
            parse_params(nav_param, "--nav-param", "recover_heading_with_priors=false"),
            window_m=window_m,
            heading_prior_sigma_deg=heading_sigma,
            min_confidence=min_confidence,
            gate_chi2=gate_chi2 if gate_chi2 > 0 else None,
        ),
    )
    if plot is None and out is not None:
        plot = out.with_suffix(".png")
        check_plot_path(plot, "--out (its plot beside it)")
    safeio.check_outputs(
        {"--out": out, "--plot": plot}, inputs=fly_inputs(fl, selector, table), force=force
    )
    # The run names the flight it flew, so that 'mlauvv report' finds its reference map again.
    text = flight if flight.startswith("synthetic:") else str(Path(flight).resolve())
    with safeio.claim_outputs([out, plot]), safeio.graceful_interrupts():
        fly_and_report(fl, chooser, config, out=out, plot=plot, source_text=text, as_json=as_json)
