"""Bit-exact fixed-point model of the edge MLP and the word-length flip study."""

from __future__ import annotations

import numpy as np
import pytest

from mlauvv.backends.binary import all_patterns
from mlauvv.backends.fixedpoint import (
    FixedFormat,
    FixedPointMLP,
    flip_study,
    int_bits_needed,
    quantise,
)
from mlauvv.backends.lut import compile_lut
from mlauvv.backends.mlp import EdgeMLP
from mlauvv.backends.weights import default_network
from mlauvv.errors import ConfigError, InputError


def test_quantise_rounds_half_up_and_saturates():
    assert quantise(np.array([0.03125, -0.03125, 0.09]), 8, 4).tolist() == [1, 0, 1]
    assert quantise(np.array([100.0, -100.0]), 8, 4).tolist() == [127, -128]


def test_integer_arithmetic_matches_a_hand_computation():
    # One hidden neuron: all weights 0.5, bias -0.25; output weight 1.0, bias -0.5; Q3.4 words.
    net = EdgeMLP(w1=np.full((9, 1), 0.5), b1=[-0.25], w2=[1.0], b2=-0.5)
    fx = FixedPointMLP.from_float(net, FixedFormat(word_bits=8, frac_bits=4))
    assert fx.w1[0, 0] == 8 and fx.b1[0] == -4 and fx.w2[0] == 16 and fx.b2 == -8
    ones = np.ones((1, 9), np.uint8)
    # acc1 = 9 * 8 - 4 = 68 -> tanh(68 / 16) * 16 = 15.99 -> 16; acc2 = 16 * 16 - 8 * 16 = 128
    assert fx.hidden(ones).tolist() == [[16]]
    assert fx.accumulate(ones).tolist() == [128]
    zeros = np.zeros((1, 9), np.uint8)
    # acc1 = -72 - 4 = -76 -> -16; acc2 = -256 - 128 = -384
    assert fx.accumulate(zeros).tolist() == [-384]
    assert fx.classify(np.vstack([ones, zeros])).tolist() == [1, 0]


def test_narrow_accumulator_saturates():
    net = EdgeMLP(w1=np.full((9, 1), 3.0), b1=[0.0], w2=[1.0], b2=0.0)
    fx = FixedPointMLP.from_float(net, FixedFormat(word_bits=8, frac_bits=4, acc_bits=8))
    # 9 * 48 = 432 saturates to 127 in 8 bits (tanh(127/16) * 16 -> 16)
    assert fx.hidden(np.ones((1, 9), np.uint8)).tolist() == [[16]]


def test_wide_words_reproduce_the_float_table_exactly():
    net = default_network()
    fx = FixedPointMLP.from_float(net, FixedFormat(word_bits=24, frac_bits=20))
    assert np.array_equal(fx.lut(), compile_lut(net))


def test_flip_study_counts_disagreements_per_word_length():
    net = default_network()
    rows = flip_study(net, range(2, 17))
    assert [r.word_bits for r in rows] == list(range(2, 17))
    ref = compile_lut(net)
    for r in rows:
        assert r.flips == len(r.flipped_codes)
        assert r.frac_bits == max(0, r.word_bits - int_bits_needed(net))
        fx = FixedPointMLP.from_float(
            net, FixedFormat(word_bits=r.word_bits, frac_bits=r.frac_bits)
        )
        assert r.flipped_codes == tuple(np.flatnonzero(fx.lut() != ref).tolist())
    assert all(r.flips == 0 for r in rows if r.word_bits >= 12)
    # the shipped weights reach |w| ~ 2: two-bit words cannot hold them and flip patterns
    assert rows[0].flips > 0


def test_bad_formats_and_networks_are_refused():
    with pytest.raises(ConfigError):
        FixedFormat(word_bits=8, frac_bits=8)
    with pytest.raises(ConfigError):
        FixedFormat(word_bits=1, frac_bits=0)
    net = EdgeMLP(w1=np.ones((4, 2)), b1=np.zeros(2), w2=np.ones(2), b2=0.0)
    with pytest.raises(InputError, match="exactly 9"):
        FixedPointMLP.from_float(net, FixedFormat(word_bits=8, frac_bits=4))
    fx = FixedPointMLP.from_float(default_network(), FixedFormat(word_bits=8, frac_bits=5))
    with pytest.raises(InputError):
        fx.classify(all_patterns()[:, :8])
