"""Resource report of the generated design from Yosys' ``synth_xilinx`` (7-series by default).

Counts come from Yosys' ``stat`` of the flattened top: LUTs (LUT1..LUT6), flip-flops
(FD*), distributed RAM (RAM32*/RAM64*/RAM128*/RAM256*), block RAM (RAMB18E1/RAMB36E1, and
RAMB8BWER/RAMB16BWER on Spartan-6), carry chains and wide multiplexers. Yosys is not Vivado:
the numbers are a pre-place-and-route estimate.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mlauvv.backends.verilog import ROM_FILE, STREAM_FILE, generate_verilog
from mlauvv.errors import PluginError


@dataclass(frozen=True)
class SynthReport:
    family: str
    max_width: int
    luts: int
    flip_flops: int
    lutram_cells: int
    bram: int
    carry4: int
    cells: dict[str, int] = field(default_factory=dict)


def yosys_available() -> bool:
    return shutil.which("yosys") is not None


def parse_stat(text: str) -> dict[str, int]:
    """Cell counts of the last ``stat`` section (the design hierarchy total when present)."""
    sections = text.split("=== design hierarchy ===")
    body = sections[-1]
    counts: dict[str, int] = {}
    for name, num in re.findall(r"^\s+([A-Za-z_][\w$]*)\s+(\d+)\s*$", body, flags=re.M):
        counts[name] = int(num)
    return counts


def synthesize(
    lut: np.ndarray, *, max_width: int = 512, family: str = "xc7", timeout_s: float = 600
) -> SynthReport:
    """Run ``synth_xilinx -family FAMILY`` on the design for ``lut``; needs ``yosys``."""
    yosys = shutil.which("yosys")
    if yosys is None:
        raise PluginError(
            "yosys not found: install it (apt-get install -y yosys) for a resource report"
        )
    files = generate_verilog(lut, max_width=max_width)
    with tempfile.TemporaryDirectory(prefix="mlauvv-synth-") as tmp:
        d = Path(tmp)
        for name in (ROM_FILE, STREAM_FILE):
            (d / name).write_text(files[name], encoding="ascii")
        script = (
            f"read_verilog {d / ROM_FILE} {d / STREAM_FILE}; "
            f"synth_xilinx -top mlauvv_edge_stream -family {family} -flatten; "
            f"tee -o {d / 'stat.txt'} stat"
        )
        proc = subprocess.run(
            [yosys, "-q", "-p", script],
            capture_output=True,
            text=True,
            timeout=timeout_s,
            check=False,
        )
        if proc.returncode != 0:
            raise PluginError(f"yosys failed: {proc.stderr.strip()[-2000:]}")
        cells = parse_stat((d / "stat.txt").read_text())
    luts = sum(v for k, v in cells.items() if re.fullmatch(r"LUT[1-6]", k))
    ffs = sum(v for k, v in cells.items() if re.fullmatch(r"FD[A-Z]*", k))
    lutram = sum(v for k, v in cells.items() if re.fullmatch(r"RAM(32|64|128|256)\w*", k))
    bram = sum(v for k, v in cells.items() if k.startswith("RAMB"))
    return SynthReport(
        family=family,
        max_width=max_width,
        luts=luts,
        flip_flops=ffs,
        lutram_cells=lutram,
        bram=bram,
        carry4=cells.get("CARRY4", 0),
        cells=cells,
    )
