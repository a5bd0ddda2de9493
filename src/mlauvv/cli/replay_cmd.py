"""``mlauvv replay`` and ``mlauvv sweep-q``: re-score or re-fuse a recorded run, without vision.

Re-fusion is open loop: the fixes' search windows were placed by the filter that flew, so a
replay changes how the same measurements are fused, not which measurements were made.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from mlauvv.cli import app, console
from mlauvv.errors import ConfigError, DataError, PluginError
from mlauvv.framework.core.metrics import ErrorStats
from mlauvv.framework.core.qgaussian import check_q
from mlauvv.framework.core.validate import SWEEP_MAX, check_particles
from mlauvv.framework.navigation.fly import TableRow, check_plot_path, navigation_table
from mlauvv.framework.navigation.replay import flight_log, refuse_run
from mlauvv.framework.runlog.writer import RunData, read_run

PARTICLE_FUSERS = ("nextpf", "pf-gauss")


def _fmt(v: float, digits: int = 2) -> str:
    return "-" if math.isnan(v) else f"{v:.{digits}f}"


def table3(rows: list[TableRow], title: str) -> Table:
    """The papers' Table 3 for one run: mean, median and max position error per method."""
    t = Table(title=title, title_justify="left")
    for name in ("estimator", "mean (m)", "median (m)", "max (m)", "RMSE (m)", "frames"):
        t.add_column(name, justify="left" if name == "estimator" else "right")
    for r in rows:
        s = r.stats
        t.add_row(r.method, _fmt(s.mean), _fmt(s.median), _fmt(s.max), _fmt(s.rmse), str(s.count))
    return t


def _describe(name: str, params: dict[str, Any], seed: int) -> str:
    keys = [k for k in ("q", "n_particles") if k in params]
    inner = ", ".join(f"{k}={params[k]:g}" for k in keys)
    return f"{name}({inner}) seed {seed}" if inner else f"{name} seed {seed}"


def replay_choice(
    run: RunData, *, fuser: str | None, q: float | None, particles: int | None
) -> tuple[str, dict[str, Any]]:
    """Fuser name and full parameters for a replay: the logged ones with the options applied."""
    name = fuser or run.fuser_name
    if q is not None:
        check_q(q)
        if name == "pf-gauss":  # the Gaussian PF is NExt-PF at q = 1; --q asks for another q
            name = "nextpf"
        if name != "nextpf":
            raise ConfigError(f"replay: --q applies to the 'nextpf' fuser, not {name!r}")
    if particles is not None and name not in PARTICLE_FUSERS:
        raise ConfigError(f"replay: --particles applies to particle fusers, not {name!r}")
    if name == run.fuser_name:
        params = dict(run.fuser_params)
    elif name in PARTICLE_FUSERS and run.fuser_name in PARTICLE_FUSERS:
        # Keep what both particle filters share (particles, noises, resampling) from the log.
        params = {k: v for k, v in run.fuser_params.items() if k != "q"}
    else:
        params = {}
    if q is not None:
        params["q"] = float(q)
    if particles is not None:
        if particles < 2:
            raise ConfigError(f"replay: --particles must be >= 2, got {particles}")
        params["n_particles"] = int(particles)
    return name, params


def _gate(run: RunData, option: float | None) -> float | None:
    if option is None:
        return run.gate_chi2
    if not math.isfinite(option) or option < 0:
        raise ConfigError(f"replay: --gate-chi2 must be >= 0 (0: no gate), got {option}")
    return None if option == 0 else float(option)


def _refuse(run: RunData, **kw: Any) -> np.ndarray:
    """:func:`refuse_run`, with a fuser the logged parameters break named with the file."""
    try:
        return refuse_run(run, **kw)
    except (ConfigError, PluginError) as exc:
        name = kw.get("fuser") or run.fuser_name
        raise ConfigError(
            f"{run.path}: cannot re-fuse with {name!r} and the logged parameters "
            f"(metadata 'fuser'): {exc}"
        ) from None


def _read(path: Path) -> RunData:
    run = read_run(path)
    if len(run) == 0:
        raise DataError(f"replay {path}: the run has no complete frame (empty or cut too early)")
    return run


def _say(text: str) -> None:
    # soft_wrap: a long path stays on one line (greppable), whatever the terminal width.
    console.print(text, soft_wrap=True, highlight=False)


def _out() -> Console:
    # The shared console is wide when piped (see mlauvv.cli.make_console).
    return console


