"""Appearance-robust matchers for gray input: dense gradient orientation, and local features.

Both follow the matcher role of :mod:`mlauvv.plugins.matchers` (``match(template, search, *,
mask=None) -> MatchResult``, same position convention) but want **gray** images (a pipeline's
``none`` edge stage passes the filtered gray image through), and declare it with
``input_kind = "gray"``. They always use the mask (``uses_mask = True``), because the mean-filled
corners of a rotated frame would otherwise add a strong false edge along their border.

* ``gradorient``: each image becomes the complex field ``(gx + i gy)^2 / (|g|^2 + c^2)``: phase
  ``2 * atan2(gy, gx)`` (the *doubled* angle, so a gradient and its opposite are the same: a
  contrast reversal between two dates does not matter), magnitude saturating at 1 above the
  image's own typical gradient (``c^2 = saturation * mean |g|^2``, so gain does not matter
  either). Score = normalised real correlation of the two fields (``TM_CCORR_NORMED`` of the
  two channels, computed by DFT in :mod:`.orientation_corr`, the search window's spectra kept
  for all the templates of a heading search); confidence = PSR of that surface, as ``ncc``.
* ``sift`` / ``orb``: keypoints of template and search, ratio test, RANSAC similarity
  (``cv2.estimateAffinePartial2D``). Invariant to rotation and scale, so the result also
  measures them: ``extras["rotation_deg"]`` (clockwise on screen, i.e. in image coordinates with
  rows down, the angle that turns the template onto the search image), ``extras["scale"]``
  (search px per template px) and ``extras["affine"]`` (the 2x3 template -> search matrix).
  ``position`` is where template pixel ``(0, 0)`` lands. Confidence = number of RANSAC inliers.

Each result carries ``covariance``: the 2x2 covariance (search pixels squared) of the matched
position, from a per-matcher model calibrated on held-out synthetic data
(``bench/calibrate_fix_covariance.py``); the constants are the class attributes ``sigma_*``.
"""

from __future__ import annotations

import math
import time
from typing import Any

import cv2
import numpy as np

from mlauvv.errors import ConfigError
from mlauvv.framework.core.base import Algorithm
from mlauvv.framework.core.hookspecs import hookimpl
from mlauvv.plugins.matchers import MatchResult, _check_inputs
from mlauvv.plugins.orientation_corr import (  # orientation_field: re-exported
    _box_sums,
    _correlate,
    _peak_stats,
    orientation_field,
)

_EPS = 1e-12


