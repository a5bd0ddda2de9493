"""The built-in readers of the ``flights`` space: flight sources and pose logs.

A reader has ``accepts(spec) -> bool`` (cheap: a prefix, a suffix, a header line) and one
role method:

* ``source(spec) -> FlightSource``: a picklable description of a flight that ``open()`` s it
  (:mod:`mlauvv.datasets.flightsource`); ``mlauvv fly/evaluate/select --flight SPEC``.
* ``read_poses(path) -> (rows, description)``: the per-frame pose hints of a log file
  (:class:`~mlauvv.datasets.sources.SourcePose` rows) and a few words on what was used;
  ``suffixes`` are the file suffixes ``mlauvv flight import`` looks for under its folder.
* ``sequence(spec)``: a landing sequence for ``mlauvv land`` (see
  :mod:`mlauvv.framework.landing.readers`).

The first reader that accepts a spec wins: third-party readers first, then by ``priority``
(higher first); the folder and CSV readers have ``priority = -100`` and accept what nothing
else does. Adding a format is a class and one ``registrar.add("flights", NAME, Class)``.
"""

from __future__ import annotations

from pathlib import Path

from mlauvv.datasets.flightsource import (
    FolderFlightSource,
    OvermapFlightSource,
    SyntheticFlightSource,
    parse_overmap_source,
)
from mlauvv.datasets.sources import SourcePose, looks_like_pose_log, read_gps_csv, used_columns
from mlauvv.errors import ConfigError
from mlauvv.framework.core.base import Algorithm
from mlauvv.framework.core.hookspecs import hookimpl


class SyntheticFlights(Algorithm):
    """``synthetic:SEED[:PRESET[:N_FRAMES]]``: the deterministic synthetic flight of a seed."""

    def accepts(self, spec: str | Path) -> bool:
        return isinstance(spec, str) and spec.startswith("synthetic:")

    def source(self, spec: str) -> SyntheticFlightSource:
        parts = spec.split(":")[1:]
        if not 1 <= len(parts) <= 3 or not parts[0]:
            raise ConfigError(
                f"flight {spec!r}: expected synthetic:SEED[:PRESET[:N_FRAMES]], e.g. synthetic:0"
            )
        try:
            seed = int(parts[0])
            n = int(parts[2]) if len(parts) == 3 and parts[2] else None
        except ValueError:
            raise ConfigError(
                f"flight {spec!r}: SEED and N_FRAMES of synthetic:SEED[:PRESET[:N_FRAMES]] must "
                "be integers"
            ) from None
        if n is not None and n < 1:
            raise ConfigError(f"flight {spec!r}: N_FRAMES must be at least 1")
        preset = parts[1] if len(parts) >= 2 and parts[1] else "default"
        return SyntheticFlightSource(seed=seed, preset=preset, n_frames=n)


class OvermapFlights(Algorithm):
    """``overmap:WORLD:REFERENCE[:seed=S][:NAME=VALUE...]``: a flight rendered over orthophoto
    WORLD with REFERENCE (another date) as its map (:mod:`mlauvv.datasets.overmap`)."""

    def accepts(self, spec: str | Path) -> bool:
        return isinstance(spec, str) and spec.startswith("overmap:")

    def source(self, spec: str) -> OvermapFlightSource:
        return parse_overmap_source(spec)


class FolderFlights(Algorithm):
    """A flight folder (or its ``flight.toml``); the fallback for any other spec."""

    priority = -100

    def accepts(self, spec: str | Path) -> bool:
        return True  # whether the folder exists is told by open(), naming it

    def source(self, spec: str | Path) -> FolderFlightSource:
        return FolderFlightSource(path=str(spec))


class GpsCsvPoses(Algorithm):
    """A CSV of frame file names with UTM or latitude/longitude (common column names)."""

    priority = -100
    suffixes = (".csv",)

    def accepts(self, spec: str | Path) -> bool:
        return looks_like_pose_log(Path(spec))

    def read_poses(self, path: str | Path) -> tuple[list[SourcePose], str]:
        rows, cols = read_gps_csv(Path(path))
        return rows, f"columns {used_columns(rows, cols)}"


@hookimpl
def mlauvv_register(registrar) -> None:
    registrar.add("flights", "synthetic", SyntheticFlights, "synthetic:SEED[:PRESET[:N_FRAMES]]")
    registrar.add(
        "flights", "overmap", OvermapFlights, "overmap:WORLD:REFERENCE[:seed=S][:NAME=VALUE...]"
    )
    registrar.add("flights", "folder", FolderFlights, "a flight folder or its flight.toml")
    registrar.add("flights", "gps-csv", GpsCsvPoses, "pose log: CSV of file names and UTM/GPS")
