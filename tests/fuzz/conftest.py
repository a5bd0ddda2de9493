"""Fuzzing the readers (issue #14, item 6): the only allowed outcomes are a valid result or the
project's own error (one line, naming its culprit). Every other exception fails the test.

Budget: ``SHORT`` examples per test by default (the whole suite in well under a minute, for CI);
``--fuzz-examples N`` or ``MLAUVV_FUZZ_EXAMPLES=N`` for a longer campaign. The counts of inputs
tried, accepted and refused are printed at the end of the run.
"""

from __future__ import annotations

import warnings
from collections import Counter
from collections.abc import Callable
from typing import Any

import pytest
from hypothesis import HealthCheck, settings

from mlauvv.errors import MlauvvError

SHORT = 30
STATS: Counter = Counter()


@pytest.fixture(scope="session")
def fuzz_settings(request) -> settings:
    n = request.config.getoption("--fuzz-examples") or SHORT
    return settings(
        max_examples=n,
        deadline=None,
        derandomize=n == SHORT,  # the CI budget is reproducible; a campaign explores
        suppress_health_check=[
            HealthCheck.function_scoped_fixture,
            HealthCheck.too_slow,
            HealthCheck.data_too_large,
        ],
        database=None,
    )


def outcome(reader: str, fn: Callable[[], Any]) -> str:
    """Run ``fn``: ``"valid"`` or ``"refused"`` (an MlauvvError in one line); else it raises."""
    STATS[f"{reader}: tried"] += 1
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # warnings are allowed answers (a truncated run...)
            fn()
    except MlauvvError as exc:
        text = str(exc)
        assert text and "\n" not in text.strip(), f"{reader}: not one line: {text!r}"
        STATS[f"{reader}: refused"] += 1
        return "refused"
    STATS[f"{reader}: valid"] += 1
    return "valid"


def pytest_terminal_summary(terminalreporter):
    if not STATS:
        return
    readers = sorted({k.split(": ")[0] for k in STATS})
    terminalreporter.write_sep("-", "fuzz: inputs tried / valid / refused with one line")
    total = Counter()
    for r in readers:
        t, v, f = (STATS[f"{r}: {k}"] for k in ("tried", "valid", "refused"))
        total.update(tried=t, valid=v, refused=f)
        terminalreporter.write_line(f"{r:<14} {t:>6} {v:>6} {f:>6}")
    terminalreporter.write_line(
        f"{'all':<14} {total['tried']:>6} {total['valid']:>6} {total['refused']:>6}  "
        f"(tracebacks: {total['tried'] - total['valid'] - total['refused']})"
    )
