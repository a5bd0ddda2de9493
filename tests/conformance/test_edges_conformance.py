"""Every registered edge extractor, built-in or third-party, through the shipped conformance kit
(:mod:`mlauvv.testing`, checks in ``mlauvv/testing/checks_*.py``)."""

from __future__ import annotations

from mlauvv.framework.core.registry import registries
from mlauvv.testing import parametrize_with_checks


def test_the_builtin_edges_are_registered():
    assert {"sobel", "canny", "mlp", "mlp-lut"} <= set(registries().edges.names())


@parametrize_with_checks("edges")
def test_edges_conformance(check):
    check()
