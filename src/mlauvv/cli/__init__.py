"""The ``mlauvv`` command. Each sub-command lives in its own module and adds itself to ``app``."""

from __future__ import annotations

import importlib
import os
import sys
import warnings

import typer
from rich.console import Console
from rich.markup import escape

from mlauvv.errors import MlauvvError

app = typer.Typer(
    name="mlauvv",
    help="Self-adaptive GNSS-denied UAV navigation by computer vision.",
    no_args_is_help=True,
    # Typer's --install-completion / --show-completion (bash, zsh, fish, PowerShell).
    add_completion=True,
    pretty_exceptions_enable=False,
)

PIPE_WIDTH = 240
"""Console width when output is not a terminal: tables keep their natural width when piped."""


def make_console(*, stderr: bool = False) -> Console:
    """A rich console; piped (no terminal, no ``COLUMNS``) it is :data:`PIPE_WIDTH` wide, not 80,
    so that ``mlauvv land ... | cat`` shows whole cells instead of ``re-c…``."""
    c = Console(stderr=stderr)
    if not c.is_terminal and not os.environ.get("COLUMNS"):
        c = Console(stderr=stderr, width=PIPE_WIDTH)
    return c


console = make_console()


def _version(value: bool) -> None:
    if value:
        from importlib import metadata

        try:
            v = metadata.version("mlauvv")
        except metadata.PackageNotFoundError:  # run from a source tree without installing
            v = "unknown (not installed)"
        typer.echo(f"mlauvv {v}")
        raise typer.Exit(0)


@app.callback()
def _root(
    version: bool = typer.Option(
        False, "--version", callback=_version, is_eager=True, help="Print the version and exit."
    ),
) -> None:
    """Self-adaptive GNSS-denied UAV navigation by computer vision."""


err_console = make_console(stderr=True)

# Modules that add commands or sub-apps to ``app`` when imported (one per command family).
COMMAND_MODULES: tuple[str, ...] = (
    "mlauvv.cli.plugins_cmd",
    "mlauvv.cli.lut_cmd",
    "mlauvv.cli.flight_cmd",
    "mlauvv.cli.flight_import_cmd",
    "mlauvv.cli.flight_render_cmd",
    "mlauvv.cli.evaluate_cmd",
    "mlauvv.cli.select_cmd",
    "mlauvv.cli.train_cmd",
    "mlauvv.cli.land_cmd",
    "mlauvv.cli.replay_cmd",
    "mlauvv.cli.fly_cmd",
    "mlauvv.cli.export_cmd",
    "mlauvv.cli.report_cmd",
    "mlauvv.cli.demo_cmd",
)

EXIT_ERROR = 2


def _load_commands() -> None:
    for mod in COMMAND_MODULES:
        importlib.import_module(mod)


def _format_warning(message, category, filename, lineno, line=None) -> str:
    """mlauvv's own warnings as one ``warning: ...`` line, without Python's source location."""
    if getattr(category, "__module__", "").startswith("mlauvv"):
        return f"warning: {message}\n"
    return _python_formatwarning(message, category, filename, lineno, line)


_python_formatwarning = warnings.formatwarning


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the CLI, turning :class:`MlauvvError` into one line and exit code 2."""
    saved, warnings.formatwarning = warnings.formatwarning, _format_warning
    try:
        return _run(argv)
    finally:
        warnings.formatwarning = saved


def _run(argv: list[str] | None) -> int:
    from mlauvv.framework.core.safeio import Interrupted, Terminated, kept, terminate_cleanly

    kept.clear()
    try:
        with terminate_cleanly():
            _load_commands()
            app(args=argv, prog_name="mlauvv", standalone_mode=False)
    except Interrupted as exc:
        err_console.print(f"[bold yellow]{escape(str(exc))}[/]", highlight=False, soft_wrap=True)
        return exc.exit_code
    except MlauvvError as exc:
        err_console.print(
            f"[bold red]error:[/] {escape(str(exc))}", highlight=False, soft_wrap=True
        )
        return EXIT_ERROR
    except OSError as exc:
        # A path the OS refuses (a folder where a file should be, no permission, disk full):
        # name the path, no traceback. Messages of mlauvv's own checks come as MlauvvError.
        err_console.print(
            f"[bold red]error:[/] {escape(_os_error_line(exc))}", highlight=False, soft_wrap=True
        )
        return EXIT_ERROR
    except typer.Exit as exc:
        return exc.exit_code
    except SystemExit as exc:  # typer's --show-completion / --install-completion exit this way
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except (typer.Abort, KeyboardInterrupt, Terminated) as exc:
        # A second signal, or one outside a frame loop: open outputs were closed by their
        # context managers on the way out; the temporary files of unfinished ones are gone.
        what = ", ".join(map(str, kept)) or "nothing"
        err_console.print(
            f"interrupted: stopped at once; kept (readable up to the last complete frame): "
            f"{escape(what)}; unfinished outputs were not written",
            highlight=False,
            soft_wrap=True,
        )
        return 143 if isinstance(exc, Terminated) else 130
    except Exception as exc:
        # Usage errors of the (possibly vendored) click: they know how to show themselves.
        show, code = getattr(exc, "show", None), getattr(exc, "exit_code", None)
        if callable(show) and isinstance(code, int):
            fmt = getattr(exc, "format_message", None)
            if not callable(fmt):
                show()
                return code
            # One line, like every other refusal: what was wrong and where to read more.
            ctx = getattr(exc, "ctx", None)
            path = getattr(ctx, "command_path", "") if ctx is not None else ""
            hint = f" (see '{path} --help')" if path else ""
            msg = " ".join(str(fmt()).split())
            if not msg:  # no arguments: the help was printed, nothing was wrong
                return code
            err_console.print(
                f"[bold red]error:[/] {escape(msg)}{escape(hint)}", highlight=False, soft_wrap=True
            )
            return code
        raise
    return 0


def _os_error_line(exc: OSError) -> str:
    what = exc.strerror or str(exc)
    if exc.filename is None:
        return what
    if exc.filename2 is not None:
        return f"{exc.filename} -> {exc.filename2}: {what}"
    return f"{exc.filename}: {what}"


def run() -> None:  # pragma: no cover - console-script shim
    sys.exit(main())
