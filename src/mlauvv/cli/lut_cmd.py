"""``mlauvv mlp ...`` and ``mlauvv lut ...``: train/search the edge MLP, export and study its LUT."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from mlauvv.backends.fixedpoint import flip_study
from mlauvv.backends.lut import compile_lut, load_lut
from mlauvv.backends.mlp import train_edge_mlp
from mlauvv.backends.mpca import EdgeMLPFunctional, search_edge_mlp
from mlauvv.backends.synth import synthesize
from mlauvv.backends.transfer import (
    LINKS,
    SCHEDULES,
    FrameJob,
    Link,
    break_even_rate,
    estimate,
    implied_rate,
)
from mlauvv.backends.verilog import write_verilog
from mlauvv.backends.weights import (
    default_network,
    load_network,
    save_network,
    shipped_weights_path,
)
from mlauvv.cli import app, console
from mlauvv.errors import ConfigError
from mlauvv.framework.core import safeio
from mlauvv.framework.evaluation.edge_timing import PAPER_TABLE2_S, textured_frame, time_operations

# tables go to a wide console: columns stay whole when stdout is not a terminal
_wide = Console(width=140)

mlp_app = typer.Typer(help="Train or search the 3x3 binary-window edge MLP.", no_args_is_help=True)
lut_app = typer.Typer(
    help="The edge MLP as a 512-entry LUT: export, bench, study.", no_args_is_help=True
)
app.add_typer(mlp_app, name="mlp")
app.add_typer(lut_app, name="lut")


MAX_HIDDEN = 4096


def check_weights_out(out: Path, force: bool) -> None:
    """``out`` may be written: not the package's shipped weights, not there unless ``force``."""
    if os.path.realpath(out) == os.path.realpath(shipped_weights_path()):
        raise ConfigError(
            f"--out {out} is the weights file shipped inside the installed package; write "
            "elsewhere and pass that file as --weights"
        )
    safeio.check_outputs({"--out": out}, force=force)


@mlp_app.command("train")
def mlp_train(
    out: Path = typer.Option(
        ...,
        "--out",
        help="Weights JSON to write (the shipped weights are never replaced; pass this file "
        "as --weights to the lut commands).",
    ),
    force: bool = typer.Option(False, "--force", help="Replace an existing --out."),
    seed: int = typer.Option(0, min=0, help="Seed of the initial weights."),
    hidden: int = typer.Option(18, help="Hidden neurons (paper: 18)."),
    learning_rate: float = typer.Option(0.73, help="Learning rate (paper: 0.73)."),
    momentum: float = typer.Option(0.85, help="Momentum (paper: 0.85)."),
    activation: str = typer.Option("tanh", help="Hidden activation: tanh or logistic."),
    max_epochs: int = typer.Option(5000, help="Epoch limit."),
    margin: float = typer.Option(0.8, help="Stop once every |output| >= margin and all correct."),
) -> None:
    """Retrain the edge MLP on the 512 labelled 3x3 patterns by back-propagation with momentum."""
    check_weights_out(out, force)
    if not 1 <= hidden <= MAX_HIDDEN:
        raise ConfigError(f"--hidden must be in [1, {MAX_HIDDEN}], got {hidden}")
    res = train_edge_mlp(
        rng=np.random.default_rng(seed),
        hidden=hidden,
        learning_rate=learning_rate,
        momentum=momentum,
        activation=activation,
        max_epochs=max_epochs,
        margin=margin,
    )
    if res.accuracy < 1.0:
        console.print(
            f"[yellow]warning:[/] accuracy {res.accuracy:.4f} < 1 after {res.epochs} epochs"
        )
    res.network.meta["seed"] = seed
    res.network.meta["command"] = (
        f"mlauvv mlp train --seed {seed} --hidden {hidden} --learning-rate {learning_rate} "
        f"--momentum {momentum} --activation {activation} --max-epochs {max_epochs} --margin {margin}"
    )
    with safeio.claim_outputs([out]):
        path = save_network(res.network, out)
    table = Table(title="edge MLP training", title_justify="left")
    for col in ("topology", "epochs", "MSE", "accuracy (512)", "min |output|", "file"):
        table.add_column(col)
    table.add_row(
        f"9-{hidden}-1 {activation}",
        str(res.epochs),
        f"{res.mse:.5f}",
        f"{res.accuracy:.4f}",
        f"{res.min_margin:.3f}",
        str(path),
    )
    _wide.print(table)


def _table(weights: Path | None, lut: Path | None) -> tuple[np.ndarray, str]:
    """The LUT to work on: a ``.mem`` file, or compiled from a weights file / the shipped one."""
    if lut is not None:
        if weights is not None:
            raise ConfigError("give either --weights or --lut, not both")
        return load_lut(lut), str(lut)
    net = default_network() if weights is None else load_network(weights)
    return compile_lut(net), str(weights or shipped_weights_path())


