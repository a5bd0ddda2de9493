"""A third-party edge extractor for mlauvv: Laplacian magnitude above a threshold."""

import cv2
import numpy as np

from mlauvv import Algorithm, as_gray, hookimpl


class LaplaceEdges(Algorithm):
    """Laplacian magnitude above ``threshold``: (H, W) uint8 gray -> (H, W) uint8 in {0, 1}."""

    def __init__(self, *, threshold: float = 20.0):
        self.threshold = threshold  # scikit-learn style: __init__ only stores parameters

    def extract(self, image: np.ndarray) -> np.ndarray:
        gray = as_gray(image, name="edges 'laplace' input")  # a clear InputError on bad input
        lap = cv2.Laplacian(gray, cv2.CV_16S, ksize=3)
        return (np.abs(lap) > self.threshold).astype(np.uint8)


@hookimpl
def mlauvv_register(registrar):
    registrar.add("edges", "laplace", LaplaceEdges, "Laplacian magnitude, thresholded")
