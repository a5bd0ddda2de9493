"""Bit-exact fixed-point model of the edge MLP and the quantisation (flip) study.

Arithmetic, all in two's-complement integers (numpy int64), as a hardware MLP would do it:

* weights and biases: ``Q = sat(floor(x * 2**f + 0.5))`` in ``word_bits`` signed bits with
  ``f = frac_bits`` fractional bits (saturating, round half up);
* inputs are the window bits as signs ``s = +-1``: a hidden neuron adds or subtracts each
  weight (no multiplier): ``acc1 = sum_k s_k * W1[k, j] + B1[j]``, scale ``2**f``, saturated
  to ``acc_bits``;
* hidden activation: ``H = sat(floor(tanh(acc1 / 2**f) * 2**f + 0.5))`` in ``word_bits`` -
  a ``2**acc_bits``-entry tanh table in hardware (tanh evaluated in float64 to build it);
* output: ``acc2 = sum_j H_j * W2[j] + B2 * 2**f`` (scale ``2**(2f)``), saturated to
  ``2 * acc_bits``; edge iff ``acc2 > 0`` (tanh keeps the sign, so the output tanh is not built).

The study compiles the fixed-point network to its 512-entry table and counts the patterns
whose decision differs from the float network's, per word length.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mlauvv.backends.binary import all_patterns
from mlauvv.backends.lut import compile_lut
from mlauvv.backends.mlp import EdgeMLP
from mlauvv.errors import ConfigError, InputError


@dataclass(frozen=True)
class FixedFormat:
    """Word lengths: ``word_bits`` (weights, biases, activations), ``frac_bits`` of them
    fractional, ``acc_bits`` for the hidden accumulators (default ``word_bits + 5``: the
    sum of 9 inputs and a bias never overflows)."""

    word_bits: int
    frac_bits: int
    acc_bits: int | None = None

    def __post_init__(self) -> None:
        if not (2 <= self.word_bits <= 30 and 0 <= self.frac_bits < self.word_bits):
            raise ConfigError(
                f"fixed point: need 2 <= word_bits <= 30 and 0 <= frac_bits < word_bits, got "
                f"{self.word_bits}, {self.frac_bits}"
            )
        if self.acc_bits is not None and not self.word_bits <= self.acc_bits <= 31:
            raise ConfigError(
                f"fixed point: acc_bits must be in word_bits..31, got {self.acc_bits}"
            )

    @property
    def accumulator_bits(self) -> int:
        return self.acc_bits if self.acc_bits is not None else min(31, self.word_bits + 5)

    @property
    def int_bits(self) -> int:
        """Integer bits including the sign."""
        return self.word_bits - self.frac_bits


def saturate(v: np.ndarray, bits: int) -> np.ndarray:
    """Clamp int64 ``v`` to the signed range of ``bits`` bits."""
    lo, hi = -(1 << (bits - 1)), (1 << (bits - 1)) - 1
    return np.clip(v, lo, hi)


def quantise(x: np.ndarray, bits: int, frac: int) -> np.ndarray:
    """float -> int64 code ``sat(floor(x * 2**frac + 0.5))`` of ``bits`` signed bits."""
    return saturate(np.floor(np.asarray(x, np.float64) * (1 << frac) + 0.5).astype(np.int64), bits)


@dataclass(frozen=True)
class FixedPointMLP:
    """The integer network: ``w1 (9, h)``, ``b1 (h,)``, ``w2 (h,)`` int64 codes, ``b2`` int."""

    fmt: FixedFormat
    w1: np.ndarray
    b1: np.ndarray
    w2: np.ndarray
    b2: int

    @classmethod
    def from_float(cls, net: EdgeMLP, fmt: FixedFormat) -> FixedPointMLP:
        net.require_binary_window()
        if net.activation != "tanh":
            raise ConfigError(f"fixed point models tanh networks only, got {net.activation!r}")
        q = lambda a: quantise(a, fmt.word_bits, fmt.frac_bits)  # noqa: E731
        return cls(fmt=fmt, w1=q(net.w1), b1=q(net.b1), w2=q(net.w2), b2=int(q(net.b2)))

    def hidden(self, bits: np.ndarray) -> np.ndarray:
        """``(n, 9)`` {0,1} -> ``(n, h)`` int64 hidden activations (scale ``2**frac_bits``)."""
        f, acc = self.fmt.frac_bits, self.fmt.accumulator_bits
        signs = np.asarray(bits, np.int64) * 2 - 1
        a1 = saturate(signs @ self.w1 + self.b1, acc)
        h = np.floor(np.tanh(a1 / float(1 << f)) * (1 << f) + 0.5).astype(np.int64)
        return saturate(h, self.fmt.word_bits)

    def accumulate(self, bits: np.ndarray) -> np.ndarray:
        """Output accumulator ``(n,)`` int64 (scale ``2**(2*frac_bits)``)."""
        bits = np.asarray(bits)
        if bits.ndim != 2 or bits.shape[1] != 9:
            raise InputError(f"fixed-point MLP: expected (n, 9) window bits, got {bits.shape}")
        a2 = self.hidden(bits) @ self.w2 + (self.b2 << self.fmt.frac_bits)
        return saturate(a2, 2 * self.fmt.accumulator_bits)

    def classify(self, bits: np.ndarray) -> np.ndarray:
        """Edge decision ``(n,)`` uint8 {0,1}."""
        return (self.accumulate(bits) > 0).astype(np.uint8)

    def lut(self) -> np.ndarray:
        return self.classify(all_patterns())


def int_bits_needed(net: EdgeMLP) -> int:
    """Integer bits (with sign) that hold every weight and bias of ``net`` and the value 1."""
    peak = max(1.0, float(np.abs(np.concatenate([net.w1.ravel(), net.b1, net.w2, [net.b2]])).max()))
    return math.floor(math.log2(peak)) + 2


@dataclass(frozen=True)
class FlipRow:
    word_bits: int
    frac_bits: int
    flips: int
    """Patterns (of 512) whose fixed-point decision differs from the float network's."""
    flipped_codes: tuple[int, ...]


def flip_study(net: EdgeMLP, word_bits: range | list[int] = range(3, 17)) -> list[FlipRow]:
    """For each word length, the float-vs-fixed disagreement over the 512 patterns.

    The integer part is sized to the largest weight (:func:`int_bits_needed`); the remaining
    bits are fractional. A word too short for the integer part gets ``frac_bits = 0`` and
    saturates; the flip count shows what that costs.
    """
    reference = compile_lut(net)
    ib = int_bits_needed(net)
    rows = []
    for wb in word_bits:
        fmt = FixedFormat(word_bits=wb, frac_bits=max(0, wb - ib))
        table = FixedPointMLP.from_float(net, fmt).lut()
        diff = np.flatnonzero(table != reference)
        rows.append(FlipRow(wb, fmt.frac_bits, int(diff.size), tuple(int(c) for c in diff)))
    return rows
