"""Several flights' selection data as one training set, and validation splits by flight.

Frames of one flight are correlated (neighbours see the same ground), so a validation frame
whose neighbours were trained on says little about a new flight: every split here holds out
whole flights.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from mlauvv.errors import ConfigError, DataError
from mlauvv.selectors.targets import SelectionData


def concat_flights(
    datas: Sequence[SelectionData], names: Sequence[str]
) -> tuple[SelectionData, np.ndarray]:
    """The flights' frames stacked, and each frame's flight name (the groups of a split).

    Pipelines and feature names must agree. One penalty for an invalid fix (the largest of the
    flights' own) is charged in all of them, so the same failure costs the same everywhere.
    """
    if not datas or len(datas) != len(names):
        raise DataError("several flights: need at least one flight, each with a name")
    first, first_name = datas[0], names[0]
    for d, nm in zip(datas, names, strict=True):
        if tuple(d.pipelines) != tuple(first.pipelines):
            raise DataError(
                f"flight {nm}: candidate pipelines {list(d.pipelines)} differ from "
                f"{list(first.pipelines)} of flight {first_name}; evaluate all flights with "
                "the same pipelines"
            )
        if d.X is None or tuple(d.feature_names) != tuple(first.feature_names):
            raise DataError(
                f"flight {nm}: features missing or named differently from flight {first_name}"
            )
    # recost() resolves a None penalty to the flight's worst error; resolve it here the same way.
    own = [d.recost(d.criteria).criteria.invalid_error_m for d in datas]
    pen = max(float(p) for p in own if p is not None)
    datas = [d.recost(replace(d.criteria, invalid_error_m=pen)) for d in datas]

    def cat(attr: str) -> np.ndarray:
        return np.concatenate([getattr(d, attr) for d in datas])

    first = datas[0]
    data = replace(
        first,
        frames=cat("frames"),
        frame_names=cat("frame_names"),
        labels=cat("labels"),
        error=cat("error"),
        runtime=cat("runtime"),
        valid=cat("valid"),
        cost=cat("cost"),
        error_filled=cat("error_filled"),
        X=cat("X"),
    )
    groups = np.concatenate(
        [np.full(len(d), nm, dtype=object) for d, nm in zip(datas, names, strict=True)]
    )
    return data, groups


def split_flights(
    groups: np.ndarray, *, val: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """``(train_idx, val_idx)``: ``val`` of the flights held out whole (at least one, not all)."""
    if not 0 < val < 1:
        raise ConfigError(f"split: need 0 < val < 1, got val={val}")
    names = np.array(sorted(set(groups.tolist())), dtype=object)
    if names.size < 2:
        raise DataError(f"split by flight: need at least 2 flights, got {names.size}")
    n_val = int(min(names.size - 1, max(1, round(val * names.size))))
    held = set(rng.permutation(names)[:n_val].tolist())
    is_val = np.array([g in held for g in groups])
    return np.flatnonzero(~is_val), np.flatnonzero(is_val)