@lut_app.command("export")
def lut_export(
    verilog: Path = typer.Option(..., "--verilog", help="Directory for the Verilog design."),
    weights: Path = typer.Option(None, help="Weights JSON (default: the shipped network)."),
    lut: Path = typer.Option(None, help="A .mem LUT file instead of weights."),
    max_width: int = typer.Option(1024, help="Widest image the line buffers hold."),
    force: bool = typer.Option(False, "--force", help="Replace design files already there."),
) -> None:
    """Compile the edge MLP to its 512-entry LUT and write the Verilog design + testbench."""
    table, source = _table(weights, lut)
    # Written beside --verilog first: existing files are replaced only with --force, and a
    # failure leaves them as they were.
    stage = safeio.staging_folder(verilog)
    try:
        written = write_verilog(table, stage, max_width=max_width)
        clash = [p.name for p in written if (verilog / p.name).exists()]
        if clash and not force:
            raise ConfigError(
                f"--verilog {verilog} already holds {', '.join(clash)}; pass --force to replace"
            )
        inputs = {os.path.realpath(p) for p in (weights, lut) if p is not None}
        hit = [n for n in (p.name for p in written) if os.path.realpath(verilog / n) in inputs]
        if hit:
            raise ConfigError(f"--verilog {verilog}: {hit[0]} is this command's input")
        with safeio.claim_outputs([verilog / p.name for p in written]):
            safeio.move_into(stage, verilog)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    paths = [verilog / p.name for p in written]
    console.print(f"LUT of {source}: {int(table.sum())} of 512 codes are edges")
    for p in paths:
        console.print(f"  wrote {p}")
    console.print(
        "simulate: iverilog -g2005 -o sim.vvp -s tb_mlauvv_edge tb_mlauvv_edge.v "
        "mlauvv_edge_stream.v mlauvv_edge_rom.v && vvp -n sim.vvp +width=W +height=H "
        "+thr=T +in=pixels.hex +out=edges.txt"
    )


@lut_app.command("study")
def lut_study(
    weights: Path = typer.Option(None, help="Weights JSON (default: the shipped network)."),
    min_bits: int = typer.Option(3, help="Shortest word length."),
    max_bits: int = typer.Option(16, help="Longest word length."),
) -> None:
    """Fixed-point flip study: patterns (of 512) whose decision changes at each word length."""
    if min_bits > max_bits:
        raise ConfigError(f"lut study: --min-bits {min_bits} exceeds --max-bits {max_bits}")
    net = default_network() if weights is None else load_network(weights)
    table = Table(title="fixed-point flip study (vs the float network)", title_justify="left")
    for col in ("word bits", "fraction bits", "flipped patterns", "codes"):
        table.add_column(col)
    for row in flip_study(net, range(min_bits, max_bits + 1)):
        codes = ",".join(map(str, row.flipped_codes[:8])) + ("..." if row.flips > 8 else "")
        table.add_row(str(row.word_bits), str(row.frac_bits), str(row.flips), codes)
    _wide.print(table)


@lut_app.command("synth")
def lut_synth(
    weights: Path = typer.Option(None, help="Weights JSON (default: the shipped network)."),
    lut: Path = typer.Option(None, help="A .mem LUT file instead of weights."),
    max_width: int = typer.Option(360, help="Line-buffer width (paper frames: 360)."),
    family: str = typer.Option("xc7", help="yosys synth_xilinx family (xc7, xc6s, ...)."),
) -> None:
    """Synthesise the design with yosys (synth_xilinx) and print its resources."""
    table, _ = _table(weights, lut)
    rep = synthesize(table, max_width=max_width, family=family)
    out = Table(title=f"yosys synth_xilinx -family {family}, MAX_WIDTH={max_width}")
    for col in ("LUTs", "flip-flops", "LUT-RAM cells", "BRAM", "CARRY4"):
        out.add_column(col)
    out.add_row(*map(str, (rep.luts, rep.flip_flops, rep.lutram_cells, rep.bram, rep.carry4)))
    _wide.print(out)
    console.print("cells: " + ", ".join(f"{k} {v}" for k, v in sorted(rep.cells.items())))


