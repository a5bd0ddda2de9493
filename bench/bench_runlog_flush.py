"""File-size cost of ending an MCAP chunk after every frame (what a SIGKILL can lose).

Flies one synthetic flight once and records it three times from the same steps: chunks of
256 KiB only (``flush_every=0``), a chunk per frame (the default, a kill loses at most the frame
being written) and a chunk per 4 frames. Prints sizes and ratios to the 256 KiB file.

    PYTHONPATH=src python bench/bench_runlog_flush.py [synthetic:1:small:40]
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

from mlauvv.datasets.flightsource import parse_flight_source
from mlauvv.framework.navigation.fly import FlyConfig, make_navigator
from mlauvv.framework.navigation.navigator import FixedChooser
from mlauvv.framework.runlog.writer import RunWriter, run_metadata


def main(spec: str = "synthetic:1:small:40") -> None:
    flight = parse_flight_source(spec).open()
    nav = make_navigator(FixedChooser("none+canny+ncc"), FlyConfig(particles=200))
    frames = list(flight)
    steps = list(nav.run(frames, reference=flight.reference, rng=np.random.default_rng(0)))
    md = run_metadata(nav, flight, seed=0)
    sizes = {}
    with tempfile.TemporaryDirectory() as tmp:
        for every in (0, 1, 4):
            p = Path(tmp) / f"run{every}.mcap"
            with RunWriter(p, metadata=md, flush_every=every) as w:
                for i, (f, s) in enumerate(zip(frames, steps, strict=True)):
                    w.write_step(i, f, s, fuser=nav.fuser, start=nav.start_ if i == 0 else None)
            sizes[every] = p.stat().st_size
    base = sizes[0]
    print(f"{spec}: {len(steps)} frames with camera images")
    for every, label in ((0, "256 KiB chunks"), (1, "a chunk per frame"), (4, "a chunk per 4")):
        print(f"  {label:<18} {sizes[every]:>9} bytes  x{sizes[every] / base:.3f}")


if __name__ == "__main__":
    main(*sys.argv[1:])
