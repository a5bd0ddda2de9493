"""Pipelines: ``filter+edge+matcher`` spec strings resolved through the registries.

The paper's nine pipelines are :data:`PAPER_PIPELINES` (its Table 1 order, ids 1..9);
:data:`PRESETS` names groups of pipelines that a command line can ask for by one word.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from mlauvv.errors import ConfigError
from mlauvv.framework.core.registry import Registries, registries

if TYPE_CHECKING:
    from mlauvv.framework.core.types import Frame, Measurement, ReferenceMap
    from mlauvv.framework.evaluation.localize import LocateParams

PIPELINE_SPACES = ("filters", "edges", "matchers")

PAPER_FILTERS = ("gauss", "average", "none")
PAPER_EDGES = ("canny", "mlp", "sobel")
PAPER_PIPELINES: tuple[str, ...] = tuple(f"{f}+{e}+ncc" for f in PAPER_FILTERS for e in PAPER_EDGES)
"""The MLAUVV paper's nine pipelines {gauss, average, none} x {canny, mlp, sobel} + ncc."""

PRESETS: dict[str, tuple[str, ...]] = {
    "paper": PAPER_PIPELINES,
    # The six that need no trained network (handy while comparing classical edges only).
    "classical": tuple(p for p in PAPER_PIPELINES if "+mlp+" not in p),
    # The same nine with phase correlation instead of NCC.
    "paper-phase": tuple(p.replace("+ncc", "+phase") for p in PAPER_PIPELINES),
    # Appearance-robust matchers on gray input (the 'none' edge stage), and gray NCC to compare.
    "robust": ("gauss+none+gradorient", "none+none+sift", "none+none+orb", "gauss+none+ncc"),
}
"""Named groups of pipelines; each of the nine paper pipelines is also named by its spec."""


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
    # (reference id, tag) -> (reference, data): edge maps per pyramid level and other data of
    # the last reference located on (see localize.reference_edges).
    _ref_cache: dict[tuple[int, Any], tuple[Any, Any]] = field(
        default_factory=dict, repr=False, compare=False
    )

    def has_cached_edges(self, reference: ReferenceMap, tag: Any = 0) -> bool:
        """Whether :meth:`cached_edges` holds ``tag``'s data of ``reference`` (this very object)."""
        hit = self._ref_cache.get((id(reference), tag))
        return hit is not None and hit[0] is reference

    def cached_edges(self, reference: ReferenceMap, build: Callable[[], Any], tag: Any = 0) -> Any:
        """The edge map of ``reference`` (``tag`` 0; other tags: its pyramid levels and data a
        matcher prepared from them), made by ``build()`` on first use and kept for the last
        reference only (a flight locates on one reference, and a map's edges are large)."""
        key = (id(reference), tag)
        hit = self._ref_cache.get(key)
        if hit is not None and hit[0] is reference:
            return hit[1]
        data = build()
        if any(v[0] is not reference for v in self._ref_cache.values()):
            self._ref_cache.clear()  # another reference: drop all of the old one's data
        # Keep the reference alive beside its data so that its id cannot be reused meanwhile.
        self._ref_cache[key] = (reference, data)
        return data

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

    def locate(
        self,
        frame: Frame,
        reference: ReferenceMap,
        prior: Any = None,
        *,
        window_m: float | None = None,
        heading_deg: float | None = None,
        heading_sigma_deg: float = 0.0,
        scale_sigma: float = 0.0,
        params: LocateParams | None = None,
    ) -> Measurement:
        """Absolute fix of ``frame`` on ``reference``; see :func:`mlauvv.framework.evaluation.localize.locate`.

        ``prior`` is ``(easting, northing)`` or None (whole reference); ``window_m`` the side of
        the search window in metres (default :data:`~mlauvv.framework.evaluation.localize.DEFAULT_WINDOW_M`);
        ``heading_deg`` / ``heading_sigma_deg`` / ``scale_sigma`` as in ``locate``.
        """
        from mlauvv.framework.evaluation.localize import DEFAULT_WINDOW_M, locate

        return locate(
            self,
            frame,
            reference,
            prior,
            window_m=DEFAULT_WINDOW_M if window_m is None else window_m,
            heading_deg=heading_deg,
            heading_sigma_deg=heading_sigma_deg,
            scale_sigma=scale_sigma,
            params=params,
        )


def expand_pipelines(names: str | Iterable[str], regs: Registries | None = None) -> list[str]:
    """Spec strings of ``names``: presets expanded, comma lists split, duplicates dropped.

    Each item is a preset name (:data:`PRESETS`) or a ``filter+edge+matcher`` spec; every part
    is checked against the registries (``UnknownPluginError`` lists the valid names).
    """
    items = [names] if isinstance(names, str) else list(names)
    out: list[str] = []
    for item in items:
        for part in (p.strip() for p in str(item).split(",")):
            if not part:
                continue
            if part in PRESETS:
                specs: Sequence[str] = PRESETS[part]
            elif "+" in part:
                specs = (part,)
            else:
                raise ConfigError(
                    f"unknown pipeline or preset {part!r}; presets: {', '.join(sorted(PRESETS))}; "
                    "or give filter+edge+matcher, e.g. 'gauss+canny+ncc'"
                )
            for spec in specs:
                ps = PipelineSpec.parse(spec).validate(regs)
                if str(ps) not in out:
                    out.append(str(ps))
    if not out:
        raise ConfigError("no pipeline given")
    return out


def paper_pipelines(regs: Registries | None = None) -> list[Pipeline]:
    """The paper's nine pipelines, resolved (needs the ``mlp`` edge extractor registered)."""
    return [Pipeline.from_spec(spec, regs) for spec in PAPER_PIPELINES]
