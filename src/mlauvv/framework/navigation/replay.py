"""Replaying a run log without vision: the flight log it implies, and re-fusion of its measurements."""

from __future__ import annotations

from typing import Any

import numpy as np

from mlauvv.errors import DataError, RecordingError
from mlauvv.framework.navigation.fly import FlightLog, refuse
from mlauvv.framework.runlog.reader import RunData

__all__ = ["flight_log", "refuse_run"]


def flight_log(run: RunData) -> FlightLog:
    """A :class:`~mlauvv.framework.navigation.fly.FlightLog` as ``fly`` would have kept it."""
    log = FlightLog()
    log.start = None if run.start is None else run.start.copy()
    for s in run.steps():
        log.add(s)
    return log


def refuse_run(
    run: RunData,
    *,
    fuser: str | None = None,
    params: dict[str, Any] | None = None,
    seed: int | None = None,
    gate_chi2: float | str | None = "logged",
) -> np.ndarray:
    """Fuse the logged measurements again: ``(N, 2)`` estimates.

    Defaults are the logged fuser, parameters, seed and innovation gate, which reproduce
    ``run.estimate`` exactly; ``params`` override single parameters of the logged ones (when
    ``fuser`` names another fuser, only ``params`` are used); ``gate_chi2=None`` fuses every
    fix the pipelines made, a number re-gates them against the new filter's prediction.
    """
    if len(run) == 0:
        raise DataError(f"replay {run.path}: the run has no complete frame to replay")
    if run.start is None:
        raise RecordingError(f"replay {run.path}: the run records no start position")
    name = fuser or run.fuser_name
    base = run.fuser_params if name == run.fuser_name else {}
    return refuse(
        flight_log(run),
        fuser=name,
        params={**base, **(params or {})},
        seed=run.seed if seed is None else int(seed),
        init_sigma_m=run.init_sigma_m,
        gate_chi2=run.gate_chi2 if gate_chi2 == "logged" else gate_chi2,
    )
