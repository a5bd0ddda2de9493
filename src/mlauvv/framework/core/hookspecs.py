"""The pluggy hook through which every plugin, built-in or third-party, registers.

A third-party distribution declares an entry point in the group ``mlauvv`` that names a module
(or object) with a ``mlauvv_register`` hook implementation::

    # pyproject.toml of the plugin distribution
    [project.entry-points.mlauvv]
    my_edges = "my_package.plugin"

    # my_package/plugin.py
    from mlauvv import hookimpl

    @hookimpl
    def mlauvv_register(registrar):
        registrar.add("edges", "laplace", LaplaceEdges, "Laplacian zero crossings")
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import pluggy

if TYPE_CHECKING:
    from mlauvv.framework.core.registry import Registrar

PROJECT = "mlauvv"
hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


class MlauvvSpec:
    """Hook specifications of mlauvv."""

    @hookspec
    def mlauvv_register(self, registrar: Registrar) -> None:
        """Add plugins to the registries: ``registrar.add(space, name, factory, description)``."""
