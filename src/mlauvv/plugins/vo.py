"""Monocular frame-to-frame visual odometry (space ``vo``).

Role: ``estimate(prev: Frame, cur: Frame) -> Measurement(kind="displacement")`` whose
``position`` is ``(d_easting, d_northing)`` in map metres of the camera from ``prev`` to ``cur``,
with a 2x2 covariance. Steps (paper, sec. 2.1): detect interest points, match them (ratio
test) or track them (KLT), reject outliers by RANSAC, fit a motion model, scale by altitude.

Motion models (parameter ``model``), kept in :data:`MOTION_MODELS`:

* ``affine`` (default): a 4-dof similarity (``cv2.estimateAffinePartial2D``): rotation about
  the optical axis, scale, translation. Exact for a nadir camera over flat ground.
* ``homography``: ``cv2.findHomography`` - also absorbs a slightly tilted camera.
* ``fundamental``: the paper's eight-point fundamental matrix ``x'^T F x = 0`` (RANSAC for
  inliers, then the normalised 8-point solution on them), ``E = K^T F K`` decomposed into
  ``R, t``; the scale comes from triangulated depths set to the altitude. Flat ground is a
  degenerate scene for ``F``, so this model is reported but is not the default.

The image displacement of the camera centre is turned into map metres by
:func:`mlauvv.framework.core.geometry.image_to_ground` with ``prev``'s heading prior and GSD; the
rotation between the frames (a fixed wing without gimbal yaws between frames) is returned in
``extras["dheading_deg"]`` (clockwise, like heading), so that a navigator without a heading
sensor can integrate it. A frame without texture, or a pair that cannot be matched, gives an
invalid measurement with the reason.
"""

from __future__ import annotations

import inspect
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from mlauvv.errors import ConfigError, InputError, UnknownPluginError
from mlauvv.framework.core.base import Algorithm, derived_signature
from mlauvv.framework.core.geometry import image_to_ground
from mlauvv.framework.core.hookspecs import hookimpl
from mlauvv.framework.core.keypoints import keypoint_array, matched_points, ransac_similarity
from mlauvv.framework.core.types import Frame, Measurement


@dataclass
class MotionFit:
    """Result of a motion model: ``cam_px`` is the camera displacement ``(du, dv)`` in ``prev``
    pixels (right, down); ``inliers`` a bool mask over the correspondences."""

    cam_px: np.ndarray
    rotation_deg: float
    scale: float
    inliers: np.ndarray
    residual_px: float
    extras: dict[str, Any] = field(default_factory=dict)


class MotionError(Exception):
    """A model could not be fitted; the message becomes the measurement's reason."""


def _residuals(
    p0: np.ndarray, p1: np.ndarray, fn: Callable[[np.ndarray], np.ndarray]
) -> np.ndarray:
    return np.linalg.norm(fn(p0) - p1, axis=1)


def _fit_similarity(p0, p1, c0, c1, k0, k1, altitude, ransac_px):
    m, mask = ransac_similarity(p0, p1, ransac_px, max_iters=2000, confidence=0.999)
    if m is None:
        raise MotionError("RANSAC found no similarity")
    inl = mask.ravel().astype(bool)
    a = m[:, :2]
    if not np.isfinite(m).all() or abs(np.linalg.det(a)) < 1e-6:
        # RANSAC can settle on a collapsed model (scale ~0) when matches are few and clustered.
        raise MotionError(f"degenerate similarity (scale {math.sqrt(abs(np.linalg.det(a))):.2g})")
    res = _residuals(p0[inl], p1[inl], lambda p: p @ a.T + m[:, 2])
    # The cur principal point seen from prev: where the camera went, in prev pixels.
    back = np.linalg.solve(a, c1 - m[:, 2])
    return MotionFit(
        cam_px=back - c0,
        rotation_deg=math.degrees(math.atan2(a[1, 0], a[0, 0])),
        scale=float(math.sqrt(abs(np.linalg.det(a)))),
        inliers=inl,
        residual_px=float(np.sqrt(np.mean(res**2))),
    )


