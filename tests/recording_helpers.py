"""A tiny real flight flown by the navigator and recorded, for the recording and replay tests."""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

from matching_helpers import _load, make_record, map_of_pixel, textured_reference
from mlauvv.framework.core.registry import registries
from mlauvv.framework.core.types import Flight
from mlauvv.framework.navigation.navigator import FixedChooser, Navigator, NavigatorConfig, Step
from mlauvv.framework.runlog.writer import RunWriter, run_metadata

PIPELINE = "gauss+canny+ncc"


def line_flight(n_frames: int = 8, *, start_index: int = 0, crs: str | None = None) -> Flight:
    """``n_frames`` along a straight line over the textured reference (4.3 m a frame)."""
    ref = textured_reference(0)
    recs = [
        make_record(i, map_of_pixel(ref, 200 + 8 * i, 250 + 3 * i), 30.0 + i)
        for i in range(start_index, start_index + n_frames)
    ]
    return Flight(recs, functools.partial(_load, ref), ref, name="line", crs=crs or ref.crs)


def fly_and_record(
    path: Path,
    flight: Flight,
    *,
    seed: int = 3,
    fuser: str = "nextpf",
    fuser_params: dict | None = None,
    config: NavigatorConfig | None = None,
    **writer_kw,
) -> list[Step]:
    """Fly ``flight`` with the navigator, recording every step to ``path``; the steps."""
    regs = registries()
    params = {"n_particles": 200, **(fuser_params or {})}
    nav = Navigator(
        chooser=FixedChooser(PIPELINE),
        vo=regs.vo.create("orb"),
        fuser=regs.fusers.create(fuser, **params),
        config=config,
    )
    steps: list[Step] = []
    with RunWriter(path, metadata=run_metadata(nav, flight, seed=seed), **writer_kw) as w:
        for i, step in enumerate(nav.run(flight, rng=np.random.default_rng(seed))):
            w.write_step(i, flight.records[i], step, fuser=nav.fuser, start=nav.start_)
            steps.append(step)
    return steps
