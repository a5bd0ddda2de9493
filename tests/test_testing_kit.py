"""The shipped conformance kit tells a conforming plugin from a broken one, and names why."""

from __future__ import annotations

import numpy as np
import pytest

from mlauvv import Algorithm, MlauvvError, as_gray, build_registries, hookimpl
from mlauvv.errors import UnknownPluginError
from mlauvv.testing import ConformanceError, check_plugin, plugin_checks


class ThresholdEdges(Algorithm):
    """Gray above ``level`` (conforms)."""

    def __init__(self, *, level: int = 128):
        self.level = level

    def extract(self, image: np.ndarray) -> np.ndarray:
        return (as_gray(image, name=f"edges {self.name!r} input") > self.level).astype(np.uint8)


class FloatEdges(ThresholdEdges):
    """Returns float64 and takes anything (breaks the dtype and bad-input checks)."""

    def extract(self, image):
        return np.asarray(image, dtype=np.float64)[..., 0] if np.ndim(image) == 3 else image * 1.0


class _Plugin:
    @hookimpl
    def mlauvv_register(self, registrar):
        registrar.add("edges", "threshold", ThresholdEdges)
        registrar.add("edges", "float", FloatEdges)


@pytest.fixture(scope="module")
def regs():
    return build_registries(load_entrypoints=False, extra_plugins=[("kit-test", _Plugin())])


def test_a_conforming_plugin_passes_every_check(regs):
    outcome = check_plugin("edges", "threshold", regs=regs)
    assert outcome and set(outcome.values()) == {"passed"}


def test_a_broken_plugin_fails_naming_the_checks(regs):
    with pytest.raises(ConformanceError) as info:
        check_plugin("edges", "float", regs=regs)
    msg = str(info.value)
    assert "'float'" in msg and "check_edges_dtype_and_shape" in msg
    assert "check_edges_bad_input_is_input_error" in msg
    assert isinstance(info.value, MlauvvError)


def test_an_unknown_plugin_is_refused_listing_the_names(regs):
    with pytest.raises(UnknownPluginError, match="threshold"):
        check_plugin("edges", "nope", regs=regs)


def test_the_registry_names_the_plugin(regs):
    assert regs.edges.create("threshold").name == "threshold"


def test_landing_checks_follow_the_role_methods():
    ids = [c.id for c in plugin_checks([("landing", "knn"), ("landing", "zncc")])]
    assert any(i.startswith("landing:knn:check_track") for i in ids)
    assert not any(i.startswith("landing:knn:check_estimate") for i in ids)
    assert any(i.startswith("landing:zncc:check_estimate") for i in ids)
