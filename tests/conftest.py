"""Shared fixtures. Real-data tests use ``data_dir``: ``$MLAUVV_DATA`` or ``../shared/data``."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]

# CLI output is checked as text: a wide console keeps rich from wrapping long paths mid-phrase
# (the consoles are created when mlauvv.cli is first imported, after this file).
os.environ.setdefault("COLUMNS", "250")


def find_data_dir() -> Path | None:
    """The real-data directory, or None when it is not on this machine."""
    env = os.environ.get("MLAUVV_DATA")
    candidates = [Path(env)] if env else []
    candidates.append(REPO_ROOT.parent / "shared" / "data")
    for cand in candidates:
        if cand.is_dir():
            return cand
    return None


@pytest.fixture(scope="session")
def data_dir() -> Path:
    """The real-data directory; skips the test with the reason when it is absent."""
    found = find_data_dir()
    if found is None:
        pytest.skip("real data not found: set MLAUVV_DATA or place it in ../shared/data")
    return found


@pytest.fixture
def rng():
    import numpy as np

    return np.random.default_rng(12345)


def pytest_addoption(parser):
    # The fuzz suite (tests/fuzz) runs a short budget by default (CI); a longer campaign:
    # ``pytest tests/fuzz --fuzz-examples 2000`` or MLAUVV_FUZZ_EXAMPLES=2000.
    parser.addoption(
        "--fuzz-examples",
        type=int,
        default=int(os.environ.get("MLAUVV_FUZZ_EXAMPLES", "0") or 0),
        help="hypothesis examples per fuzz test (default: the short CI budget)",
    )
