"""Every registered fuser, built-in or third-party, through the shipped conformance kit
(:mod:`mlauvv.testing`, checks in ``mlauvv/testing/checks_*.py``)."""

from __future__ import annotations

from mlauvv.framework.core.registry import registries
from mlauvv.testing import parametrize_with_checks


def test_the_builtin_fusers_are_registered():
    assert {"nextpf", "pf-gauss", "kalman", "vo-only"} <= set(registries().fusers.names())


@parametrize_with_checks("fusers")
def test_fusers_conformance(check):
    check()
