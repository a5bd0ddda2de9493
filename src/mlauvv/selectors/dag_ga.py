"""A genetic algorithm over DAGs for Bayesian-network structure learning.

An individual is a boolean adjacency matrix ``A`` ``(m, m)`` (``A[u, v]``: edge ``u -> v``).
Every operator returns an acyclic graph with in-degrees <= ``max_indegree`` given acyclic
parents, so no repair step or rejection is needed:

* **add** ``u -> v`` only if ``v`` does not already reach ``u``;
* **delete** any edge;
* **reverse** ``u -> v`` only if no other path ``u ~> v`` exists;
* **crossover** (order-consistent): the child takes each node's parent set from either parent
  but keeps only the parents that come earlier in a topological order of the first parent, so
  every child edge agrees with one order.

Fitness is a decomposable score ``sum_v local_score(v, parents(v))`` (BIC or K2, higher is
better), cached per ``(v, parents)``. Selection is by tournament, with elitism so that the best
score never decreases between generations. All randomness comes from the injected Generator.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import networkx as nx
import numpy as np

from mlauvv.errors import ConfigError

LocalScore = Callable[[int, tuple[int, ...]], float]


def _graph(A: np.ndarray) -> nx.DiGraph:
    return nx.from_numpy_array(np.asarray(A, dtype=bool), create_using=nx.DiGraph)


def reaches(A: np.ndarray, src: int, dst: int) -> bool:
    """True when a directed path ``src ~> dst`` (``src != dst``) exists in adjacency ``A``."""
    return bool(nx.has_path(_graph(A), src, dst))


def is_acyclic(A: np.ndarray) -> bool:
    """Whether adjacency ``A`` is a directed acyclic graph."""
    return bool(nx.is_directed_acyclic_graph(_graph(A)))


def topological_order(A: np.ndarray) -> list[int] | None:
    """The topological order of ``A`` that takes the smallest ready node first (so it is
    deterministic), or None if ``A`` has a cycle."""
    try:
        return [int(v) for v in nx.lexicographical_topological_sort(_graph(A))]
    except nx.NetworkXUnfeasible:
        return None


def random_dag(m: int, max_indegree: int, rng: np.random.Generator, p: float = 0.3) -> np.ndarray:
    """A random DAG: edges only forward along a random node order, each with probability ``p``."""
    order = rng.permutation(m)
    A = np.zeros((m, m), dtype=bool)
    for j in range(1, m):
        v = order[j]
        cand = order[:j][rng.random(j) < p]
        if cand.size > max_indegree:
            cand = rng.choice(cand, size=max_indegree, replace=False)
        A[cand, v] = True
    return A


def mutate(A: np.ndarray, max_indegree: int, rng: np.random.Generator) -> np.ndarray:
    """One add / delete / reverse move (tried in a random order until one applies)."""
    m = A.shape[0]
    B = A.copy()
    edges = np.argwhere(B)
    for op in rng.permutation(3):
        if op == 0:  # add
            for _ in range(4 * m):
                u, v = (int(x) for x in rng.choice(m, size=2, replace=False))
                if (
                    not B[u, v]
                    and not B[v, u]
                    and B[:, v].sum() < max_indegree
                    and not reaches(B, v, u)
                ):
                    B[u, v] = True
                    return B
        elif op == 1 and len(edges):  # delete
            u, v = edges[rng.integers(len(edges))]
            B[u, v] = False
            return B
        elif op == 2 and len(edges):  # reverse
            for i in rng.permutation(len(edges))[: 2 * m]:
                u, v = (int(x) for x in edges[i])
                B[u, v] = False
                if B[:, u].sum() < max_indegree and not reaches(B, u, v):
                    B[v, u] = True
                    return B
                B[u, v] = True
    return B


def crossover(A: np.ndarray, B: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Order-consistent uniform crossover of parent sets (see module docstring)."""
    order = topological_order(A)
    if order is None:  # pragma: no cover - callers only hold DAGs
        raise ConfigError("crossover: first parent is not acyclic")
    rank = np.empty(A.shape[0], dtype=np.int64)
    rank[order] = np.arange(A.shape[0])
    C = np.zeros_like(A)
    take_b = np.asarray(rng.random(A.shape[0]) < 0.5)
    for v in range(A.shape[0]):
        parents = np.flatnonzero(B[:, v] if take_b[v] else A[:, v])
        C[parents[rank[parents] < rank[v]], v] = True
    return C


