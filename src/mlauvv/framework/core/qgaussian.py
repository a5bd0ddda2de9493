"""Tsallis q-Gaussian densities (eqs. 6-8 of the NExt-PF paper), as log-densities.

For a scale ``sigma`` and ``u = x / sigma`` the q-Gaussian is::

    p_q(x) = alpha_q / sigma * [1 - (1 - q) / (3 - q) * u**2] ** (1 / (1 - q))

* ``q > 1`` (eq. 6): ``alpha_q^+ = sqrt((q-1)/(pi(3-q))) G(1/(q-1)) / G((3-q)/(2(q-1)))``; heavy
  tails; identical to Student's t with ``nu = (3 - q)/(q - 1)`` degrees of freedom and scale
  ``sigma``. Not normalisable for ``q >= 3``.
* ``q = 1`` (eq. 7): the Gaussian ``N(0, sigma**2)`` (the limit of both branches).
* ``q < 1`` (eq. 8): ``alpha_q^- = sqrt((1-q)/(pi(3-q))) G((5-3q)/(2(1-q))) / G((2-q)/(1-q))``;
  compact support ``|x| < sigma * sqrt((3-q)/(1-q))``, zero outside.

The paper prints eq. 8 with the exponent ``1/(q-1)``; its normaliser ``alpha_q^-`` integrates
``[.]**(1/(1-q))`` to one (and the density must vanish, not diverge, at the support's edge), so
the exponent used here is ``1/(1-q)`` for every ``q``: the printed sign is a typo.

``sigma`` is the q-Gaussian's own scale (the escort standard deviation of the paper), which is
the standard deviation only at ``q = 1``.
"""

from __future__ import annotations

import math

import numpy as np

from mlauvv.errors import ConfigError, InputError

Q_MIN = 0.0
Q_MAX = 3.0
_Q_GAUSS_TOL = 1e-7  # |q - 1| below this uses the closed-form Gaussian (the limit), for accuracy


def check_q(q: float) -> float:
    """Return ``q`` as float, refusing values outside ``[0, 3)`` with a :class:`ConfigError`."""
    q = float(q)
    if not (math.isfinite(q) and Q_MIN <= q < Q_MAX):
        raise ConfigError(f"q-Gaussian: q must be in [0, 3) (not normalisable at q >= 3), got {q}")
    return q


def log_normaliser(q: float) -> float:
    """``log(alpha_q)`` for unit scale (``sigma = 1``)."""
    q = check_q(q)
    if abs(q - 1.0) < _Q_GAUSS_TOL:
        return -0.5 * math.log(2.0 * math.pi)
    if q > 1.0:
        return (
            0.5 * math.log((q - 1.0) / (math.pi * (3.0 - q)))
            + math.lgamma(1.0 / (q - 1.0))
            - math.lgamma((3.0 - q) / (2.0 * (q - 1.0)))
        )
    return (
        0.5 * math.log((1.0 - q) / (math.pi * (3.0 - q)))
        + math.lgamma((5.0 - 3.0 * q) / (2.0 * (1.0 - q)))
        - math.lgamma((2.0 - q) / (1.0 - q))
    )


def support_halfwidth(q: float, sigma: float = 1.0) -> float:
    """Half-width of the support: ``sigma * sqrt((3-q)/(1-q))`` for ``q < 1``, else ``inf``."""
    q = check_q(q)
    if q >= 1.0 - _Q_GAUSS_TOL:
        return math.inf
    return float(sigma) * math.sqrt((3.0 - q) / (1.0 - q))


def log_kernel(u: np.ndarray, q: float) -> np.ndarray:
    """Unnormalised log-density ``(1/(1-q)) log(1 - (1-q)/(3-q) u^2)`` of unit-scale ``u``.

    ``u``: float array of any shape. Returns float64 of the same shape; ``-inf`` outside the
    compact support of ``q < 1``.
    """
    q = check_q(q)
    u2 = np.square(np.asarray(u, dtype=float))
    if abs(q - 1.0) < _Q_GAUSS_TOL:
        return -0.5 * u2
    arg = -(1.0 - q) / (3.0 - q) * u2
    if q > 1.0:
        return np.log1p(arg) / (1.0 - q)  # arg >= 0: always finite
    inside = arg > -1.0
    # log1p(-1) is -inf and below it NaN: both mean "outside the support", density 0.
    safe = np.where(inside, arg, 0.0)
    return np.where(inside, np.log1p(safe) / (1.0 - q), -np.inf)


def logpdf(x: np.ndarray, q: float, sigma: float = 1.0) -> np.ndarray:
    """Log-density of the 1-D q-Gaussian of scale ``sigma`` at ``x`` (any shape, float64)."""
    sigma = float(sigma)
    if not (math.isfinite(sigma) and sigma > 0):
        raise InputError(f"q-Gaussian: sigma must be positive and finite, got {sigma}")
    return log_normaliser(q) - math.log(sigma) + log_kernel(np.asarray(x, dtype=float) / sigma, q)


def pdf(x: np.ndarray, q: float, sigma: float = 1.0) -> np.ndarray:
    """Density of the 1-D q-Gaussian (``exp`` of :func:`logpdf`)."""
    return np.exp(logpdf(x, q, sigma))


def logpdf_2d(innovation: np.ndarray, covariance: np.ndarray, q: float) -> np.ndarray:
    """Log-likelihood of 2-D innovations under a whitened product of 1-D q-Gaussians.

    ``innovation``: ``(N, 2)`` float (fix minus particle position). ``covariance``: ``(2, 2)``
    symmetric positive definite, the q-covariance (``sigma**2`` per whitened axis). The
    innovation is whitened by the Cholesky factor ``L`` of ``covariance`` and each whitened axis
    gets eqs. 6-8 with ``sigma = 1``; the Jacobian ``-log det L`` keeps the 2-D density
    normalised. Returns ``(N,)`` float64, ``-inf`` outside the support (``q < 1``).
    """
    z = np.asarray(innovation, dtype=float)
    if z.ndim != 2 or z.shape[1] != 2:
        raise InputError(f"q-Gaussian: innovation must be (N, 2), got {z.shape}")
    cov = np.asarray(covariance, dtype=float)
    a2, b, c = cov[0, 0], cov[1, 0], cov[1, 1]
    if not (np.all(np.isfinite(cov)) and a2 > 0 and a2 * c - b * b > 0):
        raise InputError(f"q-Gaussian: covariance must be positive definite, got {cov.tolist()}")
    # Closed-form 2x2 Cholesky: cheaper than np.linalg for the per-step hot path.
    l00 = math.sqrt(a2)
    l10 = b / l00
    l11 = math.sqrt(c - l10 * l10)
    u0 = z[:, 0] / l00
    u1 = (z[:, 1] - l10 * u0) / l11
    return 2.0 * log_normaliser(q) - math.log(l00 * l11) + log_kernel(u0, q) + log_kernel(u1, q)
