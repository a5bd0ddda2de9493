"""Position-error statistics of trajectories (the papers' Table 3 for a flight)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mlauvv.errors import InputError


@dataclass(frozen=True)
class ErrorStats:
    """Euclidean position errors (m) of one estimator over the frames where it had an estimate."""

    mean: float
    median: float
    max: float
    rmse: float
    count: int
    coverage: float
    """Share of the flight's frames with an estimate (CV alone has none where no fix was valid)."""

    @classmethod
    def of(cls, estimates: np.ndarray, truth: np.ndarray) -> ErrorStats:
        """Errors of ``(N, 2)`` ``estimates`` (NaN rows = no estimate) against ``(N, 2)`` ``truth``."""
        est = np.asarray(estimates, dtype=float)
        tru = np.asarray(truth, dtype=float)
        if est.shape != tru.shape or est.ndim != 2 or est.shape[1] != 2:
            raise InputError(f"error stats: shapes {est.shape} and {tru.shape} must both be (N, 2)")
        if len(est) == 0:
            raise InputError("error stats: no frames")
        ok = np.isfinite(est).all(axis=1) & np.isfinite(tru).all(axis=1)
        if not ok.any():
            nan = float("nan")
            return cls(nan, nan, nan, nan, 0, 0.0)
        err = np.linalg.norm(est[ok] - tru[ok], axis=1)
        return cls(
            mean=float(err.mean()),
            median=float(np.median(err)),
            max=float(err.max()),
            rmse=float(np.sqrt(np.mean(err**2))),
            count=int(ok.sum()),
            coverage=float(ok.sum() / len(est)),
        )


def errors(estimates: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Per-frame Euclidean errors (NaN where either is missing)."""
    return np.linalg.norm(np.asarray(estimates, float) - np.asarray(truth, float), axis=1)