def _fit_homography(p0, p1, c0, c1, k0, k1, altitude, ransac_px):
    h, mask = cv2.findHomography(p0, p1, cv2.RANSAC, ransac_px, maxIters=2000, confidence=0.999)
    if h is None or abs(np.linalg.det(h)) < 1e-12:
        raise MotionError("RANSAC found no homography")
    inl = mask.ravel().astype(bool)

    def apply(p, mat=h):
        q = np.column_stack([p, np.ones(len(p))]) @ mat.T
        return q[:, :2] / q[:, 2:3]

    res = _residuals(p0[inl], p1[inl], apply)
    back = apply(c1[None, :], np.linalg.inv(h))[0]
    # Rotation and scale of the homography's local linear part (Jacobian) at the principal point.
    w0 = float(h[2] @ np.append(c0, 1.0))
    jac = (h[:2, :2] - np.outer(apply(c0[None, :])[0], h[2, :2])) / w0
    return MotionFit(
        cam_px=back - c0,
        rotation_deg=math.degrees(math.atan2(jac[1, 0] - jac[0, 1], jac[0, 0] + jac[1, 1])),
        scale=float(math.sqrt(abs(np.linalg.det(jac)))),
        inliers=inl,
        residual_px=float(np.sqrt(np.mean(res**2))),
    )


def motion_from_fundamental(p0, p1, k0, k1, altitude, ransac_px):
    """Camera displacement from the fundamental matrix (paper, eqs. 1-2).

    ``p0, p1``: ``(N, 2)`` float32 pixel correspondences; ``k0, k1``: 3x3 intrinsics;
    ``altitude``: m above ground at ``prev`` (sets the monocular scale through the median
    triangulated depth). Returns :class:`MotionFit` with ``cam_px`` in metres/GSD-free units of
    *metres* (the caller passes ``gsd = 1``); raises :class:`MotionError`.
    """
    if len(p0) < 8:
        raise MotionError(f"eight-point needs >= 8 correspondences, got {len(p0)}")
    _, mask = cv2.findFundamentalMat(p0, p1, cv2.FM_RANSAC, ransac_px, 0.999)
    if mask is None or mask.sum() < 8:
        raise MotionError("RANSAC found no fundamental matrix")
    inl = mask.ravel().astype(bool)
    f8, _ = cv2.findFundamentalMat(p0[inl], p1[inl], cv2.FM_8POINT)
    if f8 is None or f8.shape != (3, 3):
        raise MotionError("eight-point solution failed")
    ess = k1.T @ f8 @ k0
    # recoverPose takes one K: undistort both point sets to normalised coordinates first.
    n0 = cv2.undistortPoints(p0[inl].reshape(-1, 1, 2), k0, None)
    n1 = cv2.undistortPoints(p1[inl].reshape(-1, 1, 2), k1, None)
    ok, r, t, _ = cv2.recoverPose(ess, n0, n1, np.eye(3))
    if ok < 5:
        raise MotionError(f"pose recovery kept only {ok} points in front of both cameras")
    x = cv2.triangulatePoints(np.eye(3, 4), np.hstack([r, t]), n0, n1)
    depth = x[2] / x[3]
    depth = depth[np.isfinite(depth) & (depth > 0)]
    if depth.size < 5:
        raise MotionError("triangulation gave no points in front of the camera")
    scale = altitude / float(np.median(depth))
    centre = (-r.T @ t).ravel() * scale  # cur camera centre in prev camera coordinates (m)
    e = (n1.reshape(-1, 2) - _project(r, t, x)).reshape(-1, 2)
    return MotionFit(
        cam_px=centre[:2],
        rotation_deg=math.degrees(math.atan2(r[1, 0], r[0, 0])),
        scale=1.0,
        inliers=inl,
        residual_px=float(np.sqrt(np.mean(np.sum(e**2, axis=1))) * k0[0, 0]),
        extras={"metric": True, "dz_m": float(centre[2])},
    )


def _project(r, t, x):
    xc = (r @ (x[:3] / x[3]) + t).T
    return xc[:, :2] / xc[:, 2:3]


def _fit_fundamental(p0, p1, c0, c1, k0, k1, altitude, ransac_px):
    return motion_from_fundamental(p0, p1, k0, k1, altitude, ransac_px)


MOTION_MODELS: dict[str, Callable[..., MotionFit]] = {
    "affine": _fit_similarity,
    "homography": _fit_homography,
    "fundamental": _fit_fundamental,
}


