"""Picklable descriptions of where a flight comes from, so that worker processes can re-open it.

A :class:`~mlauvv.framework.core.types.Flight` holds a loader closure and is not meant to travel
between processes; a *flight source* is a small frozen dataclass that does (local process pools
and Dask pickle it internally to ship tasks; no user ever loads such a pickle). Workers use the
re-opened flight only for its pixel loader and reference: the frame records themselves travel
with each task, so labels or priors edited in the calling process are kept.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

from mlauvv.errors import ConfigError
from mlauvv.framework.core.registry import Registries, registries
from mlauvv.framework.core.types import Flight


@runtime_checkable
class FlightSource(Protocol):
    """Anything with a stable ``key`` and an ``open()`` that builds the same flight anywhere."""

    @property
    def key(self) -> str: ...

    def open(self) -> Flight: ...


@dataclass(frozen=True)
class FolderFlightSource:
    """A flight folder (or its ``flight.toml``) on a path every worker can read."""

    path: str

    @property
    def key(self) -> str:
        return f"folder:{Path(self.path).resolve()}"

    def open(self) -> Flight:
        from mlauvv.datasets import load_flight

        return load_flight(self.path)


@dataclass(frozen=True)
class SyntheticFlightSource:
    """The deterministic synthetic flight of ``seed`` (``n_frames`` None: the preset's default)."""

    seed: int
    preset: str = "default"
    n_frames: int | None = None

    @property
    def key(self) -> str:
        return f"synthetic:{self.seed}:{self.preset}:{self.n_frames}"

    def open(self) -> Flight:
        from mlauvv.datasets.synthetic import render_flight

        kwargs: dict[str, Any] = {"seed": self.seed, "preset": self.preset}
        if self.n_frames is not None:
            kwargs["n_frames"] = self.n_frames
        return render_flight(**kwargs)


@dataclass(frozen=True)
class FactoryFlightSource:
    """``factory()`` builds the flight; it must be picklable (a module-level function/partial)."""

    factory: Callable[[], Flight] = field(compare=False)
    name: str = "factory"

    @property
    def key(self) -> str:
        return f"factory:{self.name}"

    def open(self) -> Flight:
        return self.factory()


@dataclass(frozen=True)
class OvermapFlightSource:
    """A flight rendered over orthophoto ``world`` with ``reference`` as its map (see
    :mod:`mlauvv.datasets.overmap`); ``options`` are ``(name, value)`` pairs of its config."""

    world: str
    reference: str
    seed: int = 0
    options: tuple[tuple[str, Any], ...] = ()

    @property
    def key(self) -> str:
        opts = ":".join(f"{k}={v}" for k, v in self.options)
        return f"overmap:{Path(self.world).resolve()}:{Path(self.reference).resolve()}:{self.seed}:{opts}"

    def open(self) -> Flight:
        from mlauvv.datasets.overmap import render_overmap

        return render_overmap(self.world, self.reference, seed=self.seed, **dict(self.options))


def parse_overmap_source(text: str) -> OvermapFlightSource:
    """``overmap:WORLD:REFERENCE[:seed=S][:NAME=VALUE...]`` (NAME: an ``OvermapConfig`` field,
    ``frames`` for ``n_frames``, or ``gsd``; tuples as ``lo,hi``)."""
    from mlauvv.datasets.overmap import option_value

    parts = text.split(":")[1:]
    form = "overmap:WORLD:REFERENCE[:seed=S][:NAME=VALUE...]"
    if len(parts) < 2 or not parts[0] or not parts[1]:
        raise ConfigError(f"flight {text!r}: expected {form}")
    seed, options = 0, []
    for item in parts[2:]:
        name, eq, value = item.partition("=")
        if not eq or not name:
            raise ConfigError(f"flight {text!r}: {item!r} is not NAME=VALUE (form {form})")
        name = {"frames": "n_frames"}.get(name.strip(), name.strip())
        if name == "seed":
            try:
                seed = int(value)
            except ValueError:
                raise ConfigError(
                    f"flight {text!r}: seed must be an integer, got {value!r}"
                ) from None
            continue
        options.append((name, option_value(name, value.strip())))
    return OvermapFlightSource(parts[0], parts[1], seed, tuple(options))


def parse_flight_source(text: str, *, regs: Registries | None = None) -> FlightSource:
    """The source of a flight spec: ``synthetic:SEED[:PRESET[:N_FRAMES]]``, a flight folder
    path, or whatever a ``flights`` plugin with a ``source`` method accepts (the first reader
    that accepts ``text`` wins: plugins first, the folder reader last)."""
    for reader in (regs or registries()).flights.providers("source"):
        if reader.accepts(text):
            return reader.source(text)
    raise ConfigError(f"flight {text!r}: no flight reader accepts it")


def source_of(flight: Flight) -> FlightSource | None:
    """A source that re-opens ``flight`` in another process, when its metadata tells one."""
    src = flight.metadata.get("flight_source")
    if isinstance(src, FlightSource):
        return src
    manifest = flight.metadata.get("manifest")
    if isinstance(manifest, str) and Path(manifest).is_file():
        return FolderFlightSource(manifest)
    return None
