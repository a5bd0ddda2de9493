"""Run the generated edge design in Icarus Verilog and read its output back.

The simulator is compiled once per (LUT, line-buffer width, frame memory) into a cache
directory and then driven per image through plusargs. ``iverilog``/``vvp`` missing raises
:class:`PluginError` saying how to install them.
"""

from __future__ import annotations

import hashlib
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mlauvv.backends.lut import check_lut
from mlauvv.backends.verilog import ROM_FILE, STREAM_FILE, TB_FILE, generate_verilog
from mlauvv.errors import InputError, PluginError

INSTALL_HINT = "install Icarus Verilog (Debian/Ubuntu: apt-get install -y iverilog)"


def iverilog_available() -> bool:
    return shutil.which("iverilog") is not None and shutil.which("vvp") is not None


def _require_tools() -> tuple[str, str]:
    iverilog, vvp = shutil.which("iverilog"), shutil.which("vvp")
    if iverilog is None or vvp is None:
        raise PluginError(f"edges 'mlp-fpga' needs the Icarus Verilog simulator: {INSTALL_HINT}")
    return iverilog, vvp


@dataclass(frozen=True)
class SimResult:
    edges: np.ndarray
    """``(H, W)`` uint8 {0,1} as produced by the design."""
    cycles: int
    """Clock cycles from reset release to the frame's last output."""


class EdgeSimulator:
    """A compiled simulation of the design for one LUT and line-buffer width.

    ``max_width`` is the widest image the generated line buffers hold; ``max_pixels`` sizes the
    testbench's frame memory. ``workdir`` defaults to a per-user cache under the temp dir.
    """

    def __init__(
        self,
        lut: np.ndarray,
        *,
        max_width: int = 1024,
        max_pixels: int = 1 << 20,
        workdir: str | Path | None = None,
    ) -> None:
        self.lut = check_lut(lut, source="FPGA simulation")
        self.max_width = max_width
        self.max_pixels = max_pixels
        self.files = generate_verilog(self.lut, max_width=max_width, max_pixels=max_pixels)
        digest = hashlib.sha256("".join(self.files.values()).encode()).hexdigest()[:16]
        root = Path(workdir) if workdir is not None else Path(tempfile.gettempdir()) / "mlauvv-vsim"
        self.dir = root / digest
        self._binary: Path | None = None

    def compile(self) -> Path:
        """Compile (once) and return the ``vvp`` image."""
        if self._binary is not None:
            return self._binary
        iverilog, _ = _require_tools()
        self.dir.mkdir(parents=True, exist_ok=True)
        image = self.dir / "sim.vvp"
        if not image.exists():
            for name, text in self.files.items():
                (self.dir / name).write_text(text, encoding="ascii")
            tmp = self.dir / f"sim.{np.random.default_rng().integers(1 << 30)}.vvp"
            cmd = [iverilog, "-g2005", "-o", str(tmp), "-s", "tb_mlauvv_edge"]
            cmd += [str(self.dir / n) for n in (TB_FILE, STREAM_FILE, ROM_FILE)]
            proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
            if proc.returncode != 0:
                raise PluginError(f"iverilog failed on the generated design: {proc.stderr.strip()}")
            tmp.replace(image)  # atomic: parallel test workers never see half a file
        self._binary = image
        return image

    def run(
        self, gray: np.ndarray, threshold: int, *, stall: bool = True, seed: int = 1
    ) -> SimResult:
        """Stream ``gray`` ((H, W) uint8) through the design with binarisation ``threshold``."""
        if gray.ndim != 2 or gray.dtype != np.uint8:
            raise InputError(
                f"FPGA simulation: expected (H, W) uint8, got {gray.dtype} {gray.shape}"
            )
        h, w = gray.shape
        if w > self.max_width:
            raise InputError(
                f"FPGA back end: image width {w} exceeds the line buffers of the generated design "
                f"(max_width={self.max_width}); regenerate with a larger max_width"
            )
        if w < 2:
            raise InputError(f"FPGA back end: image width {w} < 2 is not supported by the design")
        if h * w > self.max_pixels:
            raise InputError(
                f"FPGA simulation: {h * w} pixels exceed the testbench memory ({self.max_pixels})"
            )
        _, vvp = _require_tools()
        image = self.compile()
        with tempfile.TemporaryDirectory(prefix="mlauvv-vrun-") as tmp:
            tmpdir = Path(tmp)
            pix, out = tmpdir / "pixels.hex", tmpdir / "edges.txt"
            pix.write_text("\n".join(f"{v:02x}" for v in gray.ravel().tolist()) + "\n")
            cmd = [vvp, "-n", str(image), f"+width={w}", f"+height={h}", f"+thr={int(threshold)}"]
            cmd += [f"+in={pix}", f"+out={out}", f"+stall={int(stall)}", f"+seed={int(seed)}"]
            proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
            log = proc.stdout.strip()
            if proc.returncode != 0 or "DONE" not in log:
                raise PluginError(f"FPGA simulation failed: {log} {proc.stderr.strip()}")
            bits = out.read_text().strip()
        cycles = int(log.split("cycles=")[1].split()[0])
        if len(bits) != h * w or set(bits) - {"0", "1"}:
            raise PluginError(
                f"FPGA simulation returned {len(bits)} output bits for {h * w} pixels "
                f"(values {sorted(set(bits))[:5]})"
            )
        edges = (np.frombuffer(bits.encode(), np.uint8) - ord("0")).reshape(h, w)
        return SimResult(edges=edges.astype(np.uint8), cycles=cycles)
