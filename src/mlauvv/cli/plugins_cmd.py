"""``mlauvv plugins``: every space with its registered plugins."""

from __future__ import annotations

import typer
from rich.table import Table

from mlauvv.cli import app, console
from mlauvv.framework.core.registry import registries


@app.command("plugins")
def plugins_command(
    space: str = typer.Argument(None, help="Only this space (filters, edges, matchers, ...)."),
    as_json: bool = typer.Option(False, "--json", help="One JSON document (docs/cli-json.md)."),
) -> None:
    """List each space of Rice's model with its registered plugins and where they come from."""
    regs = registries()
    chosen = [regs.get(space)] if space else list(regs)
    if as_json:
        from mlauvv.cli.jsonout import emit

        spaces = [
            {
                "space": reg.space,
                "description": reg.description,
                "plugins": [
                    {"name": n, "origin": reg[n].origin, "description": reg[n].description}
                    for n in reg
                ],
            }
            for reg in chosen
        ]
        emit("plugins", {"spaces": spaces})
        return
    for reg in chosen:
        table = Table(title=f"{reg.space} — {reg.description}", title_justify="left", expand=False)
        table.add_column("name", style="bold")
        table.add_column("origin")
        table.add_column("description")
        for name in reg:
            info = reg[name]
            table.add_row(name, info.origin, info.description)
        if not len(reg):
            table.add_row("(none)", "", "")
        console.print(table)
