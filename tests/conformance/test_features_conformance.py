"""Every registered feature extractor, built-in or third-party, through the shipped conformance kit
(:mod:`mlauvv.testing`, checks in ``mlauvv/testing/checks_*.py``)."""

from __future__ import annotations

from mlauvv.framework.core.registry import registries
from mlauvv.testing import parametrize_with_checks


def test_the_builtin_features_are_registered():
    assert {"stats8", "hist", "moments"} <= set(registries().features.names())


@parametrize_with_checks("features")
def test_features_conformance(check):
    check()