class GradientOrientationMatcher(Algorithm):
    """Dense doubled-angle gradient-orientation correlation (see the module docstring).

    ``saturation``: ``c^2`` as a multiple of the image's mean squared gradient (small: every
    gradient counts as 1, large: weight grows with magnitude). ``exclude_radius``: PSR
    sidelobe exclusion, as for ``ncc``. ``min_energy``: fields whose mean squared magnitude is lower
    are "no texture" (an invalid result).
    """

    registry_name = "gradorient"
    input_kind = "gray"
    uses_mask = True
    # Calibrated with bench/calibrate_fix_covariance.py on synthetic seeds 1-2 over *all* valid
    # fixes (gross mismatches included, they are what a low PSR means):
    # sigma_px = hypot(sigma_scale_px * PSR ** -sigma_power, sigma_floor_px).
    sigma_scale_px = 1.16e3
    sigma_power = 2.0
    sigma_floor_px = 0.3  # fitted 0.01; kept at the sub-pixel peak's precision

    def __init__(
        self, *, saturation: float = 0.25, exclude_radius: int = 5, min_energy: float = 1e-3
    ) -> None:
        self.saturation = saturation
        self.exclude_radius = exclude_radius
        self.min_energy = min_energy

    def _check_params(self) -> None:
        who = f"matcher {self.registry_name!r}"
        if not (isinstance(self.saturation, int | float) and math.isfinite(self.saturation)):
            raise ConfigError(f"{who}: saturation must be a finite number, got {self.saturation!r}")
        if self.saturation < 0:
            raise ConfigError(f"{who}: saturation must be >= 0, got {self.saturation!r}")
        r = self.exclude_radius
        if not isinstance(r, int | np.integer) or r < 0:
            raise ConfigError(f"{who}: exclude_radius must be an integer >= 0, got {r!r}")

    def prepare(self, search: np.ndarray) -> dict[str, Any]:
        """The search image's field, reusable across many templates (a heading search)."""
        self._check_params()
        who = f"matcher {self.registry_name!r}"
        _, s, _ = _check_inputs(who, search[:1, :1], search, None)
        re, im = orientation_field(s, None, self.saturation)
        # Integral of |field|^2: the window energies of the normalisation, for any crop.
        ii = cv2.integral(re * re + im * im, sdepth=cv2.CV_64F)
        return {"re": re, "im": im, "ii": ii}

    @staticmethod
    def crop_prepared(prepared: dict[str, Any], box: tuple[int, int, int, int]) -> dict[str, Any]:
        """The prepared state of the ``(x0, y0, x1, y1)`` crop of a prepared image (views)."""
        x0, y0, x1, y1 = box
        return {
            "re": prepared["re"][y0:y1, x0:x1],
            "im": prepared["im"][y0:y1, x0:x1],
            "ii": prepared["ii"][y0 : y1 + 1, x0 : x1 + 1],
        }

    def match(
        self, template: np.ndarray, search: np.ndarray, *, mask: np.ndarray | None = None
    ) -> MatchResult:
        t0 = time.perf_counter()
        who = f"matcher {self.registry_name!r}"
        self._check_params()
        _check_inputs(who, template, search, mask)
        return self.match_prepared(template, self.prepare(search), mask=mask, t0=t0)

    def match_prepared(
        self,
        template: np.ndarray,
        prepared: dict[str, Any],
        *,
        mask: np.ndarray | None = None,
        t0: float | None = None,
    ) -> MatchResult:
        """:meth:`match` against a search image already turned into a field by :meth:`prepare`."""
        t0 = time.perf_counter() if t0 is None else t0
        who = f"matcher {self.registry_name!r}"
        re_s, ii = prepared["re"], prepared["ii"]
        t, _, m = _check_inputs(who, template, np.empty(re_s.shape, np.uint8), mask)

        def invalid(reason: str) -> MatchResult:
            return MatchResult.invalid(reason, runtime_ms=(time.perf_counter() - t0) * 1e3)

        re_t, im_t = orientation_field(t, m, self.saturation)
        t_energy = float(cv2.norm(re_t, cv2.NORM_L2SQR) + cv2.norm(im_t, cv2.NORM_L2SQR))
        if t_energy < self.min_energy * t.size:
            return invalid("constant template (no texture in the frame): orientation undefined")
        n_s = re_s.size
        s_energy = float(ii[-1, -1] - ii[0, -1] - ii[-1, 0] + ii[0, 0])
        if s_energy < self.min_energy * n_s:
            return invalid(
                "constant search region (no texture in the reference window): orientation undefined"
            )
        surface = _correlate(prepared, re_t, im_t)
        h, w = t.shape
        # In place, in float32 once the window sums (float64: exact differences) are taken.
        den = _box_sums(ii, h, w).astype(np.float32)
        np.maximum(den, 0.0, out=den)
        den *= np.float32(t_energy)
        np.sqrt(den, out=den)
        floor = np.float32(1e-6 * math.sqrt(t_energy * s_energy / n_s * h * w) + _EPS)
        np.maximum(den, floor, out=den)
        surface /= den
        st = _peak_stats(surface, int(self.exclude_radius))
        psr = st["psr"]
        sigma = math.hypot(
            self.sigma_scale_px * max(psr, 1e-3) ** -self.sigma_power, self.sigma_floor_px
        )
        sigma = min(sigma, math.hypot(*surface.shape))
        return MatchResult(
            position=(st["x"], st["y"]),
            score=st["peak"],
            confidence=psr,
            runtime_ms=(time.perf_counter() - t0) * 1e3,
            covariance=np.eye(2) * sigma * sigma,
            extras={"margin": st["margin"], "surface_shape": surface.shape},
        )


def _to_uint8(a: np.ndarray) -> np.ndarray:
    if a.dtype == np.uint8:
        return a
    lo, hi = float(a.min()), float(a.max())
    if hi <= lo:
        return np.zeros(a.shape, np.uint8)
    return ((a - lo) * (255.0 / (hi - lo))).astype(np.uint8)


