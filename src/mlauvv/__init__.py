"""mlauvv: self-adaptive GNSS-denied UAV navigation by computer vision.

What a plugin author needs is importable from here (``from mlauvv import hookimpl, Algorithm,
as_gray, Frame, Measurement, MatchResult``); the conformance kit is :mod:`mlauvv.testing`.
Names other than the hook marker, the registries and the errors are imported on first use,
so that ``import mlauvv`` (and every CLI start) stays cheap.
"""

from __future__ import annotations

import importlib
from importlib.metadata import PackageNotFoundError, version
from typing import TYPE_CHECKING, Any

try:
    __version__ = version("mlauvv")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+src"

from mlauvv.errors import (
    ConfigError,
    DataError,
    InputError,
    MlauvvError,
    PluginError,
    UnknownPluginError,
)
from mlauvv.framework.core.hookspecs import hookimpl
from mlauvv.framework.core.registry import Registrar, Registries, build_registries, registries

# name -> module that defines it, imported by __getattr__ on first access (PEP 562).
_LAZY: dict[str, str] = {
    "Algorithm": "mlauvv.framework.core.base",
    "as_gray": "mlauvv.framework.core.imageio",
    "read_image": "mlauvv.framework.core.imageio",
    "CameraIntrinsics": "mlauvv.framework.core.types",
    "Flight": "mlauvv.framework.core.types",
    "Frame": "mlauvv.framework.core.types",
    "FrameRecord": "mlauvv.framework.core.types",
    "Measurement": "mlauvv.framework.core.types",
    "ReferenceMap": "mlauvv.framework.core.georef",
    "FeatureSet": "mlauvv.framework.core.features",
    "make_features": "mlauvv.framework.core.features",
    "MatchResult": "mlauvv.framework.core.roles",
    "FusionEstimate": "mlauvv.framework.core.roles",
    "FuserBase": "mlauvv.framework.core.roles",
    "ImageFilter": "mlauvv.framework.core.roles",
    "EdgeExtractor": "mlauvv.framework.core.roles",
    "Matcher": "mlauvv.framework.core.roles",
    "VisualOdometry": "mlauvv.framework.core.roles",
    "FeatureExtractor": "mlauvv.framework.core.roles",
    "Selector": "mlauvv.framework.core.roles",
    "Fuser": "mlauvv.framework.core.roles",
    "StereoDistance": "mlauvv.framework.core.roles",
    "SafeAreaFinder": "mlauvv.framework.core.roles",
    "BoxTracker": "mlauvv.framework.core.roles",
    "FlightReader": "mlauvv.framework.core.roles",
    "PoseReader": "mlauvv.framework.core.roles",
    "SequenceReader": "mlauvv.framework.core.roles",
    "ROLES": "mlauvv.framework.core.roles",
}

if TYPE_CHECKING:
    from mlauvv.framework.core.base import Algorithm
    from mlauvv.framework.core.features import FeatureSet, make_features
    from mlauvv.framework.core.georef import ReferenceMap
    from mlauvv.framework.core.imageio import as_gray, read_image
    from mlauvv.framework.core.roles import (
        ROLES,
        BoxTracker,
        EdgeExtractor,
        FeatureExtractor,
        FlightReader,
        Fuser,
        FuserBase,
        FusionEstimate,
        ImageFilter,
        Matcher,
        MatchResult,
        PoseReader,
        SafeAreaFinder,
        Selector,
        SequenceReader,
        StereoDistance,
        VisualOdometry,
    )
    from mlauvv.framework.core.types import (
        CameraIntrinsics,
        Flight,
        Frame,
        FrameRecord,
        Measurement,
    )


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'mlauvv' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # the next access skips __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


__all__ = [
    "ROLES",
    "Algorithm",
    "BoxTracker",
    "CameraIntrinsics",
    "ConfigError",
    "DataError",
    "EdgeExtractor",
    "FeatureExtractor",
    "FeatureSet",
    "Flight",
    "FlightReader",
    "Frame",
    "FrameRecord",
    "Fuser",
    "FuserBase",
    "FusionEstimate",
    "ImageFilter",
    "InputError",
    "MatchResult",
    "Matcher",
    "Measurement",
    "MlauvvError",
    "PluginError",
    "PoseReader",
    "ReferenceMap",
    "Registrar",
    "Registries",
    "SafeAreaFinder",
    "Selector",
    "SequenceReader",
    "StereoDistance",
    "UnknownPluginError",
    "VisualOdometry",
    "__version__",
    "as_gray",
    "build_registries",
    "hookimpl",
    "make_features",
    "read_image",
    "registries",
]
