"""Frame-transfer model: when does sending a frame to an FPGA pay?

A frame of ``W x H`` pixels goes to the FPGA as ``bits_in`` bits per pixel (8: gray bytes; the
design thresholds on chip) and the edge map comes back as ``bits_out`` bits per pixel (1 if
packed, 8 if one byte per pixel as a simple driver does). A link moves payload at
``rate_bps`` and pays ``overhead_s`` per transaction of at most ``chunk_bytes`` (spidev's
default buffer is 4096 bytes; a DMA moves a whole frame). The FPGA design takes one pixel per
clock: ``W*H + W + 3`` cycles at ``fpga_hz`` (measured in the Icarus simulation).

Two schedules:

* ``sequential`` (the paper's implementation): send the frame, compute, read it back;
  ``t = t_in + t_compute + t_out + host_s``;
* ``streaming`` (the design allows it: output trails input by one line): a full-duplex link
  returns results while pixels go out; ``t = max(t_in, t_out) + line latency + host_s``.

``break_even_rate`` inverts the model: the link rate at which the FPGA's total equals a CPU
time. ``implied_rate`` reads the effective rate off a measured total (the paper's 0.587 s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mlauvv.errors import ConfigError


@dataclass(frozen=True)
class Link:
    """A CPU <-> FPGA link: payload rate, per-transaction overhead, transaction size."""

    name: str
    rate_bps: float
    overhead_s: float = 0.0
    chunk_bytes: int = 4096
    full_duplex: bool = True
    note: str = ""

    def __post_init__(self) -> None:
        if not (self.rate_bps > 0 and self.overhead_s >= 0 and self.chunk_bytes >= 1):
            raise ConfigError(
                f"link {self.name!r}: need rate_bps > 0, overhead_s >= 0, chunk_bytes >= 1"
            )

    def time(self, n_bytes: float) -> float:
        """Seconds to move ``n_bytes`` of payload one way."""
        if n_bytes <= 0:
            return 0.0
        return n_bytes * 8 / self.rate_bps + math.ceil(n_bytes / self.chunk_bytes) * self.overhead_s


# Presets. SPI clocks are those of a Raspberry Pi (250 MHz core clock / even divider); the
# overhead is a spidev ioctl on a 700 MHz ARM11 (order of 100 us). AXI: a Zynq-7000 AXI DMA
# on a 64-bit HP port at 150 MHz (1.2 GB/s peak) at ~2/3 efficiency, 10 us to set up a frame.
LINKS: dict[str, Link] = {
    "spi-8mhz": Link("spi-8mhz", 8e6, 100e-6, 4096, True, "SPI at 8 MHz, spidev 4 kB ioctls"),
    "spi-32mhz": Link("spi-32mhz", 32e6, 100e-6, 4096, True, "SPI at 32 MHz (LOGI Pi maximum)"),
    "axi-zynq": Link(
        "axi-zynq", 6.4e9, 10e-6, 1 << 24, True, "Zynq-7000 AXI DMA, 64-bit HP port at 150 MHz"
    ),
}


@dataclass(frozen=True)
class FrameJob:
    """What moves and what is computed for one frame."""

    width: int = 360
    height: int = 288
    bits_in: int = 8
    bits_out: int = 8
    fpga_hz: float = 100e6
    host_s: float = 0.0
    """Host work outside the link (threshold, packing), seconds."""

    def __post_init__(self) -> None:
        if self.width < 1 or self.height < 1 or self.bits_in < 1 or self.bits_out < 1:
            raise ConfigError("frame job: width, height, bits_in, bits_out must be >= 1")
        if not (self.fpga_hz > 0 and self.host_s >= 0):
            raise ConfigError("frame job: fpga_hz must be > 0 and host_s >= 0")

    @property
    def pixels(self) -> int:
        return self.width * self.height

    @property
    def bytes_in(self) -> float:
        return self.pixels * self.bits_in / 8

    @property
    def bytes_out(self) -> float:
        return self.pixels * self.bits_out / 8

    @property
    def compute_s(self) -> float:
        return (self.pixels + self.width + 3) / self.fpga_hz


@dataclass(frozen=True)
class TransferEstimate:
    link: str
    schedule: str
    in_s: float
    compute_s: float
    out_s: float
    host_s: float
    total_s: float

    @property
    def transfer_share(self) -> float:
        """Share of the busy time (in + compute + out) that is data movement."""
        busy = self.in_s + self.compute_s + self.out_s
        return (self.in_s + self.out_s) / busy if busy else 0.0


SCHEDULES = ("sequential", "streaming")


def estimate(job: FrameJob, link: Link, *, schedule: str = "sequential") -> TransferEstimate:
    """Time of one frame through ``link`` under ``schedule`` ("sequential" or "streaming")."""
    t_in, t_out, t_c = link.time(job.bytes_in), link.time(job.bytes_out), job.compute_s
    if schedule == "sequential":
        total = t_in + t_c + t_out + job.host_s
    elif schedule == "streaming":
        line = (job.width + 3) / job.fpga_hz + link.time(job.width * job.bits_in / 8)
        moved = max(t_in, t_out) if link.full_duplex else t_in + t_out
        total = max(moved, t_c) + line + job.host_s
    else:
        raise ConfigError(f"unknown schedule {schedule!r}; valid: {', '.join(SCHEDULES)}")
    return TransferEstimate(link.name, schedule, t_in, t_c, t_out, job.host_s, total)


def break_even_rate(
    job: FrameJob, cpu_s: float, *, overhead_s: float = 0.0, chunk_bytes: int = 4096
) -> float:
    """Payload rate (bit/s) at which a sequential FPGA frame takes ``cpu_s``; inf if never."""
    chunks = math.ceil(job.bytes_in / chunk_bytes) + math.ceil(job.bytes_out / chunk_bytes)
    budget = cpu_s - job.compute_s - job.host_s - chunks * overhead_s
    if budget <= 0:
        return math.inf
    return (job.bytes_in + job.bytes_out) * 8 / budget


def implied_rate(job: FrameJob, total_s: float) -> float:
    """Effective payload rate (bit/s, overheads folded in) that explains a measured sequential
    total ``total_s``; inf if compute alone exceeds it."""
    return break_even_rate(job, total_s)