@app.command("replay")
def replay(
    run_path: Path = typer.Argument(..., help="an MCAP run written by 'mlauvv fly'"),
    q: float | None = typer.Option(None, "--q", help="re-fuse with NExt-PF at this q in [0, 3)"),
    particles: int | None = typer.Option(None, "--particles", help="re-fuse with N particles"),
    fuser: str | None = typer.Option(None, "--fuser", help="re-fuse with this fuser"),
    seed: int | None = typer.Option(
        None, "--seed", min=0, help="seed of the re-fusion (default: logged)"
    ),
    gate_chi2: float | None = typer.Option(
        None, "--gate-chi2", help="re-gate the fixes at this chi2 (0: no gate; default: logged)"
    ),
    as_json: bool = typer.Option(False, "--json", help="One JSON document (docs/cli-json.md)."),
) -> None:
    """Recompute the run's error table from the log, or re-fuse its logged measurements."""
    if particles is not None:
        check_particles(particles, "--particles", error=ConfigError)
    run = _read(run_path)
    logged = _describe(run.fuser_name, run.fuser_params, run.seed)
    extra = {f"fused, logged: {logged}": run.estimate}
    say = (lambda _text: None) if as_json else _say
    reproduces, max_diff = None, None
    say(f"{run_path}: {len(run)} frames{' (truncated)' if run.truncated else ''}")
    options = (q, particles, fuser, seed, gate_chi2)
    if all(v is None for v in options) and run.fuser_name == "nextpf":
        if float(run.fuser_params.get("q", 1.0)) != 1.0:
            # As 'mlauvv fly' prints it: the Gaussian PF (q = 1) on the same measurements.
            q1 = _refuse(run, params={"q": 1.0})
            extra = {"nextpf q=1 (re-fused)": q1, **extra}
    if any(v is not None for v in options):
        name, params = replay_choice(run, fuser=fuser, q=q, particles=particles)
        s = run.seed if seed is None else seed
        gate = _gate(run, gate_chi2)
        est = _refuse(run, fuser=name, params=params, seed=s, gate_chi2=gate)
        gate_text = "off" if gate is None else f"{gate:g}"
        label = _describe(name, params, s) + ("" if gate == run.gate_chi2 else f" gate {gate_text}")
        extra[f"fused, replayed: {label}"] = est
        same_setup = params == run.fuser_params and s == run.seed and gate == run.gate_chi2
        if name == run.fuser_name and same_setup:
            diff = float(np.nanmax(np.abs(est - run.estimate))) if len(est) else 0.0
            same = np.array_equal(est, run.estimate, equal_nan=True)
            reproduces, max_diff = bool(same), diff
            say(
                "replay reproduces the logged estimates exactly"
                if same
                else f"[red]replay differs from the log by up to {diff:.3g} m[/]"
            )
    rows = navigation_table(flight_log(run), extra)
    if as_json:
        from mlauvv.cli.jsonout import emit, stats

        emit("replay", {
            "run": str(run_path), "frames": len(run), "truncated": run.truncated,
            "logged": logged, "table3": [stats(r.method, r.stats) for r in rows],
            "reproduces_log": reproduces, "max_difference_m": max_diff,
        })  # fmt: skip
        return
    _out().print(table3(rows, f"Position error, {run_path.name}"))


def sweep(
    run: RunData, qs: np.ndarray, *, particles: int | None = None, gate_chi2: Any = "logged"
) -> np.ndarray:
    """Mean position error of NExt-PF re-fusions of ``run`` at each q (logged seed and gate)."""
    if not np.isfinite(run.truth).all(axis=1).any():
        raise DataError(f"sweep-q {run.path}: the run has no ground truth to score against")
    out = np.empty(len(qs))
    for i, q in enumerate(qs):
        name, params = replay_choice(run, fuser="nextpf", q=float(q), particles=particles)
        est = _refuse(run, fuser=name, params=params, gate_chi2=gate_chi2)
        out[i] = ErrorStats.of(est, run.truth).mean
    return out


def sweep_values(n: int) -> np.ndarray:
    """``n`` values of q evenly spread over (0, 3) (the midpoints of ``n`` equal cells)."""
    if not 1 <= n <= SWEEP_MAX:
        raise ConfigError(f"sweep-q: --n must be in [1, {SWEEP_MAX}], got {n}")
    return 3.0 * (np.arange(n) + 0.5) / n


