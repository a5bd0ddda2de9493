"""The conformance kit works from an installed wheel, outside this checkout: a wheel of mlauvv
and of the example plugin go into a fresh virtual environment, whose Python finds the plugin
through its entry point and runs the plugin's own tests (``mlauvv.testing``) on it.

The new environment borrows this interpreter's third-party packages (numpy, OpenCV, pytest...)
through a path file, so nothing is downloaded; mlauvv itself comes only from the wheel.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "laplace_plugin"

pytestmark = pytest.mark.slow


def _run(cmd: list[str], cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, f"{' '.join(cmd)}\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return proc


def _wheel(project: Path, tmp: Path, tag: str) -> Path:
    """Build without isolation (offline) when this environment can; else let pip isolate it."""
    src, out = tmp / f"src-{tag}", tmp / f"wheel-{tag}"
    # A copy, so that the build leaves nothing (build/, *.egg-info) in the checkout.
    skip = shutil.ignore_patterns(".*", "__pycache__", "*.egg-info", "build", "tests")
    shutil.copytree(project, src, ignore=skip)
    out.mkdir()
    base = [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(out), str(src)]
    try:
        _run([*base[:5], "--no-build-isolation", *base[5:]], cwd=out)
    except AssertionError:
        _run(base, cwd=out)
    (wheel,) = out.glob("*.whl")
    return wheel


def test_the_kit_runs_on_the_example_plugin_from_installed_wheels(tmp_path):
    core = _wheel(ROOT, tmp_path, "mlauvv")
    plugin = _wheel(EXAMPLE, tmp_path, "plugin")
    assert core.name.startswith("mlauvv-0") and plugin.name.startswith("mlauvv_laplace-")

    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], cwd=tmp_path)
    py = venv / "bin" / "python"
    new_site = Path(
        _run(
            [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
            cwd=tmp_path,
        ).stdout.strip()
    )
    # The new environment sees this one's packages after its own (a plain path line: this
    # environment's .pth files, among them any editable mlauvv, are not processed there).
    (new_site / "zz_borrowed.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    _run(
        [sys.executable, "-m", "pip", "--python", str(py), "install", "-q", "--no-deps",
         "--no-index", str(core), str(plugin)],
        cwd=tmp_path,
    )  # fmt: skip

    where = _run(
        [str(py), "-c", "import mlauvv, mlauvv.testing; print(mlauvv.__file__)"], cwd=tmp_path
    ).stdout.strip()
    assert Path(where).is_relative_to(venv), f"mlauvv imported from {where}, not the wheel"

    tests = tmp_path / "plugin_tests"
    shutil.copytree(EXAMPLE / "tests", tests)
    out = _run([str(py), "-m", "pytest", "-q", "-p", "no:cacheprovider", str(tests)], cwd=tests)
    assert " passed" in out.stdout and "failed" not in out.stdout, out.stdout
