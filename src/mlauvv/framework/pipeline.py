"""Pipelines: ``filter+edge+matcher`` spec strings resolved through the registries."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from mlauvv.errors import ConfigError
from mlauvv.framework.registry import Registries, registries

PIPELINE_SPACES = ("filters", "edges", "matchers")


@dataclass(frozen=True)
class PipelineSpec:
    """The three registry names of a pipeline, e.g. ``PipelineSpec.parse("gauss+canny+ncc")``."""

    filter: str
    edge: str
    matcher: str

    @classmethod
    def parse(cls, spec: str) -> PipelineSpec:
        if not isinstance(spec, str):
            raise ConfigError(
                f"pipeline spec must be a string like 'gauss+canny+ncc', got {spec!r}"
            )
        parts = [p.strip() for p in spec.split("+")]
        if len(parts) != 3 or not all(parts):
            raise ConfigError(
                f"pipeline spec {spec!r} must have three '+'-separated names: filter+edge+matcher "
                "(e.g. 'gauss+canny+ncc')"
            )
        return cls(*parts)

    def __str__(self) -> str:
        return f"{self.filter}+{self.edge}+{self.matcher}"

    def validate(self, regs: Registries | None = None) -> PipelineSpec:
        """Raise :class:`UnknownPluginError` (listing valid names) for any unregistered part."""
        regs = regs or registries()
        for space, name in zip(
            PIPELINE_SPACES, (self.filter, self.edge, self.matcher), strict=True
        ):
            regs.get(space)[name]
        return self


@dataclass
class Pipeline:
    """Resolved pipeline objects. ``params`` maps a space to keyword parameters for its plugin."""

    spec: PipelineSpec
    filter: Any
    edge: Any
    matcher: Any

    @classmethod
    def from_spec(
        cls,
        spec: str | PipelineSpec,
        regs: Registries | None = None,
        params: dict[str, dict[str, Any]] | None = None,
    ) -> Pipeline:
        regs = regs or registries()
        ps = spec if isinstance(spec, PipelineSpec) else PipelineSpec.parse(spec)
        ps.validate(regs)
        params = params or {}
        unknown = set(params) - set(PIPELINE_SPACES)
        if unknown:
            raise ConfigError(f"pipeline params: unknown spaces {sorted(unknown)}")
        return cls(
            spec=ps,
            filter=regs.filters.create(ps.filter, **params.get("filters", {})),
            edge=regs.edges.create(ps.edge, **params.get("edges", {})),
            matcher=regs.matchers.create(ps.matcher, **params.get("matchers", {})),
        )

    @property
    def name(self) -> str:
        return str(self.spec)
