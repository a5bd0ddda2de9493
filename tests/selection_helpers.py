"""A small, fully known selection problem built from arrays (no vision involved).

Four land-cover classes; each class has a pipeline that is clearly best on it, and the features
are informative about the class (class-dependent means plus noise). Used as unit-test input for
targets, selectors, evaluation, persistence and the ASlib export.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from mlauvv.plugins.features import Stats8Features

PIPELINES = ("average+mlp+ncc", "gauss+sobel+ncc", "none+canny+ncc")
CLASSES = ("building", "crossroad", "road", "smooth")
# class -> pipeline that is best on it (by construction of the error means)
BEST = {
    "building": "average+mlp+ncc",
    "crossroad": "average+mlp+ncc",
    "road": "gauss+sobel+ncc",
    "smooth": "none+canny+ncc",
}
FEATURES = list(Stats8Features.feature_names)


def make_problem(n_per_class: int = 30, *, seed: int = 0, noise: float = 0.3):
    """``(table DataFrame, features DataFrame)`` with the PerformanceTable columns."""
    rng = np.random.default_rng(seed)
    rows, feats = [], []
    f = 0
    for ci, c in enumerate(CLASSES):
        for _ in range(n_per_class):
            centre = np.zeros(len(FEATURES))
            centre[ci] = 3.0
            x = centre + noise * rng.standard_normal(len(FEATURES))
            feats.append(
                {"frame": f, "frame_name": f"img{f:04d}", **dict(zip(FEATURES, x, strict=True))}
            )
            for p in PIPELINES:
                mean = 2.0 if p == BEST[c] else 8.0
                err = float(abs(mean + rng.standard_normal()))
                rows.append(
                    {
                        "frame": f,
                        "frame_name": f"img{f:04d}",
                        "pipeline": p,
                        "label": c,
                        "error_m": err,
                        "runtime_ms": 5.0 + 10.0 * PIPELINES.index(p),
                        "confidence": 3.0,
                        "valid": True,
                        "reason": "",
                    }
                )
            f += 1
    return pd.DataFrame(rows), pd.DataFrame(feats)
