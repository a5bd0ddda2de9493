"""The one progress bar of the commands (transient: it leaves no trace in the output)."""

from __future__ import annotations

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from mlauvv.cli import console, err_console


def progress_bar(
    label: str = "[progress.description]{task.description}",
    *,
    eta: bool = False,
    stderr: bool = False,
    disable: bool = False,
) -> Progress:
    """A bar ``label | bar | n/N`` (and the time left with ``eta``) on stdout or stderr."""
    columns = [TextColumn(label), BarColumn(), MofNCompleteColumn()]
    if eta:
        columns.append(TimeRemainingColumn())
    return Progress(
        *columns, console=err_console if stderr else console, transient=True, disable=disable
    )
