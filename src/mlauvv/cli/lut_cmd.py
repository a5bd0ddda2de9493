"""``mlauvv mlp ...`` and ``mlauvv lut ...``: train/search the edge MLP, export and study its LUT."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import typer
from rich.table import Table

from mlauvv.backends.mlp import train_edge_mlp
from mlauvv.backends.weights import save_network, shipped_weights_path
from mlauvv.cli import app, console
from mlauvv.errors import ConfigError

mlp_app = typer.Typer(help="Train or search the 3x3 binary-window edge MLP.", no_args_is_help=True)
lut_app = typer.Typer(
    help="The edge MLP as a 512-entry LUT: export, bench, study.", no_args_is_help=True
)
app.add_typer(mlp_app, name="mlp")
app.add_typer(lut_app, name="lut")


@mlp_app.command("train")
def mlp_train(
    out: Path = typer.Option(
        None, "--out", help="Weights JSON to write (default: the shipped file)."
    ),
    seed: int = typer.Option(0, help="Seed of the initial weights."),
    hidden: int = typer.Option(18, help="Hidden neurons (paper: 18)."),
    learning_rate: float = typer.Option(0.73, help="Learning rate (paper: 0.73)."),
    momentum: float = typer.Option(0.85, help="Momentum (paper: 0.85)."),
    activation: str = typer.Option("tanh", help="Hidden activation: tanh or logistic."),
    max_epochs: int = typer.Option(5000, help="Epoch limit."),
    margin: float = typer.Option(0.8, help="Stop once every |output| >= margin and all correct."),
) -> None:
    """Retrain the edge MLP on the 512 labelled 3x3 patterns by back-propagation with momentum."""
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
    if res.accuracy < 1.0 and out is None:
        raise ConfigError(
            f"training reached only {res.accuracy:.4f} on the 512 patterns; the shipped weights "
            "were left unchanged (pass --out to keep this network)"
        )
    path = save_network(res.network, out or shipped_weights_path())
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
    console.print(table)
