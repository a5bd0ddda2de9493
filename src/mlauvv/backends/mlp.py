"""The edge MLP of the first paper: 9 binary inputs, one hidden layer, 1 tanh output.

Inputs are the 9 window bits in row-major order (see :mod:`mlauvv.backends.binary`) encoded
as -1 (background) / +1 (foreground) so that tanh units start in their linear range. The
output is a tanh unit; a pixel is an edge when the output is > 0. Training is full-batch
back-propagation of the mean squared error with momentum (Table 1: 18 hidden tanh neurons,
momentum 0.85, learning rate 0.73) on the 512 patterns labelled by
:func:`~mlauvv.backends.binary.edge_label`, with targets +-0.9 (inside tanh's range, so
weights stay finite).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mlauvv.backends.binary import N_INPUTS, all_patterns, edge_label
from mlauvv.errors import ConfigError, InputError

TARGET = 0.9


def _tanh(z: np.ndarray) -> np.ndarray:
    return np.tanh(z)


def _tanh_grad(a: np.ndarray) -> np.ndarray:
    return 1.0 - a * a


def _logistic(z: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-z))


def _logistic_grad(a: np.ndarray) -> np.ndarray:
    return a * (1.0 - a)


# name -> (activation of the pre-activation, its derivative written in terms of the activation)
ACTIVATIONS: dict[str, tuple[Callable[[np.ndarray], np.ndarray], Callable]] = {
    "tanh": (_tanh, _tanh_grad),
    "logistic": (_logistic, _logistic_grad),
}


@dataclass
class EdgeMLP:
    """Weights of a one-hidden-layer MLP over the 9 window bits.

    ``w1`` ``(n_in, n_hidden)``, ``b1`` ``(n_hidden,)``, ``w2`` ``(n_hidden,)``, ``b2`` float;
    float64 throughout. ``meta`` holds provenance (training parameters, accuracy).
    """

    w1: np.ndarray
    b1: np.ndarray
    w2: np.ndarray
    b2: float
    activation: str = "tanh"
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.w1 = np.asarray(self.w1, dtype=np.float64)
        self.b1 = np.asarray(self.b1, dtype=np.float64).reshape(-1)
        self.w2 = np.asarray(self.w2, dtype=np.float64).reshape(-1)
        self.b2 = float(self.b2)
        if self.w1.ndim != 2:
            raise InputError(f"edge MLP: w1 must be 2-D (inputs, hidden), got {self.w1.shape}")
        n_hidden = self.w1.shape[1]
        if self.b1.shape != (n_hidden,) or self.w2.shape != (n_hidden,):
            raise InputError(
                f"edge MLP: inconsistent shapes w1 {self.w1.shape}, b1 {self.b1.shape}, "
                f"w2 {self.w2.shape}"
            )
        if self.activation not in ACTIVATIONS:
            raise ConfigError(
                f"edge MLP: unknown activation {self.activation!r}; valid: {sorted(ACTIVATIONS)}"
            )
        finite = [np.isfinite(a).all() for a in (self.w1, self.b1, self.w2)]
        if not all(finite) or not np.isfinite(self.b2):
            raise InputError("edge MLP: weights must be finite")

    @property
    def n_inputs(self) -> int:
        return int(self.w1.shape[0])

    @property
    def n_hidden(self) -> int:
        return int(self.w1.shape[1])

    @property
    def n_weights(self) -> int:
        return self.w1.size + self.b1.size + self.w2.size + 1

    def require_binary_window(self) -> None:
        """Refuse a network that does not take exactly the 9 binary window inputs."""
        if self.n_inputs != N_INPUTS:
            raise InputError(
                f"edge MLP takes {self.n_inputs} inputs; a 3x3 binary-window edge network "
                f"must take exactly {N_INPUTS}"
            )

    def hidden(self, x: np.ndarray) -> np.ndarray:
        act, _ = ACTIVATIONS[self.activation]
        return act(x @ self.w1 + self.b1)

    def output(self, bits: np.ndarray) -> np.ndarray:
        """Network output in (-1, 1) for ``(..., 9)`` {0,1} window bits -> ``(...)`` float64."""
        bits = np.asarray(bits)
        if bits.shape[-1] != self.n_inputs:
            raise InputError(
                f"edge MLP: inputs have {bits.shape[-1]} values per window, network takes "
                f"{self.n_inputs}"
            )
        x = bits.reshape(-1, self.n_inputs).astype(np.float64) * 2.0 - 1.0
        y = np.tanh(self.hidden(x) @ self.w2 + self.b2)
        return y.reshape(bits.shape[:-1])

    def classify(self, bits: np.ndarray) -> np.ndarray:
        """Edge decision ``output > 0`` for ``(..., 9)`` window bits -> ``(...)`` uint8 {0,1}."""
        return (self.output(bits) > 0).astype(np.uint8)


@dataclass(frozen=True)
class TrainResult:
    network: EdgeMLP
    epochs: int
    mse: float
    accuracy: float
    """Share of the 512 patterns classified as their label."""
    min_margin: float
    """Smallest ``|output|`` over the 512 patterns (distance of the decision from 0)."""


def train_edge_mlp(
    *,
    rng: np.random.Generator,
    hidden: int = 18,
    learning_rate: float = 0.73,
    momentum: float = 0.85,
    activation: str = "tanh",
    max_epochs: int = 3000,
    margin: float = 0.5,
    patterns: np.ndarray | None = None,
    labels: np.ndarray | None = None,
) -> TrainResult:
    """Back-propagation with momentum on the 512 labelled patterns (full batch, MSE loss).

    Stops early once every pattern is classified right with ``|output| >= margin``, so that
    a LUT compiled from the network is insensitive to float rounding. ``rng`` draws the
    initial weights (uniform in +-1/sqrt(fan_in)).
    """
    if not isinstance(hidden, int | np.integer) or hidden < 1:
        raise ConfigError(f"train_edge_mlp: hidden must be a positive int, got {hidden!r}")
    if not (learning_rate > 0 and 0 <= momentum < 1 and max_epochs >= 1):
        raise ConfigError(
            f"train_edge_mlp: need learning_rate > 0, 0 <= momentum < 1, max_epochs >= 1; got "
            f"{learning_rate}, {momentum}, {max_epochs}"
        )
    if activation not in ACTIVATIONS:
        raise ConfigError(f"unknown activation {activation!r}; valid: {sorted(ACTIVATIONS)}")
    pat = all_patterns() if patterns is None else np.asarray(patterns)
    lab = edge_label(pat) if labels is None else np.asarray(labels)
    act, dact = ACTIVATIONS[activation]
    x = pat.astype(np.float64) * 2.0 - 1.0
    t = np.where(lab == 1, TARGET, -TARGET)
    n, n_in = x.shape
    lim1, lim2 = 1.0 / np.sqrt(n_in), 1.0 / np.sqrt(hidden)
    w1 = rng.uniform(-lim1, lim1, (n_in, hidden))
    b1 = rng.uniform(-lim1, lim1, hidden)
    w2 = rng.uniform(-lim2, lim2, hidden)
    b2 = 0.0
    vel: list[Any] = [np.zeros_like(w1), np.zeros_like(b1), np.zeros_like(w2), 0.0]
    epoch = 0
    for epoch in range(1, max_epochs + 1):
        h = act(x @ w1 + b1)
        y = np.tanh(h @ w2 + b2)
        err = y - t
        # Back-propagation of 0.5 * mean(err^2); the output delta uses tanh' = 1 - y^2.
        d_out = err * (1.0 - y * y) / n
        d_hid = np.outer(d_out, w2) * dact(h)
        grads: list[Any] = [x.T @ d_hid, d_hid.sum(axis=0), h.T @ d_out, float(d_out.sum())]
        vel = [momentum * v - learning_rate * g for v, g in zip(vel, grads, strict=True)]
        w1, b1, w2, b2 = w1 + vel[0], b1 + vel[1], w2 + vel[2], b2 + vel[3]
        if epoch % 10 == 0 or epoch == max_epochs:
            y = np.tanh(act(x @ w1 + b1) @ w2 + b2)
            if not np.isfinite(y).all():
                break  # diverged (too large a learning rate): report what we have
            if ((y > 0) == (lab == 1)).all() and np.abs(y).min() >= margin:
                break
    net = EdgeMLP(
        w1=np.nan_to_num(w1),
        b1=np.nan_to_num(b1),
        w2=np.nan_to_num(w2),
        b2=float(np.nan_to_num(b2)),
        activation=activation,
    )
    y = net.output(pat)
    res = TrainResult(
        network=net,
        epochs=epoch,
        mse=float(np.mean((y - t) ** 2)),
        accuracy=float(np.mean((y > 0) == (lab == 1))),
        min_margin=float(np.abs(y).min()),
    )
    net.meta = {
        "hidden": int(hidden),
        "learning_rate": float(learning_rate),
        "momentum": float(momentum),
        "activation": activation,
        "epochs": res.epochs,
        "mse": res.mse,
        "accuracy": res.accuracy,
        "min_margin": res.min_margin,
        "labelling_rule": "edge iff centre = 1 and any 4-neighbour = 0 (image borders: replicate padding)",
    }
    return res
