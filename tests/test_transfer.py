"""The frame-transfer model reproduces the paper's finding that CPU <-> FPGA transfer dominates."""

from __future__ import annotations

import math

import pytest

from mlauvv.backends.transfer import (
    LINKS,
    FrameJob,
    Link,
    break_even_rate,
    estimate,
    implied_rate,
)
from mlauvv.errors import ConfigError

PAPER_CANNY_S, PAPER_MLP_CPU_S, PAPER_FPGA_S = 0.074, 1.684, 0.587


def test_link_time_is_payload_plus_per_chunk_overhead():
    link = Link("x", rate_bps=8e6, overhead_s=1e-3, chunk_bytes=1000)
    assert link.time(2500) == pytest.approx(2500 * 8 / 8e6 + 3e-3)
    assert link.time(0) == 0.0


def test_spi_transfer_dominates_a_288x360_frame():
    job = FrameJob(width=360, height=288)
    for name in ("spi-8mhz", "spi-32mhz"):
        est = estimate(job, LINKS[name])
        assert est.transfer_share > 0.9, name
    # at 8 MHz the FPGA loses to the CPU's Canny, as in the paper's Table 2
    assert estimate(job, LINKS["spi-8mhz"]).total_s > PAPER_CANNY_S


def test_on_chip_axi_makes_the_fpga_pay():
    job = FrameJob(width=360, height=288)
    est = estimate(job, LINKS["axi-zynq"])
    assert est.total_s < PAPER_CANNY_S / 10
    assert est.transfer_share < 0.5


def test_streaming_is_never_slower_than_sequential():
    job = FrameJob()
    for link in LINKS.values():
        seq = estimate(job, link, schedule="sequential").total_s
        assert estimate(job, link, schedule="streaming").total_s <= seq


def test_break_even_rate_inverts_the_model():
    job = FrameJob(bits_out=1)
    rate = break_even_rate(job, PAPER_CANNY_S)
    est = estimate(job, Link("b", rate_bps=rate, overhead_s=0.0))
    assert est.total_s == pytest.approx(PAPER_CANNY_S)
    assert break_even_rate(job, PAPER_MLP_CPU_S) < rate  # beating the slow MLP is easier
    assert math.isinf(break_even_rate(job, job.compute_s / 2))


def test_paper_total_implies_a_few_megabit_per_second():
    rate = implied_rate(FrameJob(bits_in=8, bits_out=8), PAPER_FPGA_S)
    assert 1e6 < rate < 8e6  # far below an SPI clock: driver overheads dominated


def test_bad_parameters_are_refused():
    with pytest.raises(ConfigError):
        Link("bad", rate_bps=0)
    with pytest.raises(ConfigError):
        FrameJob(width=0)
    with pytest.raises(ConfigError, match="schedule"):
        estimate(FrameJob(), LINKS["spi-8mhz"], schedule="magic")


def test_lut_bench_command_shows_transfer_dominating_and_the_break_even_link(capsys):
    from mlauvv.cli import main

    assert main(["lut", "bench", "--no-measure", "--spi-mhz", "8"]) == 0
    out = capsys.readouterr().out
    rows = {
        tuple(cells[:2]): cells
        for line in out.splitlines()
        if len(cells := [c.strip() for c in line.split("│") if c.strip()]) == 7
    }
    spi = rows[("spi-8mhz", "sequential")]
    axi = rows[("axi-zynq", "sequential")]
    assert float(spi[6]) > 95  # transfer share, per cent
    assert float(spi[5]) > PAPER_CANNY_S * 1e3 > float(axi[5])  # ms: SPI loses, AXI pays
    assert "paper Canny CPU" in out and "2.83 Mbit/s" in out  # implied by Table 2's 0.587 s
