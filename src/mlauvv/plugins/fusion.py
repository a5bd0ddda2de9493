"""Fusers: combine visual-odometry displacements with absolute vision fixes.

Role (space ``fusers``), one object per flight::

    fuser = registries().fusers.create("nextpf", q=2.57, n_particles=1000)
    fuser.initialize(position, covariance, rng=np.random.default_rng(seed))
    for each frame after the first:
        est = fuser.step(vo_measurement, fix_or_None)   # = predict(vo); update(fix); estimate()

``predict(displacement)`` takes a ``Measurement(kind="displacement")`` in map metres;
``update(fix)`` a ``Measurement(kind="absolute")``; both accept invalid measurements (they are
skipped, with the reason in the returned status). ``estimate()`` returns a
:class:`FusionEstimate`. Replay (``framework/replay.py``) calls exactly the same ``step`` on the
logged measurements, so that a fuser given the same parameters, seed and inputs reproduces the
logged estimates bit for bit. A fuser must draw randomness only from the Generator handed to
``initialize``.

The state is the 2-D position (easting, northing). Heading is not a particle dimension: the
navigator turns VO into map metres with its heading prior (see ``plugins/vo.py``), and a
position-only state keeps the likelihood of a position fix well posed.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mlauvv.errors import ConfigError, InputError
from mlauvv.framework.core.base import derived_signature
from mlauvv.framework.core.hookspecs import hookimpl
from mlauvv.framework.core.qgaussian import check_q, logpdf_2d, support_halfwidth
from mlauvv.framework.core.resampling import effective_sample_size, get_resampler
from mlauvv.framework.core.roles import (  # re-exported: the role's contract and result type
    FuserBase,
    FusionEstimate,
)
from mlauvv.framework.core.types import Measurement


def _chol2(c: np.ndarray) -> np.ndarray | None:
    """Lower Cholesky factor of a symmetric 2x2 matrix, None unless positive definite.

    Closed form: ``np.linalg.cholesky`` costs more than the rest of a 1,000-particle predict.
    """
    a, b, d = float(c[0, 0]), float(c[1, 0]), float(c[1, 1])
    if not (a > 0 and a * d - b * b > 0):
        return None
    l00 = math.sqrt(a)
    l10 = b / l00
    return np.array([[l00, 0.0], [l10, math.sqrt(d - l10 * l10)]])


def _check_cov(cov: Any, what: str) -> np.ndarray:
    c = np.asarray(cov, dtype=float)
    if c.shape != (2, 2) or not np.all(np.isfinite(c)):
        raise InputError(f"{what}: covariance must be a finite 2x2 array, got {c.shape}")
    c = 0.5 * (c + c.T)
    # Symmetric 2x2: positive definite iff the leading entry and the determinant are > 0.
    if not (c[0, 0] > 0 and c[0, 0] * c[1, 1] - c[0, 1] * c[1, 0] > 0):
        raise InputError(f"{what}: covariance must be positive definite, got {c.tolist()}")
    return c


class NextPF(FuserBase):
    """Non-extensive particle filter (NExt-PF): q-Gaussian likelihood of the absolute fix.

    Parameters
    ----------
    q : float in [0, 3)
        Tsallis non-extensivity (eqs. 6-8): 1 is the Gaussian PF, < 1 compact support,
        > 1 Student-t tails (the paper's best is 2.57).
    n_particles : particles ``M``.
    process_noise : std (m) added per axis at every prediction (paper: N(0, 1)), on top of the
        displacement's own covariance.
    lost_sigma : std (m) per axis of the motion assumed when the VO displacement is invalid
        (the particles diffuse around where they were).
    fix_sigma : std (m) per axis used for a fix that carries no covariance.
    resample_threshold : resample when ESS < threshold * M (0 never, 1 always).
    resampler : a scheme of :mod:`mlauvv.framework.core.resampling` (``systematic`` as in the paper).
    reinit_after : a fix whose support (q < 1) holds no particle is rejected; after this many
        consecutive rejections the particles are re-seeded around the fix (the filter is lost).
        0 never re-seeds.
    """

    def __init__(
        self,
        *,
        q: float = 2.57,
        n_particles: int = 1000,
        process_noise: float = 1.0,
        lost_sigma: float = 10.0,
        fix_sigma: float = 5.0,
        resample_threshold: float = 0.5,
        resampler: str = "systematic",
        reinit_after: int = 3,
    ) -> None:
        self.q = q
        self.n_particles = n_particles
        self.process_noise = process_noise
        self.lost_sigma = lost_sigma
        self.fix_sigma = fix_sigma
        self.resample_threshold = resample_threshold
        self.resampler = resampler
        self.reinit_after = reinit_after

    def _validate(self) -> None:
        check_q(self.q)
        if int(self.n_particles) != self.n_particles or self.n_particles < 2:
            raise ConfigError(f"fuser {self.name!r}: n_particles must be an integer >= 2")
        for k in ("process_noise", "lost_sigma", "fix_sigma"):
            v = float(getattr(self, k))
            if not (math.isfinite(v) and v >= 0) or (k == "fix_sigma" and v == 0):
                raise ConfigError(f"fuser {self.name!r}: {k} must be finite and >= 0, got {v}")
        if not 0 <= self.resample_threshold <= 1:
            raise ConfigError(f"fuser {self.name!r}: resample_threshold must be in [0, 1]")
        if int(self.reinit_after) != self.reinit_after or self.reinit_after < 0:
            raise ConfigError(f"fuser {self.name!r}: reinit_after must be an integer >= 0")
        get_resampler(self.resampler)

    def initialize(self, position, covariance=None, *, rng: np.random.Generator) -> None:
        """Draw ``M`` particles from ``N(position, covariance)`` (default ``5 I``, the paper's
        prior variance) with equal weights. ``rng`` is kept for every later draw."""
        self._validate()
        if not isinstance(rng, np.random.Generator):
            raise InputError(f"fuser {self.name!r}: rng must be a numpy.random.Generator")
        pos = np.asarray(position, dtype=float).reshape(-1)
        if pos.shape != (2,) or not np.all(np.isfinite(pos)):
            raise InputError(f"fuser {self.name!r}: initial position must be 2 finite numbers")
        cov = _check_cov(5.0 * np.eye(2) if covariance is None else covariance, "initialize")
        self.rng_ = rng
        self.resample_fn_ = get_resampler(self.resampler)
        self._seed(pos, cov)
        self.rejections_ = 0
        self.last_resampled_ = False
        self.initialised_ = True

    def _seed(self, pos: np.ndarray, cov: np.ndarray) -> None:
        m = int(self.n_particles)
        chol = _chol2(cov)
        assert chol is not None  # _check_cov made cov positive definite
        self.particles_ = pos + self.rng_.standard_normal((m, 2)) @ chol.T
        self.logw_ = np.full(m, -math.log(m))

    def predict(self, displacement: Measurement) -> None:
        """Move every particle by the displacement plus noise ``N(0, C_vo + process_noise^2 I)``;
        an invalid displacement diffuses the particles by ``lost_sigma`` instead."""
        self._require_init()
        self._check_kind(displacement, "displacement", f"fuser {self.name!r} predict")
        m = self.particles_.shape[0]
        noise = self.rng_.standard_normal((m, 2))
        if displacement.valid:
            cov = np.eye(2) * float(self.process_noise) ** 2
            if displacement.covariance is not None:
                cov = cov + displacement.covariance
            chol = _chol2(cov)
            if chol is not None:
                noise = noise @ chol.T
            else:  # process_noise = 0 and no VO covariance: move rigidly
                noise = noise * 0.0
            self.particles_ += displacement.position + noise
        else:
            self.particles_ += noise * float(self.lost_sigma)

    def update(self, fix: Measurement) -> str:
        """Weight particles by the q-Gaussian likelihood of ``fix``; resample if ESS is low.

        Returns the status string. With ``q < 1`` a fix whose compact support holds no particle
        (all likelihoods zero) leaves the weights unchanged (status ``fix-outside-support``);
        after ``reinit_after`` such fixes in a row the particles are re-seeded from
        ``N(fix, fix covariance)`` (status ``reinitialised``).
        """
        self._require_init()
        self._check_kind(fix, "absolute", f"fuser {self.name!r} update")
        self.last_resampled_ = False
        if not fix.valid:
            return f"no-fix: {fix.reason}"
        cov = fix.covariance
        if cov is None:
            cov = np.eye(2) * float(self.fix_sigma) ** 2
        cov = _check_cov(cov, f"fuser {self.name!r} fix from {fix.source!r}")
        loglik = logpdf_2d(fix.position - self.particles_, cov, self.q)
        logw = self.logw_ + loglik
        top = logw.max()
        if not np.isfinite(top):
            self.rejections_ += 1
            if self.reinit_after and self.rejections_ >= self.reinit_after:
                self._seed(fix.position, cov)
                self.rejections_ = 0
                return "reinitialised"
            return "fix-outside-support"
        self.rejections_ = 0
        # Normalise in log space (log-sum-exp) so that tiny likelihoods do not underflow.
        logw = logw - (top + math.log(np.exp(logw - top).sum()))
        self.logw_ = logw
        w = np.exp(logw)
        m = w.size
        if effective_sample_size(w) < float(self.resample_threshold) * m:
            idx = self.resample_fn_(w, self.rng_)
            self.particles_ = self.particles_[idx]
            self.logw_ = np.full(m, -math.log(m))
            self.last_resampled_ = True
        return "updated"

    def estimate(self) -> FusionEstimate:
        """Weighted mean and covariance of the particles."""
        self._require_init()
        w = np.exp(self.logw_)
        mean = w @ self.particles_
        d = self.particles_ - mean
        cov = (d * w[:, None]).T @ d
        return FusionEstimate(
            mean=mean,
            covariance=0.5 * (cov + cov.T),
            ess=effective_sample_size(w),
            n_particles=int(w.size),
        )

    def summary(self, *, max_particles: int = 0) -> dict[str, Any]:
        out = super().summary()
        out["q"] = float(self.q)
        out["support_halfwidth_sigma"] = support_halfwidth(self.q)
        if max_particles > 0:
            # Every k-th particle: deterministic, so logging never consumes the filter's RNG.
            k = max(1, self.particles_.shape[0] // int(max_particles))
            out["particles"] = self.particles_[::k][:max_particles].tolist()
            out["log_weights"] = self.logw_[::k][:max_particles].tolist()
        return out


class GaussianPF(NextPF):
    """The standard particle filter: NExt-PF with ``q = 1`` (Gaussian likelihood, eq. 7)."""

    def __init__(self, **params: Any) -> None:
        # NExt-PF's parameters but q, which is 1: one list of parameters, kept by NextPF.
        super().__init__(q=1.0, **params)

    # get_params, the registry's checks and help text read NextPF's signature without q.
    __init__.__signature__ = derived_signature(  # type: ignore[attr-defined]
        NextPF.__init__, without=("q",)
    )


class KalmanFuser(FuserBase):
    """Linear Kalman filter on position: predict by the displacement, update by the fix.

    ``use_fixes=False`` turns it into dead reckoning (VO alone), the baseline of Table 3.
    """

    def __init__(
        self,
        *,
        process_noise: float = 1.0,
        lost_sigma: float = 10.0,
        fix_sigma: float = 5.0,
        use_fixes: bool = True,
    ) -> None:
        self.process_noise = process_noise
        self.lost_sigma = lost_sigma
        self.fix_sigma = fix_sigma
        self.use_fixes = use_fixes

    def initialize(self, position, covariance=None, *, rng: np.random.Generator) -> None:
        """Start at ``position`` with ``covariance`` (default ``5 I``); ``rng`` is unused."""
        for k in ("process_noise", "lost_sigma", "fix_sigma"):
            v = float(getattr(self, k))
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"fuser {self.name!r}: {k} must be finite and >= 0")
        pos = np.asarray(position, dtype=float).reshape(-1)
        if pos.shape != (2,) or not np.all(np.isfinite(pos)):
            raise InputError(f"fuser {self.name!r}: initial position must be 2 finite numbers")
        self.mean_ = pos.copy()
        self.cov_ = _check_cov(5.0 * np.eye(2) if covariance is None else covariance, "init")
        self.last_resampled_ = False
        self.initialised_ = True

    def predict(self, displacement: Measurement) -> None:
        self._require_init()
        self._check_kind(displacement, "displacement", f"fuser {self.name!r} predict")
        if displacement.valid:
            q = np.eye(2) * float(self.process_noise) ** 2
            if displacement.covariance is not None:
                q = q + displacement.covariance
            self.mean_ = self.mean_ + displacement.position
            self.cov_ = self.cov_ + q
        else:
            self.cov_ = self.cov_ + np.eye(2) * float(self.lost_sigma) ** 2

    def update(self, fix: Measurement) -> str:
        self._require_init()
        self._check_kind(fix, "absolute", f"fuser {self.name!r} update")
        if not self.use_fixes:
            return "no-fix: fixes ignored (dead reckoning)"
        if not fix.valid:
            return f"no-fix: {fix.reason}"
        r = fix.covariance if fix.covariance is not None else np.eye(2) * self.fix_sigma**2
        r = _check_cov(r, f"fuser {self.name!r} fix from {fix.source!r}")
        s = self.cov_ + r
        gain = np.linalg.solve(s.T, self.cov_.T).T
        self.mean_ = self.mean_ + gain @ (fix.position - self.mean_)
        cov = (np.eye(2) - gain) @ self.cov_
        self.cov_ = 0.5 * (cov + cov.T)
        return "updated"

    def estimate(self) -> FusionEstimate:
        self._require_init()
        return FusionEstimate(
            mean=self.mean_.copy(), covariance=self.cov_.copy(), ess=1.0, n_particles=1
        )


class DeadReckoning(KalmanFuser):
    """VO alone: integrates the displacements and ignores every fix (Table 3's VO column)."""

    def __init__(self, *, process_noise: float = 1.0, lost_sigma: float = 10.0) -> None:
        super().__init__(process_noise=process_noise, lost_sigma=lost_sigma, use_fixes=False)


@hookimpl
def mlauvv_register(registrar) -> None:
    registrar.add("fusers", "nextpf", NextPF, "NExt-PF: particles, q-Gaussian likelihood")
    registrar.add("fusers", "pf-gauss", GaussianPF, "particle filter, Gaussian (q=1)")
    registrar.add("fusers", "kalman", KalmanFuser, "linear Kalman on position")
    registrar.add("fusers", "vo-only", DeadReckoning, "dead reckoning: VO alone")
