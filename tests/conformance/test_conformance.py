"""Every registered plugin, built-in or third-party, through the shipped conformance kit
(:mod:`mlauvv.testing`; the checks live in ``mlauvv/testing/checks_*.py``)."""

from __future__ import annotations

import pytest

from mlauvv.framework.core.registry import registries
from mlauvv.testing import parametrize_with_checks

BUILTINS = {
    "filters": {"none", "average", "gauss", "median"},
    "edges": {"none", "sobel", "canny", "mlp", "mlp-lut", "mlp-fpga"},
    "matchers": {"ncc", "phase", "gradorient", "sift", "orb"},
    "vo": {"orb", "sift", "klt"},
    "features": {"stats8", "hist", "moments", "lock"},
    "selectors": {
        "mlp",
        "bayes-net",
        "single-best",
        "oracle",
        "random",
        "pairwise-rf",
        "regression-rf",
        "knn",
        "lock-rf",
        "auto",
    },
    "fusers": {"nextpf", "pf-gauss", "kalman", "vo-only"},
    "landing": {"zncc", "sgbm", "safe-area", "knn"},
    "flights": {"synthetic", "folder", "gps-csv", "synthetic-descent", "motion-stereo"},
}


@pytest.mark.parametrize("space", sorted(BUILTINS))
def test_the_builtins_are_registered(space):
    assert BUILTINS[space] <= set(registries().get(space).names())


@parametrize_with_checks()
def test_conformance(check):
    check()
