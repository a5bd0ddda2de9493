"""Registries: one per space, filled through the same pluggy hook for built-in and third-party plugins."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from mlauvv.errors import ConfigError, PluginError, UnknownPluginError
from mlauvv.framework.core.hookspecs import hookimpl
from mlauvv.framework.core.registry import SPACES, build_registries, registries
from mlauvv.framework.evaluation.pipeline import Pipeline, PipelineSpec

REPO = Path(__file__).resolve().parents[1]

EXPECTED_SPACES = {
    "filters",
    "edges",
    "matchers",
    "vo",
    "landing",
    "features",
    "selectors",
    "fusers",
    "flights",
}


def test_there_is_one_registry_per_space_of_rices_model():
    regs = build_registries(load_entrypoints=False)
    assert set(regs.spaces()) == EXPECTED_SPACES == set(SPACES)


def test_builtin_filters_and_edges_are_registered_as_builtin():
    regs = registries()
    assert {"none", "average", "gauss", "median"} <= set(regs.filters)
    assert {"sobel", "canny"} <= set(regs.edges)
    assert regs.filters["gauss"].builtin and regs.filters["gauss"].description


def test_unknown_name_lists_the_valid_ones():
    regs = registries()
    with pytest.raises(UnknownPluginError) as err:
        regs.filters["bilateral"]
    msg = str(err.value)
    assert "bilateral" in msg and "gauss" in msg and "median" in msg


def test_unknown_space_lists_the_spaces():
    with pytest.raises(UnknownPluginError, match="unknown space 'colour'.*filters"):
        registries().get("colour")


def test_a_name_is_defined_once():
    class Dup:
        @hookimpl
        def mlauvv_register(self, registrar):
            registrar.add("filters", "gauss", type("G", (), {"apply": lambda s, x: x}), "again")

    with pytest.raises(PluginError, match="'gauss' is registered twice"):
        build_registries(load_entrypoints=False, extra_plugins=[("dup", Dup())])


def test_a_plugin_class_without_its_role_method_is_refused():
    class NoApply:
        def run(self, image):
            return image

    class Bad:
        @hookimpl
        def mlauvv_register(self, registrar):
            registrar.add("filters", "broken", NoApply, "lacks apply")

    with pytest.raises(PluginError, match="broken.*lacks the role method 'apply'"):
        build_registries(load_entrypoints=False, extra_plugins=[("bad", Bad())])


def test_a_factory_returning_an_object_without_its_role_method_is_refused_on_create():
    class Sneaky:
        @hookimpl
        def mlauvv_register(self, registrar):
            registrar.add("edges", "sneaky", lambda: object(), "returns a bare object")

    regs = build_registries(load_entrypoints=False, extra_plugins=[("sneaky", Sneaky())])
    with pytest.raises(PluginError, match="sneaky.*lacks the role method 'extract'"):
        regs.edges.create("sneaky")


def test_bad_parameters_name_the_plugin():
    with pytest.raises(ConfigError, match="filters plugin 'gauss': bad parameters"):
        registries().filters.create("gauss", radius=3)


def test_registry_is_a_read_only_mapping():
    reg = registries().filters
    assert "gauss" in reg and list(reg) == sorted(reg)
    with pytest.raises(TypeError):
        reg["x"] = None  # type: ignore[index]


@pytest.mark.parametrize(
    "spec", ["gauss+canny", "gauss+canny+ncc+x", "", "gauss++ncc", "+canny+ncc"]
)
def test_malformed_pipeline_specs_are_refused(spec):
    with pytest.raises(ConfigError, match="filter\\+edge\\+matcher"):
        PipelineSpec.parse(spec)


def test_pipeline_spec_round_trips_and_names_unknown_parts():
    assert str(PipelineSpec.parse(" gauss + canny + ncc ")) == "gauss+canny+ncc"
    with pytest.raises(UnknownPluginError, match="unknown edges plugin 'prewitt'"):
        PipelineSpec.parse("gauss+prewitt+ncc").validate()


# --- a third-party plugin distribution, found through the real entry-point machinery -------------

EXAMPLE = REPO / "examples" / "laplace_plugin"


@pytest.fixture
def third_party_site(tmp_path: Path, monkeypatch) -> Path:
    """The README's example plugin (examples/laplace_plugin) laid out as pip installs it.

    A site directory with the package and a ``.dist-info`` holding the entry points declared in
    the example's pyproject.toml: the same files an install writes, found by the same
    importlib.metadata machinery, without modifying the test environment.
    """
    import shutil
    import tomllib

    meta = tomllib.loads((EXAMPLE / "pyproject.toml").read_text())["project"]
    site = tmp_path / "site"
    shutil.copytree(EXAMPLE / "mlauvv_laplace", site / "mlauvv_laplace")
    dist = site / f"{meta['name'].replace('-', '_')}-{meta['version']}.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text(
        f"Metadata-Version: 2.1\nName: {meta['name']}\nVersion: {meta['version']}\n"
    )
    eps = "".join(f"{k} = {v}\n" for k, v in meta["entry-points"]["mlauvv"].items())
    (dist / "entry_points.txt").write_text("[mlauvv]\n" + eps)
    monkeypatch.syspath_prepend(str(site))
    return site


def test_a_third_party_entry_point_plugin_is_registered_with_its_origin(third_party_site):
    regs = build_registries()
    info = regs.edges["laplace"]
    assert not info.builtin
    assert "mlauvv-laplace" in info.origin
    edges = regs.edges.create("laplace").extract(
        np.tile(np.arange(64, dtype=np.uint8) * 4, (32, 1))
    )
    assert edges.dtype == np.uint8 and edges.shape == (32, 64)


def test_a_third_party_plugin_is_listed_by_the_cli_and_used_in_a_pipeline(third_party_site):
    regs = build_registries()
    pipe = Pipeline.from_spec("gauss+laplace+ncc", regs)
    assert type(pipe.edge).__name__ == "LaplaceEdges"
    out = subprocess.run(
        [
            sys.executable,
            "-c",
            "import sys; from mlauvv.cli import main; sys.exit(main(['plugins', 'edges']))",
        ],
        env={"PYTHONPATH": str(third_party_site), "COLUMNS": "200", "PATH": ""},
        capture_output=True,
        text=True,
        check=False,
    )
    assert out.returncode == 0, out.stderr
    assert "laplace" in out.stdout and "mlauvv-laplace" in out.stdout
    assert "canny" in out.stdout and "built-in" in out.stdout


def test_a_third_party_plugin_that_fails_while_registering_is_named(tmp_path, monkeypatch):
    site = tmp_path / "site"
    (site / "brokenplug").mkdir(parents=True)
    (site / "brokenplug" / "__init__.py").write_text(
        textwrap.dedent(
            """
            from mlauvv import hookimpl
            @hookimpl
            def mlauvv_register(registrar):
                raise RuntimeError("boom")
            """
        )
    )
    dist = site / "brokenplug-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: brokenplug\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[mlauvv]\nbroken = brokenplug\n")
    monkeypatch.syspath_prepend(str(site))
    with pytest.raises(PluginError, match="brokenplug.*failed while registering.*boom"):
        build_registries()
