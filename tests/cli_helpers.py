"""Shared expectation of the CLI's bad-input contract, for the tests that check it."""

from __future__ import annotations

from collections.abc import Sequence

from mlauvv.cli import main


def one_error_line(capsys, argv: Sequence[object]) -> str:
    """Run the CLI expecting failure: exit 2, one ``error:`` line on stderr, no traceback;
    that line."""
    capsys.readouterr()
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    assert code == 2, out
    assert "Traceback" not in out.err + out.out
    lines = out.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), out.err
    return lines[0]
