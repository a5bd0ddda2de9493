"""Who picks the pipeline for a frame: a fixed pipeline, an ordered fallback schedule, or a
trained selector over features."""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np

from mlauvv.framework.core.registry import Registries
from mlauvv.framework.core.steps import Choice
from mlauvv.framework.core.types import Frame


class PipelineChooser(Protocol):
    """Picks a pipeline for a frame (a trained selector, or a fixed pipeline)."""

    def choose(self, frame: Frame) -> Choice: ...

    @property
    def candidates(self) -> list[str]: ...


class FixedChooser:
    """Always the same pipeline; computes no features."""

    def __init__(self, pipeline: str):
        self.pipeline = pipeline

    @property
    def candidates(self) -> list[str]:
        return [self.pipeline]

    def choose(self, frame: Frame) -> Choice:
        return Choice(self.pipeline)


class FallbackChooser:
    """An ordered schedule of pipelines: the first on every frame, each next one only while the
    fix so far is invalid (a gate refused it, or no match). Computes no features.

    On held-out flight tables (bench_cheap_robust ``--set held2``) this gated fallback in the
    single best's order beat every one-pipeline-a-frame selector (docs/selection-flights.md)."""

    def __init__(self, pipelines: Sequence[str]):
        self.pipelines = tuple(pipelines)

    @property
    def candidates(self) -> list[str]:
        return list(self.pipelines)

    def choose(self, frame: Frame) -> Choice:
        return Choice(self.pipelines[0], fallbacks=self.pipelines[1:])


class SelectorChooser:
    """A fitted selector over feature vectors and its feature extractor.

    ``selector`` is a scikit-learn classifier whose classes are pipeline names;
    ``features`` has ``extract(gray) -> (d,)`` and ``feature_names``. :meth:`from_model` builds
    one from a loaded model file (:func:`mlauvv.selectors.persistence.load_model`).
    """

    def __init__(self, selector: Any, features: Any, candidates: list[str] | None = None):
        self.selector = selector
        self.features = features
        self._candidates = candidates

    @classmethod
    def from_model(cls, model: Any, *, regs: Registries | None = None) -> SelectorChooser:
        from mlauvv.framework.core.features import make_features

        return cls(
            model.selector, make_features(model.feature_spec, regs=regs), list(model.pipelines)
        )

    @property
    def candidates(self) -> list[str]:
        if self._candidates is not None:
            return list(self._candidates)
        return [str(c) for c in self.selector.classes_]

    def choose(self, frame: Frame) -> Choice:
        t0 = time.perf_counter()
        x = np.asarray(self.features.extract(frame.gray), dtype=float)
        proba_fn = getattr(self.selector, "predict_proba", None)
        if proba_fn is not None:
            p = np.asarray(proba_fn(x[None, :]))[0]
            classes = [str(c) for c in self.selector.classes_]
            pick = classes[int(np.argmax(p))]
            probs = {c: float(v) for c, v in zip(classes, p, strict=True)}
        else:
            pick, probs = str(self.selector.predict(x[None, :])[0]), {}
        return Choice(
            pick,
            x,
            tuple(getattr(self.features, "feature_names", ())),
            probs,
            (time.perf_counter() - t0) * 1e3,
        )
