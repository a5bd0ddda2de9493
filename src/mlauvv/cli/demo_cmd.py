"""``mlauvv demo``: the whole workflow on the embedded synthetic world, no data needed.

It runs the same commands a user would (``evaluate`` -> ``train`` -> ``select-eval`` -> ``fly``)
in this process, so what it prints is what those commands print.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import typer

from mlauvv.cli import app, console
from mlauvv.errors import ConfigError, MlauvvError
from mlauvv.framework.evaluation.pipeline import PAPER_PIPELINES

# The paper's nine pipelines with the neural edges on their CPU LUT back end: the same output
# as the float MLP on every pixel (tests/test_lut.py), at a fraction of its cost.
DEMO_FRAMES = 600  # frames flown by default (fewer when the preset has fewer)
DEMO_PIPELINES = ",".join(p.replace("+mlp+", "+mlp-lut+") for p in PAPER_PIPELINES)


def demo_steps(
    workdir: Path, *, train_seed: int, fly_seed: int, stride: int, frames: int, preset: str
):
    """The demo's commands, as argument lists for :func:`mlauvv.cli.main`.

    Everything runs in this process (``--workers 1``): painting a synthetic world costs more
    than evaluating 241 frames, and worker processes would each paint it again.
    """
    t0, t1 = workdir / "train_table.csv", workdir / "validate_table.csv"
    model, run = workdir / "selector.json", workdir / "run.mcap"
    return [
        (
            "Performance mapping of the training flight (Table 1)",
            ["evaluate", f"synthetic:{train_seed}:{preset}", "-p", DEMO_PIPELINES, "--stride",
             str(stride), "--workers", "1", "--out", str(t0)],
        ),
        (
            "Performance mapping of a second flight, for validation",
            ["evaluate", f"synthetic:{fly_seed}:{preset}", "-p", DEMO_PIPELINES, "--stride",
             str(stride), "--workers", "1", "--out", str(t1)],
        ),
        (
            "Training the MLP selector on the first flight",
            ["train", "--table", str(t0), "--selector", "mlp", "--flight", f"synthetic:{train_seed}:{preset}",
             "--out", str(model)],
        ),
        (
            "Selectors judged on the second flight (Tables 2 and 3, closed gap)",
            ["select-eval", "--table", str(t0), "--flight", f"synthetic:{train_seed}:{preset}", "--val-table",
             str(t1), "--val-flight", f"synthetic:{fly_seed}:{preset}"],
        ),
        (
            "Flying the second flight with the trained selector (Table 3 of NExt-PF)",
            ["fly", f"synthetic:{fly_seed}:{preset}:{frames}", "--selector", str(model),
             "--out", str(run)],
        ),
    ]  # fmt: skip


@app.command("demo")
def demo(
    out: Path = typer.Option(None, help="Keep the tables, model, run log and plot here."),
    stride: int = typer.Option(6, help="Evaluate every K-th frame of the training flights."),
    frames: int = typer.Option(
        None, help="Frames of the flown flight (default: 600, or all of a shorter preset's)."
    ),
    train_seed: int = typer.Option(0, min=0, help="Seed of the training world."),
    fly_seed: int = typer.Option(1, min=0, help="Seed of the world that is flown."),
    preset: str = typer.Option("default", help="Synthetic world preset (small: a quick look)."),
) -> None:
    """Render the synthetic world, evaluate the pipelines, train a selector and fly (no data)."""
    from mlauvv.cli import main

    if frames is None:
        from mlauvv.datasets.synthetic import make_config

        frames = min(DEMO_FRAMES, make_config(preset).n_frames)
    for name, value, least in (("--frames", frames, 1), ("--stride", stride, 1)):
        if value < least:  # checked here, not after minutes of evaluation in step 5
            raise ConfigError(f"demo: {name} must be >= {least}, got {value}")
    with tempfile.TemporaryDirectory(prefix="mlauvv-demo-") as tmp:
        workdir = Path(out) if out is not None else Path(tmp)
        workdir.mkdir(parents=True, exist_ok=True)
        start = time.perf_counter()
        steps = demo_steps(
            workdir,
            train_seed=train_seed,
            fly_seed=fly_seed,
            stride=stride,
            frames=frames,
            preset=preset,
        )
        for i, (title, argv) in enumerate(steps, start=1):
            console.rule(f"[bold]{i}/{len(steps)} {title}")
            console.print(f"[dim]$ mlauvv {' '.join(argv)}[/]", highlight=False, soft_wrap=True)
            t = time.perf_counter()
            code = main(argv)
            if code:
                raise MlauvvError(f"demo: step {i} ({title}) failed with exit code {code}")
            console.print(f"[dim]({time.perf_counter() - t:.1f} s)[/]")
        console.rule()
        console.print(f"demo finished in {time.perf_counter() - start:.0f} s")
        if out is not None:
            console.print(f"tables, model, run log and plot in {workdir}")
        else:
            console.print("[dim]the files above are removed now; pass --out DIR to keep them[/]")