class FeatureVO(Algorithm):
    """Base of the feature-based estimators; subclasses supply ``_correspondences``.

    Common parameters: ``model`` (see :data:`MOTION_MODELS`), ``ransac_px`` (inlier
    threshold), ``min_inliers``, ``max_side`` (pairs are processed at most this many pixels
    on their long side, for speed), ``min_contrast`` (gray std below which a frame is
    "blank"), ``sigma_floor_px`` and ``scale_sigma`` (covariance model, see ``estimate``),
    ``max_scale_change`` (a fit whose image scale differs from the altitude priors' ratio by
    more than this factor is refused as a false match).
    """

    # The common parameters, stored by each subclass's __init__.
    model: str
    ransac_px: float
    min_inliers: int
    max_side: int
    min_contrast: float
    sigma_floor_px: float
    scale_sigma: float
    max_scale_change: float

    def _check_common(self) -> None:
        if self.model not in MOTION_MODELS:
            raise UnknownPluginError("vo motion model", str(self.model), sorted(MOTION_MODELS))
        for key in ("ransac_px", "min_inliers", "max_side", "max_scale_change"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(
                value, (int, float, np.integer, np.floating)
            ):
                raise ConfigError(f"vo {self.name!r}: {key} must be a number, got {value!r}")
        if not (self.ransac_px > 0 and self.min_inliers >= 4 and self.max_side >= 32):
            raise ConfigError(
                f"vo {self.name!r}: need ransac_px > 0, min_inliers >= 4, max_side >= 32"
            )
        if not self.max_scale_change > 1:
            raise ConfigError(
                f"vo {self.name!r}: max_scale_change must be > 1, got {self.max_scale_change}"
            )

    def _correspondences(
        self, g0: np.ndarray, g1: np.ndarray, rot_hint_deg: float | None = None
    ) -> tuple[np.ndarray, np.ndarray, dict]:
        raise NotImplementedError

    def estimate(self, prev: Frame, cur: Frame) -> Measurement:
        """Displacement of the camera from ``prev`` to ``cur`` in map metres.

        Covariance (m^2): ``gsd^2 (r^2 / n + sigma_floor_px^2) I + scale_sigma^2 d d^T`` with
        ``r`` the RMS inlier residual (px), ``n`` the inlier count and ``d`` the displacement:
        the first term is the fit's own noise, the second the altitude/scale uncertainty.
        """
        t0 = time.perf_counter()
        for who, fr in (("prev", prev), ("cur", cur)):
            if not isinstance(fr, Frame):
                raise InputError(
                    f"vo {self.name!r}: {who} must be a Frame, got {type(fr).__name__}"
                )
            if not (math.isfinite(fr.altitude) and fr.altitude > 0):
                raise InputError(f"vo {self.name!r}: frame {fr.index} has altitude {fr.altitude}")
        self._check_common()

        def invalid(reason: str, **extras) -> Measurement:
            return Measurement.invalid(
                reason,
                source=self.name,
                kind="displacement",
                runtime_ms=(time.perf_counter() - t0) * 1e3,
                extras=extras,
            )

        g0, g1 = prev.gray, cur.gray
        for who, g, fr in (("prev", g0, prev), ("cur", g1, cur)):
            std = float(g.std())
            if std < self.min_contrast:
                return invalid(
                    f"{who} frame {fr.index} is blank (gray std {std:.2f} < {self.min_contrast})"
                )
        f = min(1.0, self.max_side / max(g0.shape + g1.shape))
        if f < 1.0:
            g0 = cv2.resize(g0, None, fx=f, fy=f, interpolation=cv2.INTER_AREA)
            g1 = cv2.resize(g1, None, fx=f, fy=f, interpolation=cv2.INTER_AREA)
        hint = None
        if prev.heading is not None and cur.heading is not None:
            # Camera yawing clockwise turns the content counter-clockwise on screen.
            hint = float(cur.heading - prev.heading)
        p0, p1, info = self._correspondences(g0, g1, hint)
        p0 = ((p0 + 0.5) / f - 0.5).astype(np.float32)  # back to full-resolution pixels
        p1 = ((p1 + 0.5) / f - 0.5).astype(np.float32)
        n = len(p0)
        if n < self.min_inliers:
            sharp = min(_sharpness(g0), _sharpness(g1))
            return invalid(
                f"too few correspondences ({n} < {self.min_inliers}) between frames {prev.index} "
                f"and {cur.index}; sharpness (Laplacian variance) {sharp:.1f}",
                **info,
            )
        k0, k1 = prev.camera.K, cur.camera.K
        c0 = np.array([prev.camera.cx, prev.camera.cy])
        c1 = np.array([cur.camera.cx, cur.camera.cy])
        try:
            fit = MOTION_MODELS[self.model](p0, p1, c0, c1, k0, k1, prev.altitude, self.ransac_px)
        except (MotionError, cv2.error, np.linalg.LinAlgError) as exc:
            return invalid(
                f"{self.model} model failed on frames {prev.index}->{cur.index}: {exc}", **info
            )
        n_in = int(fit.inliers.sum())
        if n_in < self.min_inliers:
            return invalid(
                f"too few RANSAC inliers ({n_in} < {self.min_inliers})", n_matches=n, **info
            )
        if not fit.extras.get("metric"):
            # Content scale between the frames is the altitude ratio; far from it, RANSAC
            # has fitted matches between unrelated views (seen on Seneca: scale 0.01, 5 km).
            expected = prev.altitude / cur.altitude
            if not 1 / self.max_scale_change <= fit.scale / expected <= self.max_scale_change:
                return invalid(
                    f"implausible scale {fit.scale:.3g} between frames {prev.index}->{cur.index}"
                    f" (altitude priors give {expected:.3g}, max change x{self.max_scale_change:g})",
                    n_matches=n,
                    n_inliers=n_in,
                    **info,
                )
        heading = prev.heading if prev.heading is not None else 0.0
        gsd = 1.0 if fit.extras.get("metric") else prev.gsd
        de, dn = image_to_ground(fit.cam_px[0], fit.cam_px[1], heading, gsd)
        d = np.array([float(de), float(dn)])
        var_fit = gsd**2 * (fit.residual_px**2 / n_in + self.sigma_floor_px**2)
        cov = np.eye(2) * var_fit + self.scale_sigma**2 * np.outer(d, d)
        extras = {
            **info,
            "model": self.model,
            "n_matches": n,
            "n_inliers": n_in,
            "residual_px": fit.residual_px,
            # Content turning by +theta in y-down image axes means the camera yawed by -theta.
            "dheading_deg": -fit.rotation_deg,
            "scale": fit.scale,
            "du_px": float(fit.cam_px[0]) if not fit.extras.get("metric") else float("nan"),
            "dv_px": float(fit.cam_px[1]) if not fit.extras.get("metric") else float("nan"),
            "heading_prior": prev.heading is not None,
            **fit.extras,
        }
        return Measurement(
            position=d,
            covariance=cov,
            confidence=n_in / n,
            source=self.name,
            runtime_ms=(time.perf_counter() - t0) * 1e3,
            kind="displacement",
            extras=extras,
        )


def _sharpness(g: np.ndarray) -> float:
    return float(cv2.Laplacian(g, cv2.CV_32F).var())


class _DescriptorVO(FeatureVO):
    n_features: int | None
    ratio: float

    def _detector(self, n_features: int):
        raise NotImplementedError

    norm = cv2.NORM_L2

    def _n_features(self, shape: tuple[int, ...]) -> int:
        """``n_features``, or with None a constant density: 500 per 288x360 frame (0.1 MP),
        up to 3,000. Matching costs the square of it; 500 keeps ORB VO near 5 ms there."""
        if self.n_features is not None:
            if int(self.n_features) != self.n_features or self.n_features < 8:
                raise ConfigError(
                    f"vo {self.name!r}: n_features must be an integer >= 8 or None, "
                    f"got {self.n_features!r}"
                )
            return int(self.n_features)
        return int(min(3000, max(500, round(500 * shape[0] * shape[1] / (288 * 360)))))

    def _correspondences(self, g0, g1, rot_hint_deg=None):
        if not 0 < self.ratio < 1:
            raise ConfigError(f"vo {self.name!r}: ratio must be in (0, 1), got {self.ratio}")
        n_features = self._n_features(g0.shape)
        det = self._detector(n_features)
        key = (type(self).__name__, n_features, getattr(self, "contrast_threshold", None))
        last = getattr(self, "last_detection_", None)
        # Flying, this pair's prev is the last pair's cur: reuse its keypoints (about half of
        # ORB's cost). A pixel-by-pixel comparison makes the reuse safe for any caller.
        if (
            last is not None
            and last[0] == key
            and last[1].shape == g0.shape
            and np.array_equal(last[1], g0)
        ):
            k0, d0 = last[2], last[3]
        else:
            k0, d0 = det.detectAndCompute(g0, None)
        k1, d1 = det.detectAndCompute(g1, None)
        self.last_detection_ = (key, g1.copy(), k1, d1)
        p0, p1 = matched_points(
            keypoint_array(k0), d0, keypoint_array(k1), d1, ratio=self.ratio, norm=self.norm
        )
        return p0, p1, {"n_keypoints": [len(k0), len(k1)]}


class OrbVO(_DescriptorVO):
    """ORB keypoints, Hamming matching with Lowe's ratio test, RANSAC motion model."""

    norm = cv2.NORM_HAMMING

    def __init__(
        self,
        *,
        model: str = "affine",
        n_features: int | None = None,
        ratio: float = 0.8,
        ransac_px: float = 3.0,
        min_inliers: int = 12,
        max_side: int = 1024,
        min_contrast: float = 2.0,
        sigma_floor_px: float = 1.0,
        scale_sigma: float = 0.05,
        max_scale_change: float = 1.5,
    ) -> None:
        self.model = model
        self.n_features = n_features
        self.ratio = ratio
        self.ransac_px = ransac_px
        self.min_inliers = min_inliers
        self.max_side = max_side
        self.min_contrast = min_contrast
        self.sigma_floor_px = sigma_floor_px
        self.scale_sigma = scale_sigma
        self.max_scale_change = max_scale_change

    def _detector(self, n_features: int):
        return cv2.ORB_create(nfeatures=n_features, fastThreshold=10)


class SiftVO(OrbVO):
    """SIFT keypoints, L2 matching with Lowe's ratio test, RANSAC motion model.

    ``contrast_threshold`` is SIFT's DoG contrast threshold. OpenCV's default (0.04) keeps
    only 3-80 keypoints on the low-contrast fields of the synthetic flight and on bare soil,
    so most pairs fail; 0.01 keeps ~1,000 there (``bench/bench_vo.py``).
    """

    norm = cv2.NORM_L2

    def __init__(self, *, contrast_threshold: float = 0.01, **params: Any) -> None:
        super().__init__(**params)  # ORB's parameters, listed once by OrbVO
        self.contrast_threshold = contrast_threshold

    __init__.__signature__ = derived_signature(  # type: ignore[attr-defined]
        OrbVO.__init__,
        add=(inspect.Parameter("contrast_threshold", inspect.Parameter.KEYWORD_ONLY,
                               default=0.01, annotation="float"),),
        after="n_features",
    )  # fmt: skip

    def _detector(self, n_features: int):
        if not self.contrast_threshold > 0:
            raise ConfigError(
                f"vo {self.name!r}: contrast_threshold must be > 0, got {self.contrast_threshold}"
            )
        return cv2.SIFT_create(
            nfeatures=n_features, contrastThreshold=float(self.contrast_threshold)
        )


class KltVO(FeatureVO):
    """FAST corners tracked by pyramidal Lucas-Kanade, forward-backward checked.

    Frames far apart (Seneca: ~300 px at 900 px) exceed what the pyramid can follow, so the
    tracks start from a coarse alignment (:func:`initial_alignment`: phase correlation over a
    few candidate rotations, plus the one implied by the heading priors when both are known).
    """

    def __init__(
        self,
        *,
        model: str = "affine",
        n_features: int = 800,
        fast_threshold: int = 12,
        window: int = 21,
        levels: int = 4,
        fb_max_px: float = 1.0,
        phase_init: bool = True,
        search_rotations_deg: tuple[float, ...] = (0.0, -10.0, 10.0, -20.0, 20.0, -30.0, 30.0),
        ransac_px: float = 3.0,
        min_inliers: int = 12,
        max_side: int = 1024,
        min_contrast: float = 2.0,
        sigma_floor_px: float = 1.0,
        scale_sigma: float = 0.05,
        max_scale_change: float = 1.5,
    ) -> None:
        self.model = model
        self.n_features = n_features
        self.fast_threshold = fast_threshold
        self.window = window
        self.levels = levels
        self.fb_max_px = fb_max_px
        self.phase_init = phase_init
        self.search_rotations_deg = search_rotations_deg
        self.ransac_px = ransac_px
        self.min_inliers = min_inliers
        self.max_side = max_side
        self.min_contrast = min_contrast
        self.sigma_floor_px = sigma_floor_px
        self.scale_sigma = scale_sigma
        self.max_scale_change = max_scale_change

    def _correspondences(self, g0, g1, rot_hint_deg=None):
        fast = cv2.FastFeatureDetector_create(
            threshold=int(self.fast_threshold), nonmaxSuppression=True
        )
        kps = sorted(fast.detect(g0, None), key=lambda k: -k.response)[: int(self.n_features)]
        info: dict[str, Any] = {"n_keypoints": [len(kps), 0]}
        if len(kps) < 4:
            return np.zeros((0, 2), np.float32), np.zeros((0, 2), np.float32), info
        p0 = np.array([k.pt for k in kps], np.float32).reshape(-1, 1, 2)
        guess = p0.copy()
        if self.phase_init and g0.shape == g1.shape:
            cands = tuple(float(r) for r in self.search_rotations_deg)
            if rot_hint_deg is not None:
                cands = (float(rot_hint_deg), *cands)
            m, theta, resp = initial_alignment(g0, g1, cands)
            info["init_rotation_deg"], info["init_response"] = theta, resp
            guess = (p0.reshape(-1, 2) @ m[:, :2].T + m[:, 2]).astype(np.float32).reshape(-1, 1, 2)
        lk = {
            "winSize": (int(self.window), int(self.window)),
            "maxLevel": int(self.levels),
            "criteria": (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01),
        }
        p1, st, _ = cv2.calcOpticalFlowPyrLK(
            g0, g1, p0, guess, flags=cv2.OPTFLOW_USE_INITIAL_FLOW, **lk
        )
        pb, stb, _ = cv2.calcOpticalFlowPyrLK(
            g1, g0, p1, p0.copy(), flags=cv2.OPTFLOW_USE_INITIAL_FLOW, **lk
        )
        fb = np.linalg.norm((pb - p0).reshape(-1, 2), axis=1)
        ok = (st.ravel() == 1) & (stb.ravel() == 1) & (fb < self.fb_max_px)
        h, w = g1.shape
        q = p1.reshape(-1, 2)
        ok &= (q[:, 0] >= 0) & (q[:, 0] <= w - 1) & (q[:, 1] >= 0) & (q[:, 1] <= h - 1)
        info["n_keypoints"][1] = int(ok.sum())
        return p0.reshape(-1, 2)[ok], q[ok], info


def initial_alignment(
    g0: np.ndarray, g1: np.ndarray, rotations_deg: tuple[float, ...]
) -> tuple[np.ndarray, float, float]:
    """Coarse global alignment of ``g1`` to ``g0`` for seeding the tracker.

    For each candidate rotation ``theta`` (cv2's counter-clockwise-on-screen degrees) ``g1``
    is de-rotated and phase-correlated with ``g0`` at <= 256 px; the candidate with the best
    response wins. Returns ``(M, theta, response)`` where the 2x3 ``M`` maps ``g0`` pixels to
    their predicted ``g1`` pixels (full resolution).
    """
    s = min(1.0, 256.0 / max(g0.shape))
    a = cv2.resize(g0, None, fx=s, fy=s, interpolation=cv2.INTER_AREA).astype(np.float32)
    b = cv2.resize(g1, None, fx=s, fy=s, interpolation=cv2.INTER_AREA).astype(np.float32)
    h, w = a.shape
    win = cv2.createHanningWindow((w, h), cv2.CV_32F)
    cc = ((g1.shape[1] - 1) / 2.0, (g1.shape[0] - 1) / 2.0)
    best: tuple[float, float, np.ndarray] | None = None
    for theta in rotations_deg:
        m_small = cv2.getRotationMatrix2D(((w - 1) / 2.0, (h - 1) / 2.0), float(theta), 1.0)
        br = cv2.warpAffine(b, m_small, (w, h), borderMode=cv2.BORDER_REFLECT)
        (sx, sy), resp = cv2.phaseCorrelate(a, br, win)
        if best is None or resp > best[0]:
            best = (float(resp), float(theta), np.array([sx, sy]) / s)
    assert best is not None
    resp, theta, shift = best
    # Point p of g0 sits at p + shift in the de-rotated g1, i.e. at R^-1 (p + shift) in g1.
    inv = cv2.invertAffineTransform(cv2.getRotationMatrix2D(cc, theta, 1.0))
    m = inv.copy()
    m[:, 2] += inv[:, :2] @ shift
    return m, theta, resp


@hookimpl
def mlauvv_register(registrar) -> None:
    registrar.add("vo", "orb", OrbVO, "ORB + ratio test + RANSAC (similarity/homography/F)")
    registrar.add("vo", "sift", SiftVO, "SIFT + ratio test + RANSAC (similarity/homography/F)")
    registrar.add("vo", "klt", KltVO, "FAST corners + pyramidal KLT tracking + RANSAC")
