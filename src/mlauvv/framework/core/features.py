"""Feature sets: registered ``features`` extractors concatenated by name (``"stats8+hist"``).

Selectors, choosers and feature tables build their extractor from a spec string through
:func:`make_features`; the extractors themselves are plugins (``plugins/features.py``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mlauvv.errors import ConfigError, InputError
from mlauvv.framework.core.registry import Registries, registries
from mlauvv.framework.core.types import as_gray


class FeatureSet:
    """Concatenation of named extractors, e.g. ``FeatureSet(["stats8", "hist"])``.

    ``extract`` returns the concatenated ``(n,)`` float64 vector; ``feature_names`` lists the
    names in the same order (duplicates are refused at construction).
    """

    def __init__(self, names: Sequence[str], *, regs: Registries | None = None) -> None:
        if isinstance(names, str):
            names = [names]
        names = [str(n).strip() for n in names]
        if not names or not all(names):
            raise ConfigError(
                f"feature spec {'+'.join(names)!r} must name at least one extractor, "
                "e.g. 'stats8' or 'stats8+hist'"
            )
        regs = regs or registries()
        self.names = names
        self.extractors = [regs.features.create(n) for n in names]
        self.feature_names: list[str] = []
        for ex in self.extractors:
            for f in ex.feature_names:
                if f in self.feature_names:
                    raise ConfigError(f"feature spec {self.spec!r}: feature {f!r} appears twice")
                self.feature_names.append(f)

    @property
    def spec(self) -> str:
        return "+".join(self.names)

    def extract(self, image: np.ndarray) -> np.ndarray:
        """``(H, W)`` uint8 -> ``(len(feature_names),)`` float64."""
        gray = as_gray(image, name=f"features {self.spec!r} input")
        parts = [np.asarray(ex.extract(gray), dtype=np.float64).ravel() for ex in self.extractors]
        out = np.concatenate(parts)
        if out.shape != (len(self.feature_names),):
            raise InputError(
                f"features {self.spec!r}: extractors returned {out.shape[0]} values for "
                f"{len(self.feature_names)} names"
            )
        return out

    def get_params(self, deep: bool = False) -> dict[str, object]:
        return {"spec": self.spec}

    def __repr__(self) -> str:
        return f"FeatureSet({self.spec!r})"


def make_features(spec: str = "stats8", *, regs: Registries | None = None) -> FeatureSet:
    """Build the extractor for a spec such as ``"stats8"`` or ``"stats8+hist"``."""
    if not isinstance(spec, str):
        raise ConfigError(f"feature spec must be a string like 'stats8+hist', got {spec!r}")
    return FeatureSet(spec.split("+"), regs=regs)


def extract_many(
    features: FeatureSet, images: Sequence[np.ndarray], *, names: Sequence[str] | None = None
) -> np.ndarray:
    """Stack features of many images into ``(n_images, n_features)`` float64.

    An extractor's :class:`InputError` is re-raised naming the frame (``names[i]`` or its index).
    """
    rows = []
    for i, img in enumerate(images):
        try:
            rows.append(features.extract(img))
        except InputError as exc:
            who = names[i] if names is not None else f"#{i}"
            raise InputError(f"frame {who}: {exc}") from exc
    if not rows:
        return np.empty((0, len(features.feature_names)), dtype=np.float64)
    return np.vstack(rows)
