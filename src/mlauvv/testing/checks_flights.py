"""Checks of the ``flights`` space: readers of flight sources, pose logs, landing sequences."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

from mlauvv.testing._base import Context, check, expect

# Specs no reader should choke on: ``accepts`` answers, it does not read or raise.
ODD_SPECS = ("", "synthetic:", "no-such-scheme:1", "/no/such/folder", "a b;c", "../x.csv")


@check("flights")
def check_reader_accepts_answers_a_bool(ctx: Context) -> None:
    reader = ctx.make()
    for spec in ODD_SPECS:
        answer = reader.accepts(spec)
        expect(isinstance(answer, bool), f"accepts({spec!r}) gave {answer!r}, not a bool")
        expect(isinstance(reader.accepts(Path(spec or ".")), bool), f"accepts(Path({spec!r}))")


@check("flights", role="read_poses")
def check_pose_reader_has_suffixes_and_refuses_what_it_cannot_read(ctx: Context) -> None:
    reader = ctx.make()
    suffixes = tuple(reader.suffixes)
    expect(suffixes and all(s.startswith(".") for s in suffixes), f"suffixes {suffixes!r}")
    with tempfile.TemporaryDirectory() as tmp:
        junk = Path(tmp) / f"junk{suffixes[0]}"
        junk.write_bytes(b"\x00\x01 not a pose log \xff")
        expect(reader.accepts(junk) is False, f"accepts a junk {suffixes[0]} file")


@check("flights")
def check_reader_params_are_json(ctx: Context) -> None:
    json.dumps(ctx.make().get_params())