@app.command("sweep-q")
def sweep_q(
    run_path: Path = typer.Argument(..., help="an MCAP run written by 'mlauvv fly'"),
    n: int = typer.Option(100, "--n", help="number of q values over (0, 3)"),
    particles: int | None = typer.Option(None, "--particles", help="particles (default: logged)"),
    plot: Path | None = typer.Option(None, "--plot", help="write mean error vs q to this PNG"),
    gate_chi2: float | None = typer.Option(
        None, "--gate-chi2", help="re-gate the fixes at this chi2 (0: no gate; default: logged)"
    ),
    as_json: bool = typer.Option(False, "--json", help="One JSON document (docs/cli-json.md)."),
    force: bool = typer.Option(False, "--force", help="Replace an existing --plot."),
) -> None:
    """Sweep NExt-PF's q over (0, 3) on the logged measurements; print q* and plot the curve."""
    if particles is not None:
        check_particles(particles, "--particles", error=ConfigError)
    if plot is not None:
        check_plot_path(plot)
        from mlauvv.framework.core.safeio import check_outputs

        check_outputs({"--plot": plot}, inputs=[run_path], force=force)
    qs = sweep_values(n)
    run = _read(run_path)
    gate = _gate(run, gate_chi2)
    errs = sweep(run, qs, particles=particles, gate_chi2=gate)
    at1 = float(sweep(run, np.array([1.0]), particles=particles, gate_chi2=gate)[0])
    if not np.isfinite(errs).any():
        raise DataError(f"sweep-q {run_path}: no q gave a finite error")
    best = int(np.nanargmin(errs))
    q_star, e_star = float(qs[best]), float(errs[best])
    log = flight_log(run)
    a = log.arrays()
    vo, cv = ErrorStats.of(a["vo"], a["truth"]).mean, ErrorStats.of(a["fix"], a["truth"]).mean
    if plot is not None:
        _plot(plot, qs, errs, q_star, e_star, at1, vo, cv, run_path.name)
    if as_json:
        from mlauvv.cli.jsonout import emit

        emit("sweep-q", {
            "run": str(run_path), "frames": len(run), "gate_chi2": gate,
            "q": qs, "mean_error_m": errs, "q_star": q_star, "mean_error_at_q_star_m": e_star,
            "mean_error_at_q1_m": at1, "ratio_q_star_to_q1": e_star / at1 if at1 else None,
            "vo_alone_mean_m": vo, "cv_alone_mean_m": cv,
            "plot": None if plot is None else str(plot),
        })  # fmt: skip
        return
    _say(
        f"{run_path}: {len(run)} frames, {n} values of q in (0, 3), innovation gate "
        f"{'off' if gate is None else gate}"
    )
    _say(f"best q* = {q_star:.3f}: mean error {e_star:.3f} m")
    _say(f"q = 1 (Gaussian PF): mean error {at1:.3f} m")
    _say(f"ratio q*/q=1 {e_star / at1:.3f}; VO alone {_fmt(vo, 3)} m, CV alone {_fmt(cv, 3)} m")
    if plot is not None:
        _say(f"plot: {plot}")


def _plot(path, qs, errs, q_star, e_star, at1, vo, cv, title) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2))
    ax.plot(qs, errs, "-", color="tab:blue", lw=1.5, label="NExt-PF (replayed)")
    ax.plot([1.0], [at1], "o", color="tab:gray", label=f"q = 1: {at1:.2f} m")
    ax.plot(
        [q_star], [e_star], "*", color="tab:red", ms=12, label=f"q* = {q_star:.2f}: {e_star:.2f} m"
    )
    for v, lab, col in ((vo, "VO alone", "tab:orange"), (cv, "CV alone", "tab:green")):
        if math.isfinite(v):
            ax.axhline(v, ls=":", color=col, lw=1, label=f"{lab}: {v:.2f} m")
    ax.set_xlabel("q")
    ax.set_ylabel("mean position error (m)")
    ax.set_xlim(0, 3)
    ax.set_title(f"q sweep, {title}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    p = Path(path)
    from mlauvv.framework.core.safeio import atomic_path

    try:
        with atomic_path(p) as tmp:  # a failed save leaves what was at ``p``
            fig.savefig(tmp, dpi=110, format=p.suffix.lstrip(".").lower() or "png")
    finally:
        plt.close(fig)