class _FeatureMatcher(Algorithm):
    """Shared part of ``sift`` and ``orb``: detection, ratio test, RANSAC similarity.

    ``n_features``: keypoints kept per image; ``ratio``: Lowe's ratio test; ``ransac_px``:
    inlier threshold; ``min_inliers``: fewer is an invalid result; ``max_scale_change``: a
    similarity whose scale is outside ``[1/x, x]`` is refused; ``try_inverted``: when the
    template finds few matches, its negative is tried too (contrast reversal between dates).
    """

    registry_name = ""
    input_kind = "gray"
    uses_mask = True
    measures_similarity = True
    norm = cv2.NORM_L2
    # Calibrated with bench/calibrate_fix_covariance.py (NAIP same-date seed 1: the feature
    # matchers rarely match across dates): the position variance is
    # ``sigma_gain^2 * residual^2 * (1 / n + d^2 / sum r^2)``, floored at ``sigma_floor_px``.
    sigma_gain = 0.123
    sigma_floor_px = 0.2
    rotation_sigma_gain = 0.73

    def __init__(
        self,
        *,
        n_features: int = 2000,
        ratio: float = 0.8,
        ransac_px: float = 3.0,
        min_inliers: int = 8,
        max_scale_change: float = 2.0,
        try_inverted: bool = True,
    ) -> None:
        self.n_features = n_features
        self.ratio = ratio
        self.ransac_px = ransac_px
        self.min_inliers = min_inliers
        self.max_scale_change = max_scale_change
        self.try_inverted = try_inverted

    def _detector(self):
        raise NotImplementedError

    def _check_params(self) -> None:
        who = f"matcher {self.registry_name!r}"
        if not isinstance(self.n_features, int | np.integer) or self.n_features < 0:
            raise ConfigError(f"{who}: n_features must be an integer >= 0, got {self.n_features!r}")
        if not (isinstance(self.ratio, int | float) and 0 < self.ratio <= 1):
            raise ConfigError(f"{who}: ratio must be in (0, 1], got {self.ratio!r}")
        if not (isinstance(self.ransac_px, int | float) and self.ransac_px > 0):
            raise ConfigError(f"{who}: ransac_px must be > 0, got {self.ransac_px!r}")
        if not isinstance(self.min_inliers, int | np.integer) or self.min_inliers < 3:
            raise ConfigError(
                f"{who}: min_inliers must be an integer >= 3, got {self.min_inliers!r}"
            )
        if not (isinstance(self.max_scale_change, int | float) and self.max_scale_change >= 1):
            raise ConfigError(
                f"{who}: max_scale_change must be >= 1, got {self.max_scale_change!r}"
            )

    def match(
        self, template: np.ndarray, search: np.ndarray, *, mask: np.ndarray | None = None
    ) -> MatchResult:
        t0 = time.perf_counter()
        who = f"matcher {self.registry_name!r}"
        self._check_params()
        t, s, m = _check_inputs(who, template, search, mask)

        def invalid(reason: str) -> MatchResult:
            return MatchResult.invalid(reason, runtime_ms=(time.perf_counter() - t0) * 1e3)

        det = self._detector()
        tmask = None if m is None else (m.astype(np.uint8) * 255)
        t8 = _to_uint8(t)
        kt, dt = det.detectAndCompute(t8, tmask)
        if dt is None or len(kt) < self.min_inliers:
            return invalid(
                f"too few features in the template ({len(kt)} < {self.min_inliers}; no texture "
                "in the frame)"
            )
        ks, ds = det.detectAndCompute(_to_uint8(s), None)
        if ds is None or len(ks) < self.min_inliers:
            return invalid(
                f"too few features in the search region ({len(ks)} < {self.min_inliers}; no "
                "texture in the reference window)"
            )
        good, inverted = self._ratio_matches(dt, ds), False
        if self.try_inverted and len(good) < 4 * self.min_inliers:
            # Descriptors flip with contrast (a field dark one year, bright the next): the
            # negative template gets its own chance, and the one with more matches is kept.
            kn, dn = det.detectAndCompute(255 - t8, tmask)
            good_n = self._ratio_matches(dn, ds) if dn is not None else []
            if len(good_n) > len(good):
                good, kt, inverted = good_n, kn, True
        if len(good) < self.min_inliers:
            return invalid(
                f"too few distinctive feature matches ({len(good)} < {self.min_inliers})"
            )
        src = np.array([kt[g.queryIdx].pt for g in good], np.float32)
        dst = np.array([ks[g.trainIdx].pt for g in good], np.float32)
        a, inl = cv2.estimateAffinePartial2D(
            src, dst, method=cv2.RANSAC, ransacReprojThreshold=float(self.ransac_px),
            maxIters=2000, confidence=0.995, refineIters=10,
        )  # fmt: skip
        n_in = 0 if inl is None else int(inl.sum())
        if a is None or n_in < self.min_inliers:
            return invalid(f"no consistent similarity: {n_in} RANSAC inliers < {self.min_inliers}")
        scale = float(math.hypot(a[0, 0], a[1, 0]))
        if not (1.0 / self.max_scale_change <= scale <= self.max_scale_change):
            return invalid(f"implausible scale {scale:.2f} between frame and reference")
        keep = inl.ravel().astype(bool)
        res = dst[keep] - (src[keep] @ a[:, :2].T + a[:, 2])
        resid2 = float(np.mean(np.sum(res * res, axis=1)))
        centroid = src[keep].mean(axis=0)
        spread2 = float(np.sum((src[keep] - centroid) ** 2)) * scale * scale
        rotation = math.degrees(math.atan2(a[1, 0], a[0, 0]))
        # Rotation and scale are known to ~ residual / (sqrt(n) * rms radius): report both.
        rms_r = math.sqrt(max(spread2 / n_in, _EPS))
        ang_sigma = math.degrees(math.sqrt(max(resid2, _EPS) / (n_in * rms_r * rms_r)))
        return MatchResult(
            position=(float(a[0, 2]), float(a[1, 2])),
            score=n_in / len(good),
            confidence=float(n_in),
            runtime_ms=(time.perf_counter() - t0) * 1e3,
            covariance=None,
            extras={
                "affine": a.tolist(),
                "rotation_deg": rotation,
                "rotation_sigma_deg": max(ang_sigma * self.rotation_sigma_gain, 0.05),
                "scale": scale,
                "inliers": n_in,
                "matches": len(good),
                "inverted": inverted,
                "residual_px": math.sqrt(resid2),
                "inlier_centroid": (float(centroid[0]), float(centroid[1])),
                "inlier_spread2": spread2,
            },
        )

    def _ratio_matches(self, dt: np.ndarray, ds: np.ndarray) -> list:
        pairs = cv2.BFMatcher(self.norm).knnMatch(dt, ds, k=2)
        return [p[0] for p in pairs if len(p) == 2 and p[0].distance < self.ratio * p[1].distance]

    def point_covariance(self, result: MatchResult, u: float, v: float) -> np.ndarray:
        """Covariance (search px^2) of where template pixel ``(u, v)`` lands under the fit."""
        ex = result.extras
        n = max(int(ex["inliers"]), 1)
        a = np.asarray(ex["affine"])
        cu, cv = ex["inlier_centroid"]
        d2 = float(np.sum((a[:, :2] @ np.array([u - cu, v - cv])) ** 2))
        resid2 = max(ex["residual_px"] ** 2, _EPS)
        var = self.sigma_gain**2 * resid2 * (1.0 / n + d2 / max(ex["inlier_spread2"], _EPS))
        var = max(var, self.sigma_floor_px**2)
        return np.eye(2) * var


