"""The generated Verilog, simulated in Icarus Verilog, equals the Python golden model bit for bit."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest

from mlauvv.backends.binary import binarise, otsu_threshold, window_codes
from mlauvv.backends.iverilog import EdgeSimulator, iverilog_available
from mlauvv.backends.lut import apply_lut, compile_lut
from mlauvv.backends.synth import synthesize, yosys_available
from mlauvv.backends.verilog import generate_verilog, write_verilog
from mlauvv.backends.weights import default_network
from mlauvv.errors import ConfigError, InputError
from mlauvv.framework.core.registry import registries

LUT = compile_lut(default_network())
MAX_W = 160

needs_iverilog = pytest.mark.skipif(
    not iverilog_available(), reason="Icarus Verilog (iverilog, vvp) not installed"
)


def textured(h: int, w: int, seed: int = 0) -> np.ndarray:
    """Blobs + stripes + noise: every 3x3 configuration class occurs, borders included."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w]
    img = 128 + 70 * np.sin(xx / 3.1 + yy / 7.3) * np.cos(yy / 4.7) + rng.normal(0, 25, (h, w))
    return np.clip(img, 0, 255).astype(np.uint8)


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    return EdgeSimulator(
        LUT, max_width=MAX_W, max_pixels=MAX_W * 128, workdir=tmp_path_factory.mktemp("vsim")
    )


def golden(gray: np.ndarray, lut: np.ndarray = LUT) -> np.ndarray:
    return apply_lut(binarise(gray, otsu_threshold(gray)), lut)


@needs_iverilog
@pytest.mark.parametrize("shape", [(48, 64), (5, 2), (1, 7), (33, MAX_W)])
def test_simulation_matches_golden_model_with_stalls(sim, shape):
    img = textured(*shape, seed=shape[1])
    res = sim.run(img, otsu_threshold(img), stall=True, seed=7)
    assert res.edges.shape == img.shape
    assert np.array_equal(res.edges, golden(img))
    assert res.edges.any() or shape[0] == 1


@needs_iverilog
def test_without_stalls_one_pixel_per_clock(sim):
    img = textured(40, 50, seed=3)
    res = sim.run(img, otsu_threshold(img), stall=False)
    assert np.array_equal(res.edges, golden(img))
    # a new pixel every clock, then W + 1 flush positions and a 2-stage output pipeline
    assert res.cycles <= 40 * 50 + 50 + 1 + 4


@needs_iverilog
def test_simulation_matches_on_a_real_seneca_crop(sim, data_dir):
    import cv2

    from mlauvv.framework.core.imageio import read_image

    frames = sorted((data_dir / "seneca" / "frames_900").glob("*.[jJ][pP][gG]"))
    if not frames:
        pytest.skip("no Seneca frames in data_dir")
    gray = read_image(frames[len(frames) // 2], gray=True)
    crop = cv2.medianBlur(np.ascontiguousarray(gray[200:296, 300 : 300 + MAX_W]), 3)
    res = sim.run(crop, otsu_threshold(crop), stall=True, seed=11)
    assert res.edges.sum() > 50
    assert np.array_equal(res.edges, golden(crop))


@needs_iverilog
def test_corrupted_rom_entry_is_caught(sim, tmp_path):
    img = textured(48, 64, seed=5)
    thr = otsu_threshold(img)
    codes = window_codes(binarise(img, thr))
    present, counts = np.unique(codes, return_counts=True)
    mixed = (present != 0) & (present != 511)  # a window with both values: an edge candidate
    victim = int(present[mixed][np.argmax(counts[mixed])])
    bad = LUT.copy()
    bad[victim] ^= 1
    corrupted = EdgeSimulator(bad, max_width=MAX_W, max_pixels=MAX_W * 128, workdir=tmp_path)
    out = corrupted.run(img, thr, stall=True).edges
    diff = out != golden(img)
    assert diff.any(), "a flipped ROM entry went unnoticed"
    assert np.array_equal(diff, codes == victim)  # exactly the pixels whose window hits it


def test_image_wider_than_the_line_buffers_is_refused(sim):
    with pytest.raises(InputError, match=r"width 200 exceeds the line buffers.*max_width=160"):
        sim.run(np.zeros((4, 200), np.uint8), 10)
    ext = registries().edges.create("mlp-fpga", max_width=32)
    with pytest.raises(InputError, match="line buffers"):
        ext.extract(np.zeros((4, 33), np.uint8))


@needs_iverilog
def test_hardware_flags_a_width_beyond_its_line_buffers(sim):
    image = sim.compile()
    proc = subprocess.run(
        [
            "vvp",
            "-n",
            str(image),
            "+width=200",
            "+height=2",
            "+thr=0",
            "+in=/dev/null",
            "+out=/dev/null",
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert "cfg_error" in proc.stdout


@needs_iverilog
def test_fpga_plugin_equals_the_float_plugin():
    img = textured(30, 41, seed=9)
    fpga = registries().edges.create("mlp-fpga", max_width=64, stall=True).extract(img)
    assert np.array_equal(fpga, registries().edges.create("mlp").extract(img))


def test_export_writes_design_testbench_and_lut(tmp_path):
    paths = {p.name for p in write_verilog(LUT, tmp_path, max_width=360)}
    assert paths == {
        "mlauvv_edge_rom.v",
        "mlauvv_edge_stream.v",
        "tb_mlauvv_edge.v",
        "edge_lut.mem",
    }
    text = (tmp_path / "mlauvv_edge_stream.v").read_text()
    assert "parameter MAX_WIDTH = 360" in text
    with pytest.raises(ConfigError):
        generate_verilog(LUT, max_width=1)
    with pytest.raises(InputError, match="512 entries"):
        generate_verilog(LUT[:500])


@pytest.mark.slow  # ~10 s: yosys parses its Xilinx cell libraries whatever the design
@pytest.mark.skipif(not yosys_available(), reason="yosys not installed")
def test_yosys_synthesises_for_xilinx_7_series():
    rep = synthesize(LUT, max_width=64, family="xc7")
    assert rep.luts > 0 and rep.flip_flops > 0
    assert rep.bram + rep.lutram_cells > 0  # the line buffers are memories, not registers


def test_export_command_writes_the_design_and_refuses_bad_models(tmp_path, capsys):
    from mlauvv.backends.lut import save_lut
    from mlauvv.backends.mlp import EdgeMLP
    from mlauvv.backends.weights import save_network
    from mlauvv.cli import main

    assert main(["lut", "export", "--verilog", str(tmp_path / "v"), "--max-width", "360"]) == 0
    assert "parameter MAX_WIDTH = 360" in (tmp_path / "v" / "mlauvv_edge_stream.v").read_text()
    rng = np.random.default_rng(0)
    eight = EdgeMLP(w1=rng.normal(size=(8, 4)), b1=np.zeros(4), w2=np.ones(4), b2=0.0)
    save_network(eight, tmp_path / "eight.json")
    capsys.readouterr()
    assert main(["lut", "export", "--verilog", str(tmp_path / "x"), "--weights",
                 str(tmp_path / "eight.json")]) == 2  # fmt: skip
    assert "takes 8 inputs" in capsys.readouterr().err
    short = save_lut(LUT, tmp_path / "short.mem")
    short.write_text("\n".join(short.read_text().splitlines()[:-1]) + "\n")
    assert main(["lut", "export", "--verilog", str(tmp_path / "y"), "--lut", str(short)]) == 2
    assert "short.mem" in capsys.readouterr().err and not (tmp_path / "y").exists()
