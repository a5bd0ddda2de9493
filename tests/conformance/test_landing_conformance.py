"""Every registered landing plugin, built-in or third-party, through the shipped conformance kit
(:mod:`mlauvv.testing`, checks in ``mlauvv/testing/checks_*.py``)."""

from __future__ import annotations

from mlauvv.framework.core.registry import registries
from mlauvv.testing import parametrize_with_checks


def test_the_builtin_landing_are_registered():
    assert {"zncc", "sgbm", "safe-area", "knn"} <= set(registries().landing.names())


@parametrize_with_checks("landing")
def test_landing_conformance(check):
    check()
