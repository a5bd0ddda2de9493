"""The 512-entry LUT back end agrees with the float MLP on every pixel, and LUT files are checked."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from mlauvv.backends.binary import all_patterns, binarise, window_codes, window_inputs
from mlauvv.backends.lut import apply_lut, compile_lut, load_lut, save_lut
from mlauvv.backends.mlp import EdgeMLP, train_edge_mlp
from mlauvv.backends.weights import default_network
from mlauvv.errors import InputError, ModelFileError
from mlauvv.framework.core.registry import registries

NET = default_network()
LUT = compile_lut(NET)


def test_lut_equals_float_mlp_on_all_512_patterns():
    assert LUT.shape == (512,) and LUT.dtype == np.uint8
    assert np.array_equal(LUT, NET.classify(all_patterns()))


def test_window_code_is_the_index_of_the_float_inputs():
    rng = np.random.default_rng(0)
    binary = (rng.random((31, 17)) > 0.5).astype(np.uint8)
    bits = window_inputs(binary)
    assert np.array_equal(all_patterns()[window_codes(binary)], bits)


@settings(max_examples=60, deadline=None)
@given(
    img=arrays(np.uint8, st.tuples(st.integers(1, 40), st.integers(1, 40))),
    threshold=st.one_of(st.none(), st.integers(0, 255)),
)
def test_lut_back_end_equals_float_back_end_on_every_pixel(img, threshold):
    mlp = registries().edges.create("mlp", threshold=threshold)
    lut = registries().edges.create("mlp-lut", threshold=threshold)
    assert np.array_equal(lut.extract(img), mlp.extract(img))


@settings(max_examples=80, deadline=None)
@given(
    binary=arrays(
        np.uint8, st.tuples(st.integers(1, 30), st.integers(1, 30)), elements=st.integers(0, 1)
    ),
    table=arrays(np.uint8, 512, elements=st.integers(0, 1)),
)
def test_fast_look_up_is_the_table_at_every_window_code(binary, table):
    # apply_lut packs 8 pixels per uint64 word; it must equal the plain definition for any
    # table (not only trained ones) and any shape, 1-pixel rows and columns included
    assert np.array_equal(apply_lut(binary, table), np.take(table, window_codes(binary)))
    view = binary.T[::-1]  # a non-contiguous view reads the same as its copy
    assert np.array_equal(apply_lut(view, table), apply_lut(view.copy(), table))


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**16), hidden=st.integers(2, 24))
def test_any_trained_network_compiles_to_a_table_it_agrees_with(seed, hidden):
    net = train_edge_mlp(rng=np.random.default_rng(seed), hidden=hidden, max_epochs=200).network
    table = compile_lut(net)
    rng = np.random.default_rng(seed)
    binary = (rng.random((23, 29)) > 0.4).astype(np.uint8)
    assert np.array_equal(apply_lut(binary, table), net.classify(window_inputs(binary)))


def test_lut_file_round_trip(tmp_path):
    path = save_lut(LUT, tmp_path / "edge.mem", comment="shipped network")
    assert np.array_equal(load_lut(path), LUT)
    img = (np.random.default_rng(1).random((20, 30)) * 255).astype(np.uint8)
    from_file = registries().edges.create("mlp-lut", lut=str(path))
    assert np.array_equal(from_file.extract(img), apply_lut(binarise(img), LUT))


def test_lut_file_of_wrong_length_is_refused(tmp_path):
    short = tmp_path / "short.mem"
    short.write_text("\n".join(["0"] * 511) + "\n")
    with pytest.raises(ModelFileError, match="512 entries, file has 511"):
        load_lut(short)
    with pytest.raises(ModelFileError, match="short.mem"):
        registries().edges.create("mlp-lut", lut=str(short)).extract(np.zeros((4, 4), np.uint8))
    bad = tmp_path / "bad.mem"
    bad.write_text("\n".join(["0"] * 511 + ["2"]) + "\n")
    with pytest.raises(ModelFileError, match="line 512"):
        load_lut(bad)


def test_network_that_does_not_take_9_inputs_does_not_compile():
    net = EdgeMLP(w1=np.ones((16, 3)), b1=np.zeros(3), w2=np.ones(3), b2=0.0)
    with pytest.raises(InputError, match="exactly 9"):
        compile_lut(net)


def test_lut_array_of_wrong_length_is_refused():
    with pytest.raises(InputError, match="512 entries"):
        save_lut(np.zeros(256, np.uint8), "/nonexistent/never-written.mem")
