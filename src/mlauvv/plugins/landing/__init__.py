"""Autonomous landing (the third paper): stereo distance, safe landing areas, the KNN tracker.

Registered in space ``landing``; each plugin plays one of the space's roles:

* ``estimate(left, right, *, rig, box, attitude, disparity_prior) -> StereoEstimate``:
  distance sources ``zncc`` (FAST + ZNCC, the paper's) and ``sgbm`` (OpenCV, for comparison);
* ``detect(left, right, *, rig, attitude, disparity_prior) -> list[SafeArea]``: ``safe-area``;
* ``track(image, box=None, *, scale_hint=None) -> TrackResult``: ``knn`` (byte-wide neurons).
"""

from __future__ import annotations

from mlauvv.framework.core.hookspecs import hookimpl
from mlauvv.framework.core.stereo_geometry import StereoRig
from mlauvv.plugins.landing.safe_area import SafeArea, SafeAreaDetector
from mlauvv.plugins.landing.sgbm import SgbmStereo
from mlauvv.plugins.landing.stereo import StereoEstimate, StereoMatches, ZnccStereo
from mlauvv.plugins.landing.tracker import KnnTracker, TrackResult

__all__ = [
    "KnnTracker",
    "SafeArea",
    "SafeAreaDetector",
    "SgbmStereo",
    "StereoEstimate",
    "StereoMatches",
    "StereoRig",
    "TrackResult",
    "ZnccStereo",
]


@hookimpl
def mlauvv_register(registrar) -> None:
    registrar.add("landing", "zncc", ZnccStereo, "FAST + ZNCC epipolar stereo, RANSAC plane, Ed")
    registrar.add("landing", "sgbm", SgbmStereo, "OpenCV StereoSGBM disparities, RANSAC plane, Ed")
    registrar.add("landing", "safe-area", SafeAreaDetector, "ranked flat, level, textured boxes")
    registrar.add("landing", "knn", KnnTracker, "KNN byte-neuron landing-box tracker (8 x 128 B)")
