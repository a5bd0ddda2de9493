"""Every registered reader of the ``flights`` space, built-in or third-party, through the
shipped conformance kit (:mod:`mlauvv.testing`, checks in ``mlauvv/testing/checks_flights.py``)."""

from __future__ import annotations

from mlauvv.framework.core.registry import registries
from mlauvv.testing import parametrize_with_checks


def test_the_builtin_flights_are_registered():
    names = set(registries().flights.names())
    assert {"synthetic", "folder", "gps-csv", "synthetic-descent", "motion-stereo"} <= names


@parametrize_with_checks("flights")
def test_flights_conformance(check):
    check()
