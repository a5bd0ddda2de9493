"""Every registered filter, built-in or third-party, through the shipped conformance kit
(:mod:`mlauvv.testing`, checks in ``mlauvv/testing/checks_*.py``)."""

from __future__ import annotations

from mlauvv.framework.core.registry import registries
from mlauvv.testing import parametrize_with_checks


def test_the_builtin_filters_are_registered():
    assert {"none", "average", "gauss", "median"} <= set(registries().filters.names())


@parametrize_with_checks("filters")
def test_filters_conformance(check):
    check()
