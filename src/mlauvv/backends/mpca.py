"""MPCA, the Multiple Particle Collision Algorithm, and the edge-MLP topology search built on it.

The first paper chose its MLP (Table 1) with MPCA (Luz, Becceneri and Campos Velho, 2008; used
for network design by Anochi and Campos Velho, 2014). Our version minimises ``f`` over the unit
cube ``[0, 1]^d`` (a :class:`SearchSpace` decodes points into parameters) with ``n_particles``
particles; every objective call counts against ``budget``. One step of a particle at ``x``:

1. **Collision**: a candidate ``x'``, by default uniform in the cube (PCA's perturbation
   ``x + (u - x) R - (x - l)(1 - R)`` is exactly that); ``collision="local"`` draws it in a box
   of 2.5 times the exploration radius around ``x`` instead.
2. **Absorption** if ``f(x') < f(x)``: the particle moves to ``x'`` and **explores** around it.
3. Otherwise **scattering** with probability ``p = 1 - f_best / f(x)``: a particle far worse
   than the best jumps to a fresh uniform point (evaluated); one at the best never does. With
   probability ``1 - p`` it explores around ``x``. PCA's own rule uses the failed candidate,
   ``p = 1 - f_best / f(x')`` (``scatter_on="candidate"``): where most of the cube is far
   worse than the best, it scatters almost every step, even a particle sitting on the best,
   so little budget goes to refining the best (on a smooth 4-D bowl at 100 evaluations it
   beat random search on 31 of 50 seeds, the default rule on 50 of 50; on the edge-MLP
   functional the two rules do alike, see ``docs/hardware.md``).
   ``cooling=True`` multiplies ``p`` by the unspent share of the budget.

**Exploration** is ``n_explore`` small perturbations, each uniform in the box of half-width
``r`` around the particle (clipped to the cube), kept when better. **Schedule**: ``r`` shrinks
geometrically with the share ``t`` of the budget spent, ``r = r_start (r_end / r_start)^t``
(defaults 0.2 -> 0.02: wide steps early, fine ones late). **Blackboard**: every ``sync_every``
particle steps all particles move to the best point found so far (the "multiple" in MPCA).

The RNG is injected; the same seed, objective and budget give the same search.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from mlauvv.backends.binary import N_PATTERNS, all_patterns, edge_label
from mlauvv.backends.mlp import TARGET, EdgeMLP, train_edge_mlp
from mlauvv.errors import ConfigError


@dataclass
class SearchResult:
    x: np.ndarray
    """Best point of the unit cube."""
    f: float
    evaluations: int
    history: list[float] = field(default_factory=list)
    """Best objective value after each evaluation (non-increasing)."""


class _Budget:
    """Counts objective calls, tracks the best, stops the search when spent."""

    def __init__(self, objective: Callable[[np.ndarray], float], budget: int) -> None:
        self.objective, self.budget = objective, budget
        self.used, self.best_x, self.best_f = 0, None, np.inf
        self.history: list[float] = []

    @property
    def spent(self) -> bool:
        return self.used >= self.budget

    def __call__(self, x: np.ndarray) -> float:
        f = float(self.objective(x))
        if not np.isfinite(f):
            f = np.inf  # a diverged candidate is simply the worst
        self.used += 1
        if f < self.best_f:
            self.best_x, self.best_f = x.copy(), f
        self.history.append(self.best_f)
        return f

    def result(self) -> SearchResult:
        return SearchResult(self.best_x, self.best_f, self.used, self.history)


def _check(dim: int, budget: int) -> None:
    if not (isinstance(dim, int) and dim >= 1 and isinstance(budget, int) and budget >= 1):
        raise ConfigError(f"search needs dim >= 1 and budget >= 1 (ints), got {dim}, {budget}")


def random_search(
    objective: Callable[[np.ndarray], float], dim: int, *, rng: np.random.Generator, budget: int
) -> SearchResult:
    """The baseline: ``budget`` independent uniform points of the unit cube."""
    _check(dim, budget)
    ev = _Budget(objective, budget)
    while not ev.spent:
        ev(rng.random(dim))
    return ev.result()


def mpca(
    objective: Callable[[np.ndarray], float],
    dim: int,
    *,
    rng: np.random.Generator,
    budget: int,
    n_particles: int = 3,
    n_explore: int = 4,
    r_start: float = 0.2,
    r_end: float = 0.02,
    sync_every: int = 6,
    cooling: bool = False,
    collision: str = "uniform",
    scatter_on: str = "particle",
) -> SearchResult:
    """Minimise ``objective`` over ``[0, 1]^dim`` with MPCA (see the module docstring)."""
    _check(dim, budget)
    if collision not in ("uniform", "local"):
        raise ConfigError(f"mpca: collision must be 'uniform' or 'local', got {collision!r}")
    if not (n_particles >= 1 and n_explore >= 1 and sync_every >= 1 and 0 < r_end <= r_start):
        raise ConfigError(
            "mpca: need n_particles, n_explore, sync_every >= 1 and 0 < r_end <= r_start"
        )
    ev = _Budget(objective, budget)

    def radius() -> float:
        return r_start * (r_end / r_start) ** (ev.used / budget)

    def explore(x: np.ndarray, fx: float) -> tuple[np.ndarray, float]:
        for _ in range(n_explore):
            if ev.spent:
                break
            r = radius()
            cand = np.clip(x + rng.uniform(-r, r, dim), 0.0, 1.0)
            fc = ev(cand)
            if fc < fx:
                x, fx = cand, fc
        return x, fx

    xs: list[np.ndarray] = []
    fs: list[float] = []
    for _ in range(min(n_particles, budget)):
        xs.append(rng.random(dim))
        fs.append(ev(xs[-1]))
    steps = 0
    while not ev.spent:
        for p in range(len(xs)):
            if ev.spent:
                break
            if collision == "uniform":  # collision: PCA's perturbation, uniform in the cube
                cand = rng.random(dim)
            else:  # "local": a box around the particle, 2.5x the exploration radius
                r = min(0.5, 2.5 * radius())
                cand = np.clip(xs[p] + rng.uniform(-r, r, dim), 0.0, 1.0)
            fc = ev(cand)
            if fc < fs[p]:  # absorption
                xs[p], fs[p] = explore(cand, fc)
            elif not ev.spent:
                ref = fc if scatter_on == "candidate" else fs[p]
                p_scatter = 1.0 - ev.best_f / ref if ref > 0 and np.isfinite(ref) else 1.0
                if cooling:
                    p_scatter *= 1.0 - ev.used / budget
                if rng.random() < p_scatter:  # scattering to a distant point
                    xs[p] = rng.random(dim)
                    fs[p] = ev(xs[p])
                else:
                    xs[p], fs[p] = explore(xs[p], fs[p])
            steps += 1
            if steps % sync_every == 0:  # blackboard: everyone restarts from the best
                xs = [ev.best_x.copy() for _ in xs]
                fs = [ev.best_f for _ in fs]
    return ev.result()


@dataclass(frozen=True)
class Param:
    """One searched parameter: ``kind`` "int" (inclusive range), "log", "float" or "choice"."""

    name: str
    kind: str
    low: float = 0.0
    high: float = 1.0
    choices: tuple = ()

    def decode(self, u: float):
        u = min(max(float(u), 0.0), 1.0)
        if self.kind == "int":
            return int(min(self.high, np.floor(self.low + u * (self.high - self.low + 1))))
        if self.kind == "log":
            return float(np.exp(np.log(self.low) + u * (np.log(self.high) - np.log(self.low))))
        if self.kind == "float":
            return float(self.low + u * (self.high - self.low))
        if self.kind == "choice":
            return self.choices[min(len(self.choices) - 1, int(u * len(self.choices)))]
        raise ConfigError(f"parameter {self.name!r}: unknown kind {self.kind!r}")


@dataclass(frozen=True)
class SearchSpace:
    params: Sequence[Param]

    @property
    def dim(self) -> int:
        return len(self.params)

    def decode(self, x: np.ndarray) -> dict:
        return {p.name: p.decode(u) for p, u in zip(self.params, x, strict=True)}


# --- the edge-MLP topology and training-parameter search ---------------------------------

EDGE_MLP_SPACE = SearchSpace(
    (
        Param("hidden", "int", 1, 24),
        Param("learning_rate", "log", 0.01, 3.0),
        Param("momentum", "float", 0.0, 0.95),
        Param("activation", "choice", choices=("tanh", "logistic")),
    )
)


@dataclass(frozen=True)
class Evaluation:
    params: dict
    value: float
    e_train: float
    e_gen: float
    epochs: int
    network: EdgeMLP


@dataclass(frozen=True)
class EdgeMLPFunctional:
    """The functional MPCA minimises, after Anochi and Campos Velho (2014)::

        J = (rho_train E_train + rho_gen E_gen) / (rho_train + rho_gen)
            * (1 + c_hidden * hidden / hidden_max + c_epochs * epochs / max_epochs)

    ``E_train`` and ``E_gen`` are the mean squared errors (targets +-0.9) on a fixed split of
    the 512 labelled patterns (``train_share`` for training, the rest held out: the network
    must generalise the edge rule to windows it never saw); ``epochs`` is what training used
    (it stops early once all training patterns are right with margin 0.5). Every candidate
    starts from weights drawn with the same ``seed`` (common random numbers), so ``J`` is a
    deterministic function of the parameters and the two searches compare fairly.
    """

    max_epochs: int = 150
    train_share: float = 0.7
    rho_train: float = 1.0
    rho_gen: float = 1.0
    c_hidden: float = 1.0
    c_epochs: float = 1.0
    early_stop: bool = True
    seed: int = 0
    space: SearchSpace = EDGE_MLP_SPACE

    def _split(self) -> tuple[np.ndarray, np.ndarray]:
        order = np.random.default_rng(self.seed).permutation(N_PATTERNS)
        n_train = int(round(self.train_share * N_PATTERNS))  # noqa: RUF046
        return order[:n_train], order[n_train:]

    def evaluate(self, params: dict) -> Evaluation:
        pat, lab = all_patterns(), edge_label(all_patterns())
        tr, ho = self._split()
        res = train_edge_mlp(
            rng=np.random.default_rng(self.seed),
            max_epochs=self.max_epochs,
            margin=0.5 if self.early_stop else np.inf,
            patterns=pat[tr],
            labels=lab[tr],
            **params,
        )
        target = np.where(lab == 1, TARGET, -TARGET)
        y = res.network.output(pat)
        e_train = float(np.mean((y[tr] - target[tr]) ** 2))
        e_gen = float(np.mean((y[ho] - target[ho]) ** 2)) if ho.size else e_train
        error = (self.rho_train * e_train + self.rho_gen * e_gen) / (self.rho_train + self.rho_gen)
        hidden_max = max(p.high for p in self.space.params if p.name == "hidden")
        penalty = 1.0 + self.c_hidden * params["hidden"] / hidden_max
        penalty += self.c_epochs * res.epochs / self.max_epochs
        return Evaluation(params, error * penalty, e_train, e_gen, res.epochs, res.network)

    def __call__(self, x: np.ndarray) -> float:
        return self.evaluate(self.space.decode(x)).value


@dataclass(frozen=True)
class EdgeMLPSearch:
    method: str
    best: Evaluation
    """The best candidate as evaluated by the functional (trained on the split)."""
    search: SearchResult
    network: EdgeMLP
    """The best parameters retrained on all 512 patterns (what is saved and compiled)."""
    accuracy: float
    """Share of the 512 patterns that ``network`` classifies as labelled."""


def search_edge_mlp(
    *,
    rng: np.random.Generator,
    budget: int,
    method: str = "mpca",
    functional: EdgeMLPFunctional | None = None,
    final_epochs: int = 5000,
    **mpca_options,
) -> EdgeMLPSearch:
    """Search the edge MLP's hidden neurons, learning rate, momentum and activation.

    ``method`` is "mpca" or "random" (the baseline, same budget). The winner is retrained on
    all 512 patterns (same initial-weight seed, up to ``final_epochs``, margin 0.5).
    """
    fun = functional if functional is not None else EdgeMLPFunctional()
    if method == "mpca":
        res = mpca(fun, fun.space.dim, rng=rng, budget=budget, **mpca_options)
    elif method == "random":
        res = random_search(fun, fun.space.dim, rng=rng, budget=budget)
    else:
        raise ConfigError(f"unknown search method {method!r}; valid: mpca, random")
    best = fun.evaluate(fun.space.decode(res.x))
    final = train_edge_mlp(
        rng=np.random.default_rng(fun.seed), max_epochs=final_epochs, **best.params
    )
    net = final.network
    net.meta |= {
        "search": {
            "method": method,
            "budget": budget,
            "evaluations": res.evaluations,
            "functional": best.value,
            "e_train": best.e_train,
            "e_gen": best.e_gen,
            "split_epochs": best.epochs,
        }
    }
    return EdgeMLPSearch(method, best, res, net, final.accuracy)