@lut_app.command("bench")
def lut_bench(
    width: int = typer.Option(360, help="Frame width (paper: 360)."),
    height: int = typer.Option(288, help="Frame height (paper: 288)."),
    fpga_mhz: float = typer.Option(100.0, help="FPGA clock, one pixel per clock."),
    bits_out: int = typer.Option(8, help="Result bits per pixel on the link (8: a byte each)."),
    spi_mhz: list[float] = typer.Option([8.0, 32.0], help="SPI clocks to model (repeatable)."),
    measure: bool = typer.Option(True, help="Also time the CPU back ends on this machine."),
) -> None:
    """Transfer model of the FPGA back end beside the paper's Table 2 and this CPU."""
    job = FrameJob(width=width, height=height, bits_out=bits_out, fpga_hz=fpga_mhz * 1e6)
    spi = LINKS["spi-8mhz"]
    links = [Link(f"spi-{m:g}mhz", m * 1e6, spi.overhead_s, spi.chunk_bytes) for m in spi_mhz]
    links.append(LINKS["axi-zynq"])
    t = Table(
        title=f"one {height}x{width} frame to the FPGA and back ({bits_out} result bits/pixel)",
        title_justify="left",
    )
    for col in ("link", "schedule", "in ms", "compute ms", "out ms", "total ms", "transfer %"):
        t.add_column(col, justify="right")
    for link in links:
        for schedule in SCHEDULES:
            e = estimate(job, link, schedule=schedule)
            t.add_row(
                link.name,
                schedule,
                f"{e.in_s * 1e3:.2f}",
                f"{e.compute_s * 1e3:.2f}",
                f"{e.out_s * 1e3:.2f}",
                f"{e.total_s * 1e3:.2f}",
                f"{100 * e.transfer_share:.1f}",
            )
    _wide.print(t)
    paper = PAPER_TABLE2_S
    ref = Table(title="when does the FPGA pay? (sequential schedule)", title_justify="left")
    for col in ("CPU reference", "CPU s", "break-even link Mbit/s", "source"):
        ref.add_column(col)
    cpu: dict[str, float] = {f"paper {k}": v for k, v in paper.items() if "CPU" in k}
    if measure:
        frames = [textured_frame(height, width, seed=s) for s in range(3)]
        cpu |= {f"this CPU {k}": v for k, v in time_operations(frames, repeats=5).items()}
    for name, sec in cpu.items():
        rate = break_even_rate(job, sec, overhead_s=spi.overhead_s, chunk_bytes=spi.chunk_bytes)
        src = "paper Table 2 (Raspberry Pi B)" if name.startswith("paper") else "measured now"
        ref.add_row(
            name, f"{sec:.6f}", "never" if rate == float("inf") else f"{rate / 1e6:.1f}", src
        )
    _wide.print(ref)
    implied = implied_rate(FrameJob(width=width, height=height), paper["MLP-LUT FPGA"])
    console.print(
        f"paper MLP-LUT FPGA {paper['MLP-LUT FPGA']} s (Table 2) implies an effective link of "
        f"{implied / 1e6:.2f} Mbit/s for 8-bit pixels both ways; transfer dominates."
    )


@mlp_app.command("search")
def mlp_search(
    out: Path = typer.Option(..., "--out", help="Weights JSON for the best network."),
    force: bool = typer.Option(False, "--force", help="Replace an existing --out."),
    budget: int = typer.Option(60, help="Objective evaluations (each one training run)."),
    seed: int = typer.Option(0, min=0, help="Seed of the search RNG."),
    particles: int = typer.Option(3, help="MPCA particles."),
    max_epochs: int = typer.Option(150, help="Epoch limit of each candidate's training."),
    early_stop: bool = typer.Option(
        True,
        help="Stop each training at margin 0.5 and charge its epochs in J; --no-early-stop "
        "trains every candidate max_epochs (a smoother J, no epoch term).",
    ),
    compare_random: bool = typer.Option(
        False, "--compare-random", help="Also run random search with the same budget."
    ),
) -> None:
    """MPCA search of hidden neurons, learning rate, momentum and activation (paper Table 1)."""
    check_weights_out(out, force)
    fun = EdgeMLPFunctional(
        max_epochs=max_epochs, early_stop=early_stop, c_epochs=1.0 if early_stop else 0.0
    )
    methods = ["mpca", "random"] if compare_random else ["mpca"]
    found = {
        m: search_edge_mlp(
            rng=np.random.default_rng(seed),
            budget=budget,
            method=m,
            functional=fun,
            **({"n_particles": particles} if m == "mpca" else {}),
        )
        for m in methods
    }
    table = Table(title=f"edge MLP search, {budget} evaluations, seed {seed}", title_justify="left")
    cols = ("method", "J", "E_train", "E_gen", "epochs", "hidden", "lr", "momentum", "act.")
    for col in (*cols, "acc. 512"):
        table.add_column(col)
    for m, s in found.items():
        p = s.best.params
        table.add_row(
            m, f"{s.best.value:.5f}", f"{s.best.e_train:.5f}", f"{s.best.e_gen:.5f}",
            str(s.best.epochs), str(p["hidden"]), f"{p['learning_rate']:.3f}",
            f"{p['momentum']:.3f}", p["activation"], f"{s.accuracy:.4f}",
        )  # fmt: skip
    _wide.print(table)
    best = found["mpca"]
    best.network.meta["command"] = (
        f"mlauvv mlp search --out {out} --budget {budget} --seed {seed} "
        f"--particles {particles} --max-epochs {max_epochs}"
        + ("" if early_stop else " --no-early-stop")
    )
    if best.accuracy < 1.0:
        console.print(f"[yellow]warning:[/] the best network classifies {best.accuracy:.4f}")
    console.print(f"wrote {save_network(best.network, out)}")
