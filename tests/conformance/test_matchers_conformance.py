"""Every registered matcher, built-in or third-party, through the shipped conformance kit
(:mod:`mlauvv.testing`, checks in ``mlauvv/testing/checks_*.py``)."""

from __future__ import annotations

from mlauvv.framework.core.registry import registries
from mlauvv.testing import parametrize_with_checks


def test_the_builtin_matchers_are_registered():
    assert {"ncc", "phase"} <= set(registries().matchers.names())


@parametrize_with_checks("matchers")
def test_matchers_conformance(check):
    check()
