"""The built-in landing-sequence readers of the ``flights`` space (``mlauvv land SPEC``).

Each has ``accepts(spec) -> bool`` and ``sequence(spec)``; see :mod:`mlauvv.datasets.readers`
for how readers are ordered and how a plugin adds one.
"""

from __future__ import annotations

from pathlib import Path

from mlauvv.framework.core.base import Algorithm
from mlauvv.framework.core.hookspecs import hookimpl


class SyntheticDescents(Algorithm):
    """``synthetic`` or ``synthetic:key=value,...``: a rendered stereo descent."""

    def accepts(self, spec: str | Path) -> bool:
        return isinstance(spec, str) and (spec == "synthetic" or spec.startswith("synthetic:"))

    def sequence(self, spec: str):
        from mlauvv.framework.landing.sequence import SyntheticSequence, parse_synthetic_spec

        return SyntheticSequence(**parse_synthetic_spec(spec))


class MotionStereoFolders(Algorithm):
    """A folder of frames with a GPS CSV: motion-stereo pairs of consecutive frames."""

    priority = -100

    def accepts(self, spec: str | Path) -> bool:
        return Path(spec).exists()

    def sequence(self, spec: str | Path):
        from mlauvv.datasets.motion_stereo import MotionStereoSequence

        return MotionStereoSequence(Path(spec))


@hookimpl
def mlauvv_register(registrar) -> None:
    registrar.add("flights", "synthetic-descent", SyntheticDescents, "synthetic[:key=value,...]")
    registrar.add(
        "flights", "motion-stereo", MotionStereoFolders, "folder of frames + GPS CSV (landing)"
    )