@dataclass
class GAResult:
    best: np.ndarray
    best_score: float
    history: list[float] = field(default_factory=list)
    """Best score after each generation (non-decreasing)."""
    evaluations: int = 0


class DagGA:
    """Maximise a decomposable score over DAGs of ``m`` nodes.

    ``seeds`` are DAGs put into the first population (e.g. empty, naive Bayes); the rest is
    random. ``patience`` stops early after that many generations without improvement.
    """

    def __init__(
        self,
        *,
        m: int,
        local_score: LocalScore,
        rng: np.random.Generator,
        population: int = 30,
        generations: int = 40,
        max_indegree: int = 3,
        crossover_rate: float = 0.7,
        mutation_rate: float = 0.5,
        elite: int = 2,
        tournament: int = 3,
        patience: int = 10,
    ) -> None:
        if m < 1 or population < 2 or generations < 0 or max_indegree < 0:
            raise ConfigError(
                f"GA: need m >= 1, population >= 2, generations >= 0, max_indegree >= 0; got "
                f"m={m}, population={population}, generations={generations}, max_indegree={max_indegree}"
            )
        if not 0 <= elite < population or tournament < 1:
            raise ConfigError("GA: need 0 <= elite < population and tournament >= 1")
        self.m, self.local_score, self.rng = m, local_score, rng
        self.population, self.generations = population, generations
        self.max_indegree, self.elite, self.tournament = max_indegree, elite, tournament
        self.crossover_rate, self.mutation_rate, self.patience = (
            crossover_rate,
            mutation_rate,
            patience,
        )
        self._cache: dict[tuple[int, tuple[int, ...]], float] = {}

    def score(self, A: np.ndarray) -> float:
        total = 0.0
        for v in range(self.m):
            key = (v, tuple(np.flatnonzero(A[:, v]).tolist()))
            s = self._cache.get(key)
            if s is None:
                s = float(self.local_score(*key))
                self._cache[key] = s
            total += s
        return total

    def _pick(self, pop: list[np.ndarray], fit: np.ndarray) -> np.ndarray:
        idx = self.rng.choice(len(pop), size=min(self.tournament, len(pop)), replace=False)
        return pop[int(idx[np.argmax(fit[idx])])]

    def run(self, seeds: Sequence[np.ndarray] = ()) -> GAResult:
        pop = [s.astype(bool).copy() for s in seeds if is_acyclic(s)][: self.population]
        while len(pop) < self.population:
            pop.append(random_dag(self.m, self.max_indegree, self.rng))
        fit = np.array([self.score(A) for A in pop])
        history = [float(fit.max())]
        stale = 0
        for _ in range(self.generations):
            order = np.argsort(-fit, kind="stable")
            nxt = [pop[i] for i in order[: self.elite]]
            while len(nxt) < self.population:
                a = self._pick(pop, fit)
                child = (
                    crossover(a, self._pick(pop, fit), self.rng)
                    if self.rng.random() < self.crossover_rate
                    else a.copy()
                )
                if self.rng.random() < self.mutation_rate:
                    child = mutate(child, self.max_indegree, self.rng)
                nxt.append(child)
            pop = nxt
            fit = np.array([self.score(A) for A in pop])
            best = float(fit.max())
            stale = stale + 1 if best <= history[-1] + 1e-12 else 0
            history.append(max(best, history[-1]))
            if stale >= self.patience:
                break
        i = int(np.argmax(fit))
        return GAResult(
            best=pop[i].copy(),
            best_score=float(fit[i]),
            history=history,
            evaluations=len(self._cache),
        )
