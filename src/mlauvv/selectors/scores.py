"""Decomposable structure scores (BIC, K2) over integer-coded discrete data, in numpy.

Why not pgmpy's scorers directly: they count states with a pandas ``groupby`` per call (~7 ms),
and the genetic algorithm asks for thousands of local scores; ``np.bincount`` over mixed-radix
codes gives the same counts in microseconds. Definitions (``N_jk``: frames with parent
configuration ``j`` and child state ``k``; ``q`` parent configurations, ``r`` child states,
``N`` frames):

* BIC: ``sum_jk N_jk log(N_jk / N_j) - 0.5 log(N) q (r - 1)`` -- identical to pgmpy's ``BIC``;
* K2 (Cooper & Herskovits): ``sum_j [lgamma(r) - lgamma(N_j + r) + sum_k lgamma(N_jk + 1)]``.
  pgmpy 1.1's ``K2`` adds ``lgamma(r)`` also for parent configurations never observed (whose
  true contribution is 0), which rewards parents for the configurations they leave empty; the
  two agree whenever every configuration is observed.

:func:`pgmpy_scorer` wraps these in a pgmpy ``StructureScore`` so that pgmpy's
``HillClimbSearch`` optimises the very same score as the GA.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.special import gammaln

from mlauvv.errors import ConfigError

SCORES = ("bic", "k2")


class DiscreteScore:
    """Local scores of ``codes`` ``(n, m)`` int (column ``i`` in ``0..cards[i]-1``)."""

    def __init__(self, codes: np.ndarray, cards: Sequence[int], kind: str = "bic") -> None:
        if kind not in SCORES:
            raise ConfigError(f"structure score must be one of {list(SCORES)}, got {kind!r}")
        codes = np.asarray(codes, dtype=np.int64)
        if codes.ndim != 2 or codes.shape[1] != len(cards):
            raise ConfigError(f"scores: codes {codes.shape} do not match {len(cards)} cards")
        self.codes, self.cards, self.kind = codes, [int(c) for c in cards], kind
        self.n = codes.shape[0]

    def counts(self, v: int, parents: Sequence[int]) -> np.ndarray:
        """``(q, r)`` counts ``N_jk`` over all ``q`` parent configurations (zeros included)."""
        j = np.zeros(self.n, dtype=np.int64)
        q = 1
        for p in parents:
            j = j * self.cards[p] + self.codes[:, p]
            q *= self.cards[p]
        r = self.cards[v]
        return np.bincount(j * r + self.codes[:, v], minlength=q * r).reshape(q, r)

    def local_score(self, v: int, parents: Sequence[int]) -> float:
        c = self.counts(v, parents).astype(np.float64)
        q, r = c.shape
        nj = c.sum(axis=1)
        if self.kind == "bic":
            with np.errstate(divide="ignore", invalid="ignore"):
                ll = np.where(c > 0, c * np.log(c / nj[:, None]), 0.0).sum()
            return float(ll - 0.5 * math.log(max(self.n, 1)) * q * (r - 1))
        return float((math.lgamma(r) - gammaln(nj + r)).sum() + gammaln(c + 1).sum())


def pgmpy_scorer(score: DiscreteScore, data, state_names):
    """A pgmpy ``StructureScore`` over ``data`` (columns = nodes) delegating to ``score``."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        from pgmpy.estimators import StructureScore

    index = {name: i for i, name in enumerate(data.columns)}

    class _Score(StructureScore):
        def local_score(self, variable, parents):
            return score.local_score(index[variable], [index[p] for p in parents])

    return _Score(data, state_names=state_names)
