"""The package's layers are a contract (``[tool.importlinter]`` in pyproject.toml), kept by the
real import graph: no module imports from a layer above its own, and no sibling modules form a
circle except through type-only imports."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _lint_imports() -> list[str]:
    exe = shutil.which("lint-imports") or str(Path(sys.executable).with_name("lint-imports"))
    if not Path(exe).exists():
        pytest.skip("import-linter is not installed (pip install '.[test]')")
    return [exe, "--no-cache"]


def test_import_contracts_are_kept():
    env = {"PYTHONPATH": str(ROOT / "src"), "PATH": str(Path(sys.executable).parent)}
    proc = subprocess.run(
        _lint_imports(), cwd=ROOT, env=env, capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
    assert "0 broken" in proc.stdout


def test_contract_catches_an_upward_import(tmp_path):
    """The contract is not vacuous: a core module importing the CLI breaks it."""
    src = tmp_path / "src"
    shutil.copytree(ROOT / "src" / "mlauvv", src / "mlauvv")
    bad = src / "mlauvv" / "framework" / "core" / "metrics.py"
    bad.write_text(bad.read_text() + "\nfrom mlauvv.cli import app  # noqa\n")
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    env = {"PYTHONPATH": str(src), "PATH": str(Path(sys.executable).parent)}
    proc = subprocess.run(
        _lint_imports(), cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300
    )
    assert proc.returncode != 0
    assert "mlauvv.framework.core.metrics -> mlauvv.cli" in proc.stdout
