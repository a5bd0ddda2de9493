"""Neural edge extractors: the papers' 3x3 binary-window MLP on several back ends.

Role ``extract(image) -> edges``: ``(H, W)`` uint8 gray (BGR is converted) -> ``(H, W)`` uint8
in {0, 1}. Steps: binarise ``gray > threshold`` (Otsu's threshold of the filtered gray image
by default), take every pixel's 3x3 binary window (replicate padding at the borders), classify
it with the edge MLP. All back ends give the same map bit for bit:

* ``mlp``: the float network evaluated on every pixel's 9 inputs (the paper's CPU path);
* ``mlp-lut``: the network compiled to a 512-entry table, one look-up per pixel;
* ``mlp-fpga``: the generated Verilog (line buffers + 512x1 ROM) simulated with Icarus Verilog.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mlauvv.backends.binary import binarise, resolve_threshold, window_inputs
from mlauvv.backends.iverilog import EdgeSimulator
from mlauvv.backends.lut import apply_lut, check_lut, compile_lut, load_lut
from mlauvv.backends.mlp import EdgeMLP
from mlauvv.backends.weights import default_network, load_network
from mlauvv.framework.core.base import Algorithm
from mlauvv.framework.core.hookspecs import hookimpl
from mlauvv.framework.core.types import as_gray


class _NeuralEdgeBase(Algorithm):
    """Shared parameters: ``threshold`` (None = Otsu) and ``weights`` (None = shipped file)."""

    def __init__(self, *, threshold: int | None = None, weights: str | None = None) -> None:
        self.threshold = threshold
        self.weights = weights

    def _network(self) -> EdgeMLP:
        net = getattr(self, "network_", None)
        if net is None:
            net = default_network() if self.weights is None else load_network(Path(self.weights))
            net.require_binary_window()
            self.network_ = net
        return net

    def _binary(self, image: np.ndarray) -> np.ndarray:
        return binarise(image, self.threshold, name=f"edges {self.name!r} input")


class MLPEdges(_NeuralEdgeBase):
    """Float edge MLP evaluated on every pixel's 3x3 binary window."""

    def extract(self, image: np.ndarray) -> np.ndarray:
        binary = self._binary(image)
        return self._network().classify(window_inputs(binary))


class LUTEdges(_NeuralEdgeBase):
    """Edge MLP compiled to a 512-entry table: window code + one look-up per pixel.

    ``lut`` names a ``.mem`` LUT file to use instead of compiling ``weights``.
    """

    def __init__(
        self, *, threshold: int | None = None, weights: str | None = None, lut: str | None = None
    ) -> None:
        super().__init__(threshold=threshold, weights=weights)
        self.lut = lut

    def table(self) -> np.ndarray:
        """The ``(512,)`` uint8 table in use (compiled or loaded once)."""
        table = getattr(self, "table_", None)
        if table is None:
            if self.lut is not None:
                table = load_lut(Path(self.lut))
            else:
                table = compile_lut(self._network())
            self.table_ = check_lut(table, source=f"edges {self.name!r}")
        return self.table_

    def extract(self, image: np.ndarray) -> np.ndarray:
        return apply_lut(self._binary(image), self.table())


class FPGAEdges(LUTEdges):
    """The generated FPGA design (line buffers + 512x1 ROM) simulated in Icarus Verilog.

    ``max_width`` sizes the generated line buffers: wider images raise :class:`InputError`.
    ``stall`` drops ``in_valid`` pseudo-randomly to exercise the stream handshake. Without
    ``iverilog`` on the PATH, ``extract`` raises :class:`PluginError` with the install hint.
    Slow (an HDL simulation, ~1 s per 288x360 frame): for verification, not for flights.
    """

    def __init__(
        self,
        *,
        threshold: int | None = None,
        weights: str | None = None,
        lut: str | None = None,
        max_width: int = 1024,
        stall: bool = False,
    ) -> None:
        super().__init__(threshold=threshold, weights=weights, lut=lut)
        self.max_width = max_width
        self.stall = stall

    def simulator(self) -> EdgeSimulator:
        sim = getattr(self, "simulator_", None)
        if sim is None:
            sim = EdgeSimulator(self.table(), max_width=self.max_width)
            self.simulator_ = sim
        return sim

    def extract(self, image: np.ndarray) -> np.ndarray:
        gray = as_gray(image, name=f"edges {self.name!r} input")
        thr = resolve_threshold(gray, self.threshold)
        return self.simulator().run(np.ascontiguousarray(gray), thr, stall=self.stall).edges


@hookimpl
def mlauvv_register(registrar) -> None:
    registrar.add(
        "edges", "mlp", MLPEdges, "Neural edges: float 9-18-1 tanh MLP on 3x3 binary windows"
    )
    registrar.add(
        "edges", "mlp-lut", LUTEdges, "Neural edges: the MLP compiled to a 512-entry LUT (CPU)"
    )
    registrar.add(
        "edges",
        "mlp-fpga",
        FPGAEdges,
        "Neural edges: generated Verilog LUT design, simulated (iverilog)",
    )
