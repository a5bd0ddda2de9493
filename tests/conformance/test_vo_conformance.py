"""Every registered VO estimator, built-in or third-party, through the shipped conformance kit
(:mod:`mlauvv.testing`, checks in ``mlauvv/testing/checks_*.py``)."""

from __future__ import annotations

from mlauvv.framework.core.registry import registries
from mlauvv.testing import parametrize_with_checks


def test_the_builtin_vo_are_registered():
    assert {"orb", "sift", "klt"} <= set(registries().vo.names())


@parametrize_with_checks("vo")
def test_vo_conformance(check):
    check()
