"""A third-party plugin adds a flight format through the ``flights`` space, without editing
mlauvv: a flight-source scheme and a pose-log format, asked before the built-in fallbacks."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mlauvv import Algorithm, build_registries, hookimpl
from mlauvv.datasets.flightsource import (
    FolderFlightSource,
    SyntheticFlightSource,
    parse_flight_source,
)
from mlauvv.datasets.sources import SourcePose, find_pose_source
from mlauvv.errors import ConfigError
from mlauvv.framework.core import registry
from mlauvv.testing import check_plugin


class TinyFlights(Algorithm):
    """``tiny:SEED``: a three-frame small synthetic flight."""

    def accepts(self, spec):
        return isinstance(spec, str) and spec.startswith("tiny:")

    def source(self, spec):
        return SyntheticFlightSource(seed=int(spec.split(":")[1]), preset="small", n_frames=3)


class JsonPoses(Algorithm):
    """A JSON list of ``{"file", "easting", "northing", "epsg"}`` objects."""

    suffixes = (".json",)

    def accepts(self, spec):
        p = Path(spec)
        if p.suffix != ".json" or not p.is_file():
            return False
        try:
            return isinstance(json.loads(p.read_text()), list)
        except (ValueError, UnicodeDecodeError):
            return False

    def read_poses(self, path):
        rows = [
            SourcePose(file=d["file"], where=f"{Path(path).name} item {i}", easting=d["easting"],
                       northing=d["northing"], epsg=d["epsg"])
            for i, d in enumerate(json.loads(Path(path).read_text()))
        ]  # fmt: skip
        return rows, "JSON easting/northing"


class _Plugin:
    @hookimpl
    def mlauvv_register(self, registrar):
        registrar.add("flights", "tiny", TinyFlights)
        registrar.add("flights", "json-poses", JsonPoses)


@pytest.fixture
def regs(monkeypatch):
    regs = build_registries(load_entrypoints=False, extra_plugins=[("json-poses", _Plugin())])
    monkeypatch.setattr(registry, "_default", regs)
    return regs


def test_a_plugin_scheme_resolves_and_the_builtins_still_do(regs):
    assert parse_flight_source("tiny:4") == SyntheticFlightSource(4, "small", 3)
    assert parse_flight_source("synthetic:7:city:40") == SyntheticFlightSource(7, "city", 40)
    assert parse_flight_source("/data/f1") == FolderFlightSource("/data/f1")
    assert len(parse_flight_source("tiny:1").open()) == 3
    with pytest.raises(ConfigError, match="synthetic:SEED"):
        parse_flight_source("synthetic:x")


def test_without_the_plugin_its_scheme_is_a_folder_path():
    regs = build_registries(load_entrypoints=False)
    assert parse_flight_source("tiny:4", regs=regs) == FolderFlightSource("tiny:4")


def test_a_plugin_pose_format_is_found_in_a_folder_being_imported(regs, tmp_path):
    frames = [tmp_path / f"img{i}.jpg" for i in range(3)]
    log = [{"file": p.name, "easting": 500.0 + i, "northing": 10.0, "epsg": "EPSG:32617"}
           for i, p in enumerate(frames)]  # fmt: skip
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "poses.json").write_text(json.dumps(log))
    (tmp_path / "notes.json").write_text('{"not": "a list"}')
    rows, said = find_pose_source(tmp_path, None, frames, skip=set(), warn=print)
    assert said == "sub/poses.json (JSON easting/northing)"
    assert [r.easting for r in rows] == [500.0, 501.0, 502.0]
    rows, said = find_pose_source(tmp_path, "sub/poses.json", frames, skip=set(), warn=print)
    assert said.startswith("poses.json (JSON")


def test_the_plugin_readers_pass_the_kit(regs):
    for name in ("tiny", "json-poses"):
        assert set(check_plugin("flights", name, regs=regs).values()) == {"passed"}
