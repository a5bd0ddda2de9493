"""The plugin's own tests: mlauvv's shipped conformance kit, run on the installed plugin."""

from mlauvv import registries
from mlauvv.testing import check_plugin, parametrize_with_checks


def test_laplace_is_registered_from_its_entry_point():
    info = registries().edges["laplace"]
    assert not info.builtin and "mlauvv-laplace" in info.origin


def test_laplace_passes_the_edges_checks():
    outcome = check_plugin("edges", "laplace")
    assert set(outcome.values()) == {"passed"}


@parametrize_with_checks([("edges", "laplace")])
def test_each_check(check):
    check()
