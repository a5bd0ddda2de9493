"""Particle resampling schemes, kept in a registry filled by a decorator.

Each scheme maps normalised weights ``w`` (``(M,)`` float64, sum 1) and a
``numpy.random.Generator`` to ``(M,)`` int64 ancestor indices in ascending order. Every scheme
is tested against its textbook definition (``tests/test_fusion.py``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from mlauvv.errors import ConfigError, InputError, UnknownPluginError

Resampler = Callable[[np.ndarray, np.random.Generator], np.ndarray]
RESAMPLERS: dict[str, Resampler] = {}


def _register(name: str) -> Callable[[Resampler], Resampler]:
    def deco(fn: Resampler) -> Resampler:
        if name in RESAMPLERS:
            raise ConfigError(f"resampler {name!r} defined twice")
        RESAMPLERS[name] = fn
        return fn

    return deco


def get_resampler(name: str) -> Resampler:
    """The scheme called ``name``; :class:`UnknownPluginError` lists the valid ones."""
    try:
        return RESAMPLERS[name]
    except KeyError:
        raise UnknownPluginError("resampler", name, sorted(RESAMPLERS)) from None


def _cumulative(weights: np.ndarray) -> np.ndarray:
    w = np.asarray(weights, dtype=float)
    if w.ndim != 1 or w.size == 0:
        raise InputError(f"resampling: weights must be a non-empty 1-D array, got {w.shape}")
    c = np.cumsum(w)
    # Round-off can leave the last sum a hair below 1, which would let u ~ 1 fall off the end.
    c[-1] = 1.0
    return c


def _pick(cumulative: np.ndarray, u: np.ndarray) -> np.ndarray:
    # Index j with C[j-1] <= u < C[j]: the particle whose weight interval holds u.
    idx = np.searchsorted(cumulative, u, side="right")
    return np.minimum(idx, cumulative.size - 1).astype(np.int64)


@_register("systematic")
def systematic(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Systematic resampling (paper, step 4): ``u_k = ((k - 1) + u~) / M``, one ``u~ ~ U(0,1)``.

    Particle ``j`` gets ``m_j = #{k : u_k in [C_{j-1}, C_j)}`` copies.
    """
    c = _cumulative(weights)
    m = c.size
    u = (np.arange(m) + rng.random()) / m
    return _pick(c, u)


@_register("stratified")
def stratified(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Stratified resampling: ``u_k = ((k - 1) + u~_k) / M`` with one ``u~_k`` per stratum."""
    c = _cumulative(weights)
    m = c.size
    u = (np.arange(m) + rng.random(m)) / m
    return _pick(c, u)


@_register("multinomial")
def multinomial(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Multinomial resampling: ``M`` independent draws from the categorical of ``weights``."""
    c = _cumulative(weights)
    return np.sort(_pick(c, rng.random(c.size)))


@_register("residual")
def residual(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Residual resampling: ``floor(M w_j)`` copies of each particle, then the remaining
    ``R = M - sum floor(M w)`` drawn multinomially from residuals ``(M w - floor(M w)) / R``.

    (filterpy's version uses ``w - floor(M w)`` as residuals, which is wrong.)
    """
    w = np.asarray(weights, dtype=float)
    c = _cumulative(w)
    m = c.size
    scaled = m * w
    copies = np.floor(scaled).astype(np.int64)
    det = np.repeat(np.arange(m, dtype=np.int64), copies)
    rest = m - det.size
    if rest == 0:
        return det
    res = scaled - copies
    cres = _cumulative(res / res.sum())
    drawn = _pick(cres, rng.random(rest))
    return np.sort(np.concatenate([det, drawn]))


def effective_sample_size(weights: np.ndarray) -> float:
    """Kish's effective sample size ``1 / sum w^2`` of normalised weights."""
    w = np.asarray(weights, dtype=float)
    return float(1.0 / np.dot(w, w))
