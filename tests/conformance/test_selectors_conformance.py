"""Every registered selector, built-in or third-party, through the shipped conformance kit
(:mod:`mlauvv.testing`, checks in ``mlauvv/testing/checks_*.py``)."""

from __future__ import annotations

from mlauvv.framework.core.registry import registries
from mlauvv.testing import parametrize_with_checks


def test_the_builtin_selectors_are_registered():
    assert {"mlp", "bayes-net", "single-best", "oracle", "random"} <= set(
        registries().selectors.names()
    )


@parametrize_with_checks("selectors")
def test_selectors_conformance(check):
    check()
