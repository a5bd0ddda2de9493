"""``mlauvv --help`` and ``mlauvv plugins`` start without the heavy libraries of the commands
they do not run: scikit-learn, pgmpy and Dask are imported on first use only."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
HEAVY = ("sklearn", "pgmpy", "dask", "distributed")

PROBE = """
import contextlib, io, json, sys
from mlauvv.cli import main
with contextlib.redirect_stdout(io.StringIO()):
    code = main(sys.argv[1:])
print(json.dumps({"code": code, "loaded": sorted(m for m in sys.modules if m.split(".")[0] in HEAVY)}))
""".replace("HEAVY", repr(HEAVY))


@pytest.mark.parametrize("argv", [["--help"], ["plugins"], ["plugins", "selectors"]])
def test_no_heavy_import(argv):
    out = subprocess.run(
        [sys.executable, "-c", PROBE, *argv],
        env={"PYTHONPATH": str(SRC), "PATH": str(Path(sys.executable).parent)},
        capture_output=True, text=True, timeout=120, check=True,
    )  # fmt: skip
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["code"] == 0
    assert got["loaded"] == [], f"mlauvv {' '.join(argv)} imported {got['loaded']}"


def test_a_selector_still_loads_when_used():
    from mlauvv.framework.core.registry import build_registries

    regs = build_registries(load_entrypoints=False)
    sel = regs.selectors.create("mlp")
    assert type(sel).__module__ == "mlauvv.selectors.mlp" and sel.name == "mlp"


def test_a_lazy_factory_that_does_not_import_fails_on_use_naming_it():
    from mlauvv import hookimpl
    from mlauvv.errors import PluginError
    from mlauvv.framework.core.registry import build_registries

    class Broken:
        @hookimpl
        def mlauvv_register(self, registrar):
            registrar.add("edges", "ghost", "no_such_module_xyz:Edges", "listed, never built")

    regs = build_registries(load_entrypoints=False, extra_plugins=[("broken", Broken())])
    assert regs.edges["ghost"].description == "listed, never built"
    with pytest.raises(PluginError, match="ghost.*no_such_module_xyz"):
        regs.edges.create("ghost")
