"""Feature matching shared by visual odometry, heading calibration and motion stereo:
detect keypoints, match descriptors with Lowe's ratio test, fit a similarity by RANSAC."""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np


def keypoint_array(keypoints: Any) -> np.ndarray:
    """``(n, 2)`` float32 pixel positions of OpenCV keypoints."""
    return np.array([k.pt for k in keypoints], np.float32).reshape(-1, 2)


def ratio_matches(
    d0: np.ndarray | None, d1: np.ndarray | None, *, ratio: float, norm: int = cv2.NORM_L2
) -> tuple[np.ndarray, np.ndarray]:
    """Indices ``(i0, i1)`` of the descriptor pairs whose best match beats the second best by
    Lowe's ``ratio`` (brute force, ``norm``: L2 for SIFT, Hamming for ORB). Empty when either
    side has fewer than two descriptors."""
    if d0 is None or d1 is None or len(d0) < 2 or len(d1) < 2:
        return np.zeros(0, np.intp), np.zeros(0, np.intp)
    pairs = [
        (m.queryIdx, m.trainIdx)
        for m, *rest in cv2.BFMatcher(norm).knnMatch(d0, d1, k=2)
        if rest and m.distance < ratio * rest[0].distance
    ]
    idx = np.array(pairs, np.intp).reshape(-1, 2)
    return idx[:, 0], idx[:, 1]


def matched_points(
    pts0: np.ndarray,
    d0: np.ndarray | None,
    pts1: np.ndarray,
    d1: np.ndarray | None,
    *,
    ratio: float,
    norm: int = cv2.NORM_L2,
) -> tuple[np.ndarray, np.ndarray]:
    """``(p0, p1)``, ``(n, 2)`` float32 each: the ratio-test matches of two keypoint sets."""
    i0, i1 = ratio_matches(d0, d1, ratio=ratio, norm=norm)
    return (
        np.asarray(pts0, np.float32).reshape(-1, 2)[i0],
        np.asarray(pts1, np.float32).reshape(-1, 2)[i1],
    )


def ransac_similarity(
    p0: np.ndarray,
    p1: np.ndarray,
    threshold_px: float,
    *,
    max_iters: int = 2000,
    confidence: float = 0.99,
) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The 4-dof similarity ``p1 ~ M @ [p0, 1]`` (2x3) by RANSAC and its inlier mask
    (``(n, 1)`` uint8), or ``(None, None)`` when none is found."""
    return cv2.estimateAffinePartial2D(
        p0,
        p1,
        method=cv2.RANSAC,
        ransacReprojThreshold=threshold_px,
        maxIters=max_iters,
        confidence=confidence,
    )