class SiftMatcher(_FeatureMatcher):
    """SIFT keypoints (OpenCV), L2 ratio test, RANSAC similarity. ``n_features`` 0 = all."""

    registry_name = "sift"
    norm = cv2.NORM_L2

    def _detector(self):
        return cv2.SIFT_create(nfeatures=int(self.n_features))


class OrbMatcher(_FeatureMatcher):
    """ORB keypoints (OpenCV), Hamming ratio test, RANSAC similarity; faster, less distinctive."""

    registry_name = "orb"
    norm = cv2.NORM_HAMMING

    def _detector(self):
        return cv2.ORB_create(
            nfeatures=int(self.n_features) or 2000, edgeThreshold=15, patchSize=15
        )


@hookimpl
def mlauvv_register(registrar) -> None:
    registrar.add(
        "matchers", "gradorient", GradientOrientationMatcher,
        "doubled-angle gradient orientation correlation (gray input; contrast-reversal robust)",
    )  # fmt: skip
    registrar.add(
        "matchers", "sift", SiftMatcher,
        "SIFT + ratio test + RANSAC similarity (gray input; measures rotation and scale)",
    )  # fmt: skip
    registrar.add(
        "matchers", "orb", OrbMatcher,
        "ORB + ratio test + RANSAC similarity (gray input; measures rotation and scale)",
    )  # fmt: skip
