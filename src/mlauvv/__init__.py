"""mlauvv: self-adaptive GNSS-denied UAV navigation by computer vision."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("mlauvv")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+src"

from mlauvv.errors import MlauvvError
from mlauvv.framework.core.hookspecs import hookimpl
from mlauvv.framework.core.registry import registries

__all__ = ["MlauvvError", "__version__", "hookimpl", "registries"]
